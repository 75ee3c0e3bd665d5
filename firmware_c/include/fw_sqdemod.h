/*
 * fw_sqdemod.h - square-wave injection (+V_h, -V_h on the estimated d axis on alternate
 * ticks, f_s / 2) and its demodulator; Python twin: sim/fw_ref/sqdemod.py (the
 * specification; read its module docstring). Per tick: the controller reads s->sign (this
 * tick's injection), then fw_sqdemod_step with the measured q current, which returns the
 * normalized angle error (Q15 rad) and flips the sign.
 */
#ifndef FW_SQDEMOD_H
#define FW_SQDEMOD_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    int64_t k_norm;    /* 2^29 / (g (h_d - h_q)), h in A/V: gain = k_norm / V_h[Q10 V] */
    int32_t pol;       /* +1 (one tick of computation delay) or -1 (none), times the saliency */
    int32_t lpf_shift; /* first-order low-pass: coefficient 2^-lpf_shift per tick (1..15) */
} fw_sqdemod_cfg_t;

typedef struct {
    int64_t y;     /* low-passed signed second difference, Q20 A */
    int32_t scale; /* factor on k_norm, Q16 (2^16 after init; start-up's hfi_gain) */
    int32_t gain;  /* k_norm scale / V_h, Q16 (Q15 rad per Q20 A, >> 26 total) */
    int32_t i1;    /* i_q of the last tick, Q10 A */
    int32_t i2;    /* i_q two ticks ago, Q10 A */
    int32_t sign;  /* +1 or -1: the injection of this tick */
    int32_t e;     /* normalized angle error ~ theta - theta_hat, Q15 rad */
} fw_sqdemod_state_t;

/** Zero the filter, sign +1; FW_ERR_SQDEMOD if the cfg is out of range, else FW_OK. */
fw_status_t fw_sqdemod_init(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c);

/** Update the normalization for the injection amplitude v_h (Q10 V, > 0). */
void fw_sqdemod_set_vh(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c, int64_t v_h);

/** Demodulate with the measured q current (Q10 A) of this tick; the error (Q15 rad); the
 * sign flips for the next tick. */
int32_t fw_sqdemod_step(fw_sqdemod_state_t *s, const fw_sqdemod_cfg_t *c, int64_t i_q);
/* cffi-end */

#endif /* FW_SQDEMOD_H */
