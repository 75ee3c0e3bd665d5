/* fw_startup.c - start-up pulses and estimate; Python twin: sim/fw_ref/startup.py. */
#include "fw_startup.h"

#include "fw_cordic.h"
#include "fw_qmath.h"

/* cos, sin of each direction g_j (j 60 degrees as binary angles, rounded: startup.DIRECTIONS)
 * and of 2 g_j, Q15 (fw_cos_q15 / fw_sin_q15 of them): startup.DIR_CS */
static const int32_t fw_startup_dir_cs[FW_STARTUP_N_DIR][4] = {
    {32767, 0, 32767, 0},  {16383, 28377, -16383, 28377},   {-16383, 28377, -16383, -28377},
    {-32767, 0, 32767, 0}, {-16383, -28377, -16383, 28377}, {16383, -28377, -16383, -28377}};
/* direction order of the even and the odd sweeps: startup.ORDER */
static const uint_least8_t fw_startup_order[2][FW_STARTUP_N_DIR] = {{0, 3, 1, 4, 2, 5},
                                                                    {3, 0, 4, 1, 5, 2}};

fw_status_t fw_startup_init(fw_startup_state_t *s, const fw_startup_cfg_t *c)
{
    fw_startup_start(s, 0u);
    if (c->v_pulse <= 0 || c->n_on < 1 || c->n_gap < 1 || c->n_sweeps < 1) {
        return FW_ERR_STARTUP;
    }
    if (c->delay < 0 || c->delay > 1 || c->thr < 0 || c->k_gap < 0 || c->a2_ref < 0 ||
        c->aq_ref < 0) {
        return FW_ERR_STARTUP;
    }
    return FW_OK;
}

void fw_startup_start(fw_startup_state_t *s, uint32_t prior)
{
    int j;
    s->re1 = 0;
    s->im1 = 0;
    s->re2 = 0;
    s->im2 = 0;
    s->p = 0;
    for (j = 0; j < FW_STARTUP_N_DIR; j++) {
        s->a[j] = 0;
    }
    s->v[0] = 0;
    s->v[1] = 0;
    s->i0_al = 0;
    s->i0_be = 0;
    s->tick = 0;
    s->result = 0;
    s->prior = prior;
    s->theta = prior;
    s->hfi_gain = FW_STARTUP_GAIN_ONE;
    s->lq_gain = FW_STARTUP_GAIN_ONE;
}

int64_t fw_startup_length(const fw_startup_cfg_t *c)
{
    return (int64_t)c->n_sweeps * FW_STARTUP_N_DIR * (2 * (int64_t)c->n_on + c->n_gap);
}

int32_t fw_startup_step(fw_startup_state_t *s, const fw_startup_cfg_t *c, int64_t i_al,
                        int64_t i_be)
{
    int64_t per = 2 * (int64_t)c->n_on + c->n_gap;
    int64_t t = s->tick;
    int64_t sweep;
    int64_t k;
    int32_t j;
    int64_t u;
    int64_t cg;
    int64_t sg;
    if (t >= 0 && per * FW_STARTUP_N_DIR <= (int64_t)UINT32_MAX) {
        /* both operands in [0, 2^32): the 32-bit unsigned quotients and remainder are the
         * 64-bit ones (no libgcc 64-bit division) */
        uint32_t t32 = (uint32_t)t;
        uint32_t p32 = (uint32_t)per;
        sweep = t32 / (p32 * FW_STARTUP_N_DIR);
        k = t32 / p32;
        u = t32 % p32;
    } else {
        sweep = t / (per * FW_STARTUP_N_DIR);
        k = t / per;
        u = t % per;
    }
    j = fw_startup_order[sweep % 2][k % FW_STARTUP_N_DIR];
    cg = fw_startup_dir_cs[j][0];
    sg = fw_startup_dir_cs[j][1];
    if (u == c->delay) {
        s->i0_al = (int32_t)i_al;
        s->i0_be = (int32_t)i_be;
    }
    if (u == (int64_t)c->n_on + c->delay) {
        int64_t rise = (i_al - s->i0_al) * cg + (i_be - s->i0_be) * sg;
        s->a[j] = (int32_t)(s->a[j] + fw_rshift_round(rise, 15));
    }
    if (u < 2 * (int64_t)c->n_on) {
        int64_t v = (u < c->n_on) ? (int64_t)c->v_pulse : -(int64_t)c->v_pulse;
        s->v[0] = (int32_t)fw_rshift_round(v * cg, 15);
        s->v[1] = (int32_t)fw_rshift_round(v * sg, 15);
    } else {
        int64_t lim = c->v_pulse;
        s->v[0] = (int32_t)fw_clamp(-fw_rshift_round(i_al * c->k_gap, 16), lim);
        s->v[1] = (int32_t)fw_clamp(-fw_rshift_round(i_be * c->k_gap, 16), lim);
    }
    s->tick = s->tick + 1;
    if ((int64_t)s->tick < fw_startup_length(c)) {
        return 0;
    }
    fw_startup_estimate(s, c);
    return 1;
}

void fw_startup_estimate(fw_startup_state_t *s, const fw_startup_cfg_t *c)
{
    int64_t re1 = 0;
    int64_t im1 = 0;
    int64_t re2 = 0;
    int64_t im2 = 0;
    int64_t m0 = 0;
    int64_t b_re;
    int64_t b_im;
    int64_t mag;
    int64_t p;
    uint32_t th2;
    uint32_t th_a;
    int j;
    for (j = 0; j < FW_STARTUP_N_DIR; j++) {
        int64_t a = s->a[j];
        re1 += a * fw_startup_dir_cs[j][0];
        im1 += a * fw_startup_dir_cs[j][1];
        re2 += a * fw_startup_dir_cs[j][2];
        im2 += a * fw_startup_dir_cs[j][3];
        m0 += a;
    }
    s->re1 = re1;
    s->im1 = im1;
    s->re2 = re2;
    s->im2 = im2;
    if (m0 <= 0) {
        s->p = 0;
        s->theta = s->prior;
        s->result = FW_STARTUP_NO_RESPONSE;
        return;
    }
    b_re = fw_rshift_round(re2, 15);
    b_im = fw_rshift_round(im2, 15);
    mag = fw_isqrt(b_re * b_re + b_im * b_im);
    s->hfi_gain = fw_startup_hfi_gain(c, mag);
    s->lq_gain = fw_startup_lq_gain(c, m0, mag);
    th2 = fw_cordic_atan2(b_im, b_re);
    th_a = (th2 + c->axis_off) >> 1;
    p = fw_rshift_round(re1 * fw_cos_q15(th_a) + im1 * fw_sin_q15(th_a), 15);
    s->p = p;
    if ((p < 0 ? -p : p) >= (int64_t)c->thr * m0) {
        s->result = FW_STARTUP_FROM_SATURATION;
        s->theta = (p > 0) ? th_a : th_a + 0x80000000u;
        return;
    }
    s->result = FW_STARTUP_INCONCLUSIVE;
    s->theta = (fw_angle_diff(th_a, s->prior) <= 0x40000000 &&
                fw_angle_diff(th_a, s->prior) >= -0x40000000)
                   ? th_a
                   : th_a + 0x80000000u;
}

/* A ratio r (Q16) moved towards 1 by the band 2^-shift: r / (1 + t) above 1 + t, r (1 + t)
 * below 1 / (1 + t), else exactly 1 (startup._dead_band). */
static int64_t fw_startup_dead_band(int64_t r, int shift)
{
    int64_t n = (int64_t)1 << shift;
    if (r * n > (n + 1) * FW_STARTUP_GAIN_ONE) {
        return fw_div_trunc(r * n, n + 1);
    }
    if (r * (n + 1) < n * FW_STARTUP_GAIN_ONE) {
        return fw_div_trunc(r * (n + 1), n);
    }
    return FW_STARTUP_GAIN_ONE;
}

int32_t fw_startup_hfi_gain(const fw_startup_cfg_t *c, int64_t mag)
{
    int64_t g;
    if (c->a2_ref == 0 || mag == 0) {
        return FW_STARTUP_GAIN_ONE;
    }
    g = fw_startup_dead_band(fw_div_trunc((int64_t)c->a2_ref * 65536, mag),
                             FW_STARTUP_GAIN_TOL_SHIFT);
    if (g < FW_STARTUP_GAIN_MIN) {
        return FW_STARTUP_GAIN_MIN;
    }
    return g > FW_STARTUP_GAIN_MAX ? FW_STARTUP_GAIN_MAX : (int32_t)g;
}

int32_t fw_startup_lq_gain(const fw_startup_cfg_t *c, int64_t m0, int64_t mag)
{
    int64_t aq = m0 - 2 * mag;
    int64_t g;
    if (c->aq_ref == 0 || aq <= 0) {
        return FW_STARTUP_GAIN_ONE;
    }
    g = fw_startup_dead_band(fw_div_trunc((int64_t)c->aq_ref * 65536, aq), FW_STARTUP_LQ_TOL_SHIFT);
    if (g < FW_STARTUP_LQ_MIN) {
        return FW_STARTUP_LQ_MIN;
    }
    return g > FW_STARTUP_LQ_MAX ? FW_STARTUP_LQ_MAX : (int32_t)g;
}
