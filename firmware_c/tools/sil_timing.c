/* sil_timing.c - host-only timing wrappers of the SIL harness (see sil_timing.h). POSIX. */
#define _POSIX_C_SOURCE 199309L

#include "sil_timing.h"

#include <time.h>

int64_t fw_sil_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + (int64_t)ts.tv_nsec;
}

int64_t fw_sil_ctrl_step_timed(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c,
                               const fw_mlp_model_t *actor, const fw_ctrl_in_t *in,
                               fw_ctrl_out_t *out)
{
    int64_t t0 = fw_sil_now_ns();
    fw_ctrl_step(s, c, actor, in, out);
    return fw_sil_now_ns() - t0;
}

int64_t fw_sil_tick(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, const fw_mlp_model_t *actor,
                    fw_ctrl_in_t *in, fw_ctrl_out_t *out, const int32_t *adc, int32_t adc_vdc,
                    int32_t w_ref, int32_t vh_cmd, double *duty_f)
{
    int64_t ns;
    int j;
    for (j = 0; j < 3; j++) {
        in->adc[j] = adc[j];
    }
    in->adc_vdc = adc_vdc;
    in->w_ref = w_ref;
    in->vh_cmd = vh_cmd;
    ns = fw_sil_ctrl_step_timed(s, c, actor, in, out);
    for (j = 0; j < 3; j++) {
        duty_f[j] = (double)out->duty[j] / 32768.0;
    }
    return ns;
}

int64_t fw_sil_actor_timed(const fw_mlp_model_t *actor, const int16_t *obs, int16_t *scratch,
                           int32_t *out)
{
    int64_t t0 = fw_sil_now_ns();
    fw_mlp_step(actor, obs, scratch, out);
    return fw_sil_now_ns() - t0;
}

void fw_sil_run(fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, const fw_mlp_model_t *actor,
                const fw_ctrl_in_t *ins, int64_t n, fw_ctrl_out_t *outs, fw_ctrl_state_t *states,
                int64_t *ns)
{
    int64_t k;
    for (k = 0; k < n; k++) {
        ns[k] = fw_sil_ctrl_step_timed(s, c, actor, &ins[k], &outs[k]);
        states[k] = *s;
    }
}
