/*
 * fw_pi.h - PI controller with a clamped integrator (anti-windup); Python twin:
 * sim/fw_ref/pi.py.
 *
 * out = sat(rshift_round(kp err, kp_shift) + (integ >> ki_shift), lo, hi), then
 * integ += ki err, clamped to [lo, hi] * 2^ki_shift. Output in the output format (e.g. Q10 V),
 * err in the input format (e.g. Q10 A).
 */
#ifndef FW_PI_H
#define FW_PI_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    int32_t kp;       /* proportional gain: output LSB per input LSB, Q(kp_shift) */
    int32_t ki;       /* integral gain per call: output LSB per input LSB, Q(ki_shift) */
    int32_t kp_shift; /* fractional bits of kp (0..31) */
    int32_t ki_shift; /* fractional bits of ki and of the integrator (0..31) */
    int32_t out_min;  /* output lower limit, output format */
    int32_t out_max;  /* output upper limit, output format */
} fw_pi_cfg_t;

typedef struct {
    int64_t integ; /* integrator, output format Q(ki_shift) */
} fw_pi_state_t;

/** Zero the integrator; FW_OK, or FW_ERR_PI if a shift is outside 0..31 or out_min > out_max. */
fw_status_t fw_pi_init(fw_pi_state_t *s, const fw_pi_cfg_t *c);

/** One update with input err (saturated to int32); output clamped to [out_min, out_max]. */
int64_t fw_pi_step(fw_pi_state_t *s, const fw_pi_cfg_t *c, int64_t err);

/** As fw_pi_step with this call's limits [lo, hi] (lo <= hi) instead of the cfg's. */
int64_t fw_pi_step_lim(fw_pi_state_t *s, const fw_pi_cfg_t *c, int64_t err, int64_t lo, int64_t hi);
/* cffi-end */

#endif /* FW_PI_H */
