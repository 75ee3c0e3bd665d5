/* fw_sqdemod.c - square-wave demodulator; Python twin: sim/fw_ref/sqdemod.py. */
#include "fw_sqdemod.h"

#include "fw_qmath.h"

fw_status_t fw_sqdemod_init(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c)
{
    s->y = 0;
    s->scale = 65536;
    s->gain = 0;
    s->i1 = 0;
    s->i2 = 0;
    s->sign = 1;
    s->e = 0;
    if (c->k_norm <= 0 || (c->pol != 1 && c->pol != -1)) {
        return FW_ERR_SQDEMOD;
    }
    if (c->lpf_shift < 1 || c->lpf_shift > 15) {
        return FW_ERR_SQDEMOD;
    }
    return FW_OK;
}

void fw_sqdemod_set_vh(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c, int64_t v_h)
{
    int32_t q = fw_sat32(fw_div_trunc(c->k_norm, v_h > 1 ? v_h : 1));
    s->gain = fw_sat32(fw_rshift_round((int64_t)q * s->scale, 16));
}

int32_t fw_sqdemod_step(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c, int64_t i_q)
{
    int64_t x = (int64_t)c->pol * s->sign * (i_q - 2 * (int64_t)s->i1 + s->i2);
    int32_t e;
    s->y = s->y + fw_rshift_round_31(x * 1024 - s->y, (uint32_t)c->lpf_shift); /* 1..15 */
    e = fw_sat16(fw_rshift_round(s->y * s->gain, 26));
    s->e = e;
    s->i2 = s->i1;
    s->i1 = (int32_t)i_q;
    s->sign = -s->sign;
    return e;
}
