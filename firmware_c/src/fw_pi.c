/* fw_pi.c - PI controller; Python twin: sim/fw_ref/pi.py (formats in fw_pi.h). */
#include "fw_pi.h"

#include "fw_qmath.h"

fw_status_t fw_pi_init(fw_pi_state_t *s, const fw_pi_cfg_t *c)
{
    s->integ = 0;
    if (c->kp_shift < 0 || c->kp_shift > 31 || c->ki_shift < 0 || c->ki_shift > 31) {
        return FW_ERR_PI;
    }
    if (c->out_min > c->out_max) {
        return FW_ERR_PI;
    }
    return FW_OK;
}

int64_t fw_pi_step(fw_pi_state_t *s, const fw_pi_cfg_t *c, int64_t err)
{
    return fw_pi_step_lim(s, c, err, c->out_min, c->out_max);
}

int64_t fw_pi_step_lim(fw_pi_state_t *s, const fw_pi_cfg_t *c, int64_t err, int64_t lo, int64_t hi)
{
    /* kp_shift, ki_shift in 0..31 (fw_pi_init): the shifts of that range of fw_qmath.h */
    uint32_t kps = (uint32_t)c->kp_shift;
    uint32_t kis = (uint32_t)c->ki_shift;
    int32_t e = fw_sat32(err);
    int64_t ihi = fw_mul_pow2_31(hi, kis); /* the integrator's limits, Q(ki_shift) */
    int64_t ilo = fw_mul_pow2_31(lo, kis);
    int64_t out = fw_rshift_round_31((int64_t)e * c->kp, kps) + fw_asr64_31(s->integ, kis);
    int64_t integ = s->integ + (int64_t)e * c->ki;
    if (out > hi) {
        out = hi;
    }
    if (out < lo) {
        out = lo;
    }
    if (integ > ihi) {
        integ = ihi;
    }
    if (integ < ilo) {
        integ = ilo;
    }
    s->integ = integ;
    return out;
}
