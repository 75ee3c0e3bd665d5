/*
 * sil_timing.h - host-only helpers of the software-in-the-loop harness (verify/):
 * fw_ctrl_step and the actor's fw_mlp_step timed with clock_gettime(CLOCK_MONOTONIC), and a
 * batch runner recording every tick's state and output (lock-step without a Python call per
 * tick).
 */
#ifndef SIL_TIMING_H
#define SIL_TIMING_H

#include <stdint.h>

#include "fw_ctrl.h"

/* cffi-begin */
/** Monotonic clock, ns. */
int64_t fw_sil_now_ns(void);

/** fw_ctrl_step(s, c, actor, in, out); returns its duration in ns (monotonic clock). */
int64_t fw_sil_ctrl_step_timed(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c,
                               const fw_mlp_model_t *actor, const fw_ctrl_in_t *in,
                               fw_ctrl_out_t *out);

/** One SIL tick of one motor: in->adc = adc[0..2], in->adc_vdc, in->w_ref, in->vh_cmd set, then
 * fw_ctrl_step timed as above (its duration in ns is returned), then duty_f[0..2] =
 * out->duty / 32768 (the plant's duty in [0, 1]). */
int64_t fw_sil_tick(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, const fw_mlp_model_t *actor,
                    fw_ctrl_in_t *in, fw_ctrl_out_t *out, const int32_t *adc, int32_t adc_vdc,
                    int32_t w_ref, int32_t vh_cmd, double *duty_f);

/** fw_mlp_step(actor, obs, scratch, out); returns its duration in ns. */
int64_t fw_sil_actor_timed(const fw_mlp_model_t *actor, const int16_t *obs, int16_t *scratch,
                           int32_t *out);

/** n ticks of fw_ctrl_step over ins[0..n-1]; after tick k, outs[k] and states[k] hold its
 * output and the state, ns[k] its duration (ns). */
void fw_sil_run(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, const fw_mlp_model_t *actor,
                const fw_ctrl_in_t *ins, int64_t n, fw_ctrl_out_t *outs, fw_ctrl_state_t *states,
                int64_t *ns);
/* cffi-end */

#endif /* SIL_TIMING_H */
