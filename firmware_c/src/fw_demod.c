/* fw_demod.c - HFI demodulator; Python twin: sim/fw_ref/demod.py (formats in fw_demod.h). */
#include "fw_demod.h"

#include "fw_qmath.h"

fw_status_t fw_demod_init(fw_demod_state_t *s, const fw_demod_cfg_t *c)
{
    s->y = 0;
    s->scale = 65536;
    s->gain = 0;
    s->e = 0;
    if (c->lpf_shift < 1 || c->lpf_shift > 15 || c->k_norm <= 0) {
        return FW_ERR_DEMOD;
    }
    return FW_OK;
}

void fw_demod_set_vh(fw_demod_state_t *s, const fw_demod_cfg_t *c, int64_t v_h)
{
    int64_t vh = v_h > 1 ? v_h : 1;
    int32_t q;
    if (c->k_norm <= INT32_MAX && vh <= INT32_MAX) {
        /* both int32 (k_norm > 0, vh >= 1): one SDIV, the quotient of div_trunc exactly */
        q = (int32_t)c->k_norm / (int32_t)vh;
    } else {
        q = fw_sat32(fw_div_trunc(c->k_norm, vh));
    }
    /* |q| < 2^31, 0 < scale <= 2^18: the product fits int64 */
    s->gain = fw_sat32(fw_rshift_round((int64_t)q * s->scale, 16));
}

int32_t fw_demod_step(fw_demod_state_t *s, const fw_demod_cfg_t *c, int32_t i_qh, uint32_t phase)
{
    int32_t ref = fw_sin_q15(phase + c->phase_off);
    int64_t x = (int64_t)i_qh * ref;
    int32_t e;
    /* lpf_shift in 1..15 (fw_demod_init) */
    s->y = s->y + fw_rshift_round_31(x - s->y, (uint32_t)c->lpf_shift);
    e = fw_sat16(fw_rshift_round(s->y * s->gain, 16));
    s->e = e;
    return e;
}
