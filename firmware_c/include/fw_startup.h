/*
 * fw_startup.h - start-up: the rotor angle at standstill with its N/S polarity, from voltage
 * pulses in six stationary-frame directions (saliency gives the axis from the second
 * harmonic of the current responses, the magnet's saturation the polarity from the first:
 * Nakashima, Inagaki, Miki, IEEE Trans. Ind. Appl. 36(6), 2000; Schmidt et al., IEEE IAS
 * 1997). Python twin: sim/fw_ref/startup.py (the specification; read its module docstring for
 * the sequence and the estimate). Call fw_startup_start, then fw_startup_step once per tick
 * with the measured alpha, beta currents; command s->v; it returns 1 on the tick that
 * completes the sequence, then s->theta and s->result hold the estimate.
 */
#ifndef FW_STARTUP_H
#define FW_STARTUP_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_STARTUP_N_DIR           6
#define FW_STARTUP_FROM_SATURATION 1      /* result: the polarity was measured */
#define FW_STARTUP_INCONCLUSIVE    0      /* result: the axis was measured, polarity as the prior */
#define FW_STARTUP_NO_RESPONSE     -1     /* result: no current answered; theta is the prior */
#define FW_STARTUP_GAIN_ONE        65536  /* hfi_gain 1.0 (Q16) */
#define FW_STARTUP_GAIN_MIN        1024   /* hfi_gain clamp: 1/64 ... */
#define FW_STARTUP_GAIN_MAX        262144 /* ... 4.0 */
#define FW_STARTUP_GAIN_TOL_SHIFT  3      /* dead band: ratios within [8/9, 9/8] of 1 are 1 */
#define FW_STARTUP_LQ_MIN          32768  /* lq_gain clamp: 1/2 ... */
#define FW_STARTUP_LQ_MAX          131072 /* ... 2.0 */
#define FW_STARTUP_LQ_TOL_SHIFT    5      /* dead band: ratios within [32/33, 33/32] of 1 are 1 */

typedef struct {
    int32_t v_pulse;   /* pulse voltage, Q10 V (> 0) */
    int32_t n_on;      /* ticks of +v_pulse (and of -v_pulse) per direction, >= 1 */
    int32_t n_gap;     /* ticks of current control to zero after each pulse pair, >= 1 */
    int32_t k_gap;     /* gain of that control, Q16 V/A (Q10 V per Q10 A) */
    int32_t n_sweeps;  /* passes over the six directions, >= 1 */
    int32_t delay;     /* computation delay in ticks (0 or 1) */
    int32_t thr;       /* polarity threshold |p| / sum a_j, Q15 */
    uint32_t axis_off; /* added to arg B_2: 0 (L_d < L_q) or 2^31 (L_d > L_q) */
    int32_t a2_ref;    /* |B_2| the model predicts, Q10 A (>= 0; 0: hfi_gain stays 1) */
    int32_t aq_ref;    /* sum a_j - 2 |B_2| the model predicts, Q10 A (>= 0; 0: lq_gain 1) */
} fw_startup_cfg_t;

typedef struct {
    int64_t re1;                 /* Re B_1, Q25 A */
    int64_t im1;                 /* Im B_1, Q25 A */
    int64_t re2;                 /* Re B_2, Q25 A */
    int64_t im2;                 /* Im B_2, Q25 A */
    int64_t p;                   /* polarity metric Re(B_1 e^{-i theta_axis}), Q25 A */
    int32_t a[FW_STARTUP_N_DIR]; /* summed current rise per direction, Q10 A */
    int32_t v[2];                /* alpha, beta voltage to command this tick, Q10 V */
    int32_t i0_al;               /* alpha current before the running pulse, Q10 A */
    int32_t i0_be;               /* beta current before the running pulse, Q10 A */
    int32_t tick;                /* ticks of the sequence done */
    int32_t result;              /* FW_STARTUP_FROM_SATURATION, _INCONCLUSIVE, _NO_RESPONSE */
    uint32_t prior;              /* estimate before the sequence (breaks a tie) */
    uint32_t theta;              /* the estimated electrical angle, binary angle */
    int32_t hfi_gain;            /* a2_ref / |B_2|: the demodulator's normalization factor, Q16 */
    int32_t lq_gain;             /* the motor's L_q over the model's, Q16 */
} fw_startup_state_t;

/** fw_startup_start(s, 0); FW_ERR_STARTUP if a cfg field is out of range, else FW_OK. */
fw_status_t fw_startup_init(fw_startup_state_t *s, const fw_startup_cfg_t *c);

/** Begin a new sequence; prior (binary angle) is kept by an inconclusive polarity. */
void fw_startup_start(fw_startup_state_t *s, uint32_t prior);

/** Ticks of the whole sequence: n_sweeps 6 (2 n_on + n_gap). */
int64_t fw_startup_length(const fw_startup_cfg_t *c);

/** One tick: measured alpha, beta currents (Q10 A) in, s->v the voltage to command; 1 on the
 * tick that completes the sequence (after fw_startup_estimate), else 0. */
int32_t fw_startup_step(fw_startup_state_t *s, const fw_startup_cfg_t *c, int64_t i_al,
                        int64_t i_be);

/** theta, result, hfi_gain and lq_gain from the summed responses a[]. */
void fw_startup_estimate(fw_startup_state_t *s, const fw_startup_cfg_t *c);

/** a2_ref / mag in Q16 (mag = |B_2| in Q10 A, < 2^31) outside the dead band
 * 2^-FW_STARTUP_GAIN_TOL_SHIFT, moved towards 1 by it, clamped to [FW_STARTUP_GAIN_MIN,
 * FW_STARTUP_GAIN_MAX]; FW_STARTUP_GAIN_ONE when a2_ref or |B_2| is 0 (startup.py hfi_gain). */
int32_t fw_startup_hfi_gain(const fw_startup_cfg_t *c, int64_t mag);

/** aq_ref / (m0 - 2 mag) in Q16 (m0 = sum a_j, mag = |B_2|, both Q10 A) outside the
 * dead band 2^-FW_STARTUP_LQ_TOL_SHIFT, moved towards 1 by it, clamped to
 * [FW_STARTUP_LQ_MIN, FW_STARTUP_LQ_MAX]; FW_STARTUP_GAIN_ONE when aq_ref is 0 or
 * m0 - 2 |B_2| <= 0 (startup.py lq_gain: the motor's L_q over the model's). */
int32_t fw_startup_lq_gain(const fw_startup_cfg_t *c, int64_t m0, int64_t mag);
/* cffi-end */

#endif /* FW_STARTUP_H */
