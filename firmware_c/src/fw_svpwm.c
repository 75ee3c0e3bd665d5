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

/* The int32 path of fw_svpwm_step for |v_al|, |v_be| <= FW_SVPWM_V32 (2^28 Q10 V: 262 kV, every
 * real voltage): |va| <= 2^28, |hb| < 0.87 2^28, |ha| <= 2^27, so |vb|, |vc| < 2^29, the sum
 * and span of the extremes < 2^30, |v0| < 2^29 and |va + v0| < 2^30. Every step is the int64
 * path's on the same integers (rshift_round(x, 1) = (x >> 1) + (x & 1)), none overflows. */
#define FW_SVPWM_V32 (INT32_C(1) << 28)

static int32_t fw_svpwm_half32(int32_t x)
{
    return (x >> 1) + (x & 1);
}

static void fw_svpwm_step32(const fw_svpwm_cfg_t *c, int32_t v_al, int32_t v_be, uint16_t *duty)
{
    int32_t va = v_al;
    int32_t hb = (int32_t)fw_rshift_round((int64_t)v_be * FW_K_SQRT3_2, 15);
    int32_t ha = fw_svpwm_half32(va);
    int32_t vb = -ha + hb;
    int32_t vc = -ha - hb;
    int32_t vmax = va > vb ? va : vb;
    int32_t vmin = va < vb ? va : vb;
    int32_t v0;
    int32_t span;
    vmax = vmax > vc ? vmax : vc;
    vmin = vmin < vc ? vmin : vc;
    v0 = -fw_svpwm_half32(vmax + vmin);
    span = vmax - vmin;
    va += v0;
    vb += v0;
    vc += v0;
    if (span > c->v_dc) {
        va = (int32_t)fw_mul_div_trunc(va, c->v_dc, span);
        vb = (int32_t)fw_mul_div_trunc(vb, c->v_dc, span);
        vc = (int32_t)fw_mul_div_trunc(vc, c->v_dc, span);
    }
    duty[0] = fw_svpwm_duty(va, c->k_duty);
    duty[1] = fw_svpwm_duty(vb, c->k_duty);
    duty[2] = fw_svpwm_duty(vc, c->k_duty);
}

/* The general path: any int32 input, int64 intermediates. */
static void fw_svpwm_step64(const fw_svpwm_cfg_t *c, int32_t v_al, int32_t v_be, uint16_t *duty)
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

void fw_svpwm_step(const fw_svpwm_cfg_t *c, int32_t v_al, int32_t v_be, uint16_t *duty)
{
    if (v_al >= -FW_SVPWM_V32 && v_al <= FW_SVPWM_V32 && v_be >= -FW_SVPWM_V32 &&
        v_be <= FW_SVPWM_V32) {
        fw_svpwm_step32(c, v_al, v_be, duty);
    } else {
        fw_svpwm_step64(c, v_al, v_be, duty);
    }
}
