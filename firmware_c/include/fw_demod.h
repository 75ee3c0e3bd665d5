/*
 * fw_demod.h - HFI demodulator: heterodyne, low-pass, normalize by V_h; Python twin:
 * sim/fw_ref/demod.py.
 *
 * ref = sin(phase + phase_off) (Q15); y += rshift_round(i_qh ref - y, lpf_shift) (Q25 A);
 * e = sat16(rshift_round(y gain, 16)) in Q15 rad, gain = k_norm / V_h (Q16, set every 1 ms),
 * so e ~ sin(2 theta_err) / 2 whatever V_h.
 */
#ifndef FW_DEMOD_H
#define FW_DEMOD_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    int64_t k_norm;     /* 2^17 / |H|, |H| in A/V (gain = k_norm / V_h[Q10 V]), Q0 */
    uint32_t phase_off; /* reference phase advance, binary angle of the carrier */
    int32_t lpf_shift;  /* first-order low-pass: coefficient 2^-lpf_shift per tick (1..15) */
} fw_demod_cfg_t;

typedef struct {
    int64_t y;     /* low-passed i_qh * sin(ref), Q25 A */
    int32_t scale; /* factor on k_norm, Q16 (2^16 after init; start-up's hfi_gain) */
    int32_t gain;  /* k_norm scale / V_h, Q16 (Q15 rad per Q25 A) */
    int32_t e;     /* normalized angle error ~ theta - theta_hat, Q15 rad */
} fw_demod_state_t;

/** Zero the filter; FW_ERR_DEMOD if lpf_shift is outside 1..15 or k_norm <= 0, else FW_OK. */
fw_status_t fw_demod_init(fw_demod_state_t *s, const fw_demod_cfg_t *c);

/** Update the normalization for the carrier amplitude v_h (Q10 V; values < 1 count as 1). */
void fw_demod_set_vh(fw_demod_state_t *s, const fw_demod_cfg_t *c, int64_t v_h);

/** Demodulate one sample i_qh (Q10 A, the int32 band-pass output) at carrier phase; returns
 * (and stores) e, Q15 rad. */
int32_t fw_demod_step(fw_demod_state_t *s, const fw_demod_cfg_t *c, int32_t i_qh, uint32_t phase);
/* cffi-end */

#endif /* FW_DEMOD_H */
