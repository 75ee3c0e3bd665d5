/* fw_vh_law.c - carrier amplitude law; Python twin: sim/fw_ref/vh_law.py. */
#include "fw_vh_law.h"

#include "fw_qmath.h"

static int64_t fw_vh_law_clip(int64_t x, int64_t lo, int64_t hi)
{
    if (x < lo) {
        x = lo;
    }
    if (x > hi) {
        x = hi;
    }
    return x;
}

fw_status_t fw_vh_law_init(fw_vh_state_t *s, const fw_vh_cfg_t *c)
{
    s->vh = (int32_t)fw_vh_law_clip(c->vh_fixed, fw_vh_law_floor_vh(c, 0), c->vh_max);
    s->corr = 0;
    if (c->policy < FW_VH_FIXED || c->policy > FW_VH_ACTOR) {
        return FW_ERR_VH;
    }
    if (c->actor_shift < 0 || c->actor_shift > FW_VH_ACTOR_SHIFT_MAX) {
        return FW_ERR_VH;
    }
    if (c->vh_min <= 0 || c->vh_max < c->vh_min) {
        return FW_ERR_VH;
    }
    if (c->k_i < 0 || c->k_w < 0) {
        return FW_ERR_VH;
    }
    if (c->floor_v0 < 0 || c->floor_vi < 0) {
        return FW_ERR_VH;
    }
    if ((int64_t)c->floor_v0 + c->floor_vi > c->vh_max) {
        return FW_ERR_VH;
    }
    if (c->cmd_mode < FW_VH_CMD_DELTA || c->cmd_mode > FW_VH_CMD_SCHEDULE) {
        return FW_ERR_VH;
    }
    if (c->cmd_mode != FW_VH_CMD_DELTA && c->cmd_slew <= 0) {
        return FW_ERR_VH;
    }
    return FW_OK;
}

int64_t fw_vh_law_command_dvh(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t cmd, int64_t i_q,
                              int64_t w)
{
    int64_t slew = c->cmd_slew;
    if (c->cmd_mode == FW_VH_CMD_DELTA) {
        return cmd;
    }
    if (c->cmd_mode == FW_VH_CMD_SCHEDULE) {
        s->corr = (int32_t)(s->corr + fw_vh_law_clip(cmd - s->corr, -slew, slew));
        return fw_vh_law_schedule_target(c, i_q, w) + s->corr - s->vh;
    }
    return fw_vh_law_clip((int64_t)c->cmd_center + cmd - s->vh, -slew, slew);
}

int64_t fw_vh_law_current_fraction(const fw_vh_cfg_t *c, int64_t i_q)
{
    int64_t one = (int64_t)1 << 20;
    int64_t fi = fw_rshift_round((i_q < 0 ? -i_q : i_q) * c->k_i, 20);
    return fi < one ? fi : one;
}

int64_t fw_vh_law_floor_vh(const fw_vh_cfg_t *c, int64_t i_q)
{
    int64_t f = c->floor_v0;
    if (c->floor_vi != 0) { /* its 64-bit products: 19 cycles on a Cortex-M4 */
        f += fw_rshift_round((int64_t)c->floor_vi * fw_vh_law_current_fraction(c, i_q), 20);
    }
    return f > c->vh_min ? f : c->vh_min;
}

int64_t fw_vh_law_schedule_target(const fw_vh_cfg_t *c, int64_t i_q, int64_t w)
{
    int64_t one = (int64_t)1 << 20;
    int64_t fw = fw_rshift_round((w < 0 ? -w : w) * c->k_w, 20);
    int64_t target =
        c->va + fw_rshift_round((int64_t)c->vi * fw_vh_law_current_fraction(c, i_q), 20);
    fw = fw < one ? fw : one;
    target -= fw_rshift_round((int64_t)c->vw * fw, 20);
    target = target > c->vh_min ? target : c->vh_min;
    return target < c->vh_max ? target : c->vh_max;
}

int64_t fw_vh_law_target_dvh(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t i_q, int64_t w,
                             int64_t vh_cmd)
{
    if (c->policy == FW_VH_EXTERNAL) {
        return fw_vh_law_command_dvh(s, c, vh_cmd, i_q, w);
    }
    if (c->policy == FW_VH_FIXED) {
        return (int64_t)c->vh_fixed - s->vh;
    }
    if (c->policy == FW_VH_HEURISTIC) {
        return fw_vh_law_schedule_target(c, i_q, w) - s->vh;
    }
    return c->va + fw_rshift_round((int64_t)c->vi * fw_vh_law_current_fraction(c, i_q), 20) - s->vh;
}

int64_t fw_vh_law_actor_cmd(const fw_vh_cfg_t *c, int64_t y)
{
    return fw_rshift_round(y, c->actor_shift);
}

int64_t fw_vh_law_step(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t dvh, int64_t i_q)
{
    int64_t v = fw_vh_law_clip((int64_t)s->vh + dvh, fw_vh_law_floor_vh(c, i_q), c->vh_max);
    s->vh = (int32_t)v;
    return v;
}
