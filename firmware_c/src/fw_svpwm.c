/* fw_svpwm.c - SVPWM; Python twin: sim/fw_ref/svpwm.py (formats in fw_svpwm.h). */
#include "fw_svpwm.h"

#include "fw_formats.h"
#include "fw_qmath.h"
#include "fw_transforms.h"

static uint16_t fw_svpwm_duty(int64_t v, int32_t k_duty)
{
    int64_t d = (FW_DUTY_ONE >> 1) + fw_rshift_round(v * k_duty, 16);
    if (d < 0) {
        return 0;
    }
    if (d > FW_DUTY_ONE) {
        return FW_DUTY_ONE;
    }
    return (uint16_t)d;
}

static int64_t fw_svpwm_max(int64_t a, int64_t b)
{
    return a > b ? a : b;
}

static int64_t fw_svpwm_min(int64_t a, int64_t b)
{
    return a < b ? a : b;
}

void fw_svpwm_step(const fw_svpwm_cfg_t *c, int32_t v_al, int32_t v_be, uint16_t *duty)
{
    int64_t va = v_al;
    int64_t hb = fw_rshift_round((int64_t)v_be * FW_K_SQRT3_2, 15);
    int64_t ha = fw_rshift_round(va, 1);
    int64_t vb = -ha + hb;
    int64_t vc = -ha - hb;
    int64_t vmax = fw_svpwm_max(va, fw_svpwm_max(vb, vc));
    int64_t vmin = fw_svpwm_min(va, fw_svpwm_min(vb, vc));
    int64_t v0 = -fw_rshift_round(vmax + vmin, 1);
    int64_t span = vmax - vmin;
    int64_t vdc = c->v_dc;
    va += v0;
    vb += v0;
    vc += v0;
    if (span > vdc) {
        va = fw_mul_div_trunc(va, vdc, span);
        vb = fw_mul_div_trunc(vb, vdc, span);
        vc = fw_mul_div_trunc(vc, vdc, span);
    }
    duty[0] = fw_svpwm_duty(va, c->k_duty);
    duty[1] = fw_svpwm_duty(vb, c->k_duty);
    duty[2] = fw_svpwm_duty(vc, c->k_duty);
}
