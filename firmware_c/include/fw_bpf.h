/*
 * fw_bpf.h - band-pass biquad at the carrier frequency; Python twin: sim/fw_ref/bpf.py.
 *
 * RBJ constant-peak band-pass (unity gain, zero phase at f_h; zero at DC and Nyquist):
 * y[k] = b0 (x[k] - x[k-2]) - a1 y[k-1] - a2 y[k-2]. x - y is the notch at f_h.
 * x in Q10 A; y kept in Q16 A (FW_BPF_Y_GUARD = 6 guard bits); coefficients Q28.
 */
#ifndef FW_BPF_H
#define FW_BPF_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_BPF_Q_COEF  28
#define FW_BPF_Y_GUARD 6

typedef struct {
    int32_t b0; /* Q28 */
    int32_t a1; /* Q28 (negative for f_h < f_s / 4) */
    int32_t a2; /* Q28 */
} fw_bpf_cfg_t;

typedef struct {
    int32_t x1; /* x[k-1], Q10 A */
    int32_t x2; /* x[k-2], Q10 A */
    int32_t y1; /* y[k-1], Q16 A */
    int32_t y2; /* y[k-2], Q16 A */
} fw_bpf_state_t;

/** Zero the delay line; FW_OK, or FW_ERR_BPF if the poles are not inside the unit circle. */
fw_status_t fw_bpf_init(fw_bpf_state_t *s, const fw_bpf_cfg_t *c);

/** Filter one sample x (Q10 A, |x| < 2^31); returns the band-passed sample, Q10 A. */
int32_t fw_bpf_step(fw_bpf_state_t *s, const fw_bpf_cfg_t *c, int64_t x);
/* cffi-end */

#endif /* FW_BPF_H */
