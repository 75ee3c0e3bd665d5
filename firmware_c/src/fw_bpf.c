/* fw_bpf.c - band-pass biquad; Python twin: sim/fw_ref/bpf.py (formats in fw_bpf.h). */
#include "fw_bpf.h"

#include "fw_qmath.h"

#define FW_BPF_GUARD_MUL ((int64_t)1 << FW_BPF_Y_GUARD) /* x << Y_GUARD, also for x < 0 */

fw_status_t fw_bpf_init(fw_bpf_state_t *s, const fw_bpf_cfg_t *c)
{
    int64_t one = (int64_t)1 << FW_BPF_Q_COEF;
    int64_t a1 = c->a1;
    int64_t a2 = c->a2;
    s->x1 = 0;
    s->x2 = 0;
    s->y1 = 0;
    s->y2 = 0;
    if (a2 >= one || a2 <= -one || (a1 < 0 ? -a1 : a1) >= one + a2) {
        return FW_ERR_BPF;
    }
    return FW_OK;
}

int32_t fw_bpf_step(fw_bpf_state_t *s, const fw_bpf_cfg_t *c, int64_t x)
{
    int64_t xg = x * FW_BPF_GUARD_MUL;
    int64_t x2g = (int64_t)s->x2 * FW_BPF_GUARD_MUL;
    int64_t acc = (int64_t)c->b0 * (xg - x2g);
    int32_t y;
    acc -= (int64_t)c->a1 * s->y1;
    acc -= (int64_t)c->a2 * s->y2;
    y = fw_sat32(fw_rshift_round(acc, FW_BPF_Q_COEF));
    s->x2 = s->x1;
    s->x1 = fw_sat32(x);
    s->y2 = s->y1;
    s->y1 = y;
    /* rshift_round(y, n) of an int32 y is (y >> n) + bit n-1 of y: the same value in 32 bits */
    return (y >> FW_BPF_Y_GUARD) + ((y >> (FW_BPF_Y_GUARD - 1)) & 1);
}
