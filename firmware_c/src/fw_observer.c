/* fw_observer.c - tracking observer; Python twin: sim/fw_ref/observer.py. */
#include "fw_observer.h"

#include "fw_qmath.h"

fw_status_t fw_observer_init(fw_observer_state_t *s, const fw_observer_cfg_t *c)
{
    s->w_acc = 0;
    s->tl_acc = 0;
    s->theta = 0;
    s->w = 0;
    s->tl = 0;
    if (c->k_theta < 0 || c->k_w < 0 || c->k_acc < 0 || c->k_tl < 0) {
        return FW_ERR_OBSERVER;
    }
    if (c->w_max <= 0 || c->tl_max <= 0) {
        return FW_ERR_OBSERVER;
    }
    return FW_OK;
}

void fw_observer_step(fw_observer_state_t *s, const fw_observer_cfg_t *c, int32_t e, int32_t te_hat)
{
    int64_t acc = (int64_t)c->k_acc * ((int64_t)te_hat - s->tl);
    int64_t w_lim = (int64_t)c->w_max * 65536;
    int64_t tl_lim = (int64_t)c->tl_max * 65536;
    int64_t dtheta = (int64_t)s->w + fw_rshift_round((int64_t)c->k_theta * e, 15);
    s->theta = s->theta + (uint32_t)dtheta; /* mod 2^32, as qmath.wrap_u32 */
    s->w_acc = fw_clamp(s->w_acc + (int64_t)c->k_w * e + acc, w_lim);
    s->w = fw_sat32(fw_rshift_round(s->w_acc, 16));
    s->tl_acc = fw_clamp(s->tl_acc - (int64_t)c->k_tl * e, tl_lim);
    s->tl = fw_sat32(fw_rshift_round(s->tl_acc, 16));
}
