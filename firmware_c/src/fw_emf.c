/* fw_emf.c - back-EMF observer; Python twin: sim/fw_ref/emf.py (formats in fw_emf.h). */
#include "fw_emf.h"

#include "fw_cordic.h"
#include "fw_qmath.h"
#include "fw_transforms.h"

fw_status_t fw_emf_init(fw_emf_state_t *s, const fw_emf_cfg_t *c)
{
    int k;
    s->x_al = 0;
    s->x_be = 0;
    s->w_acc = 0;
    for (k = 0; k < 2; k++) {
        s->v_al[k] = 0;
        s->v_be[k] = 0;
    }
    s->i_al = 0;
    s->i_be = 0;
    s->eta_al = 0;
    s->eta_be = 0;
    s->theta = 0;
    s->pll_theta = 0;
    s->w = 0;
    s->psi = c->psi_f;
    s->k_lq = c->k_lq;
    if (c->k_ts <= 0 || c->k_r < 0 || c->k_lq < 0 || c->k_g < 0 || c->k_g > (INT32_C(1) << 24)) {
        return FW_ERR_EMF;
    }
    if (c->psi_f <= 0 || c->x_max <= c->psi_f || c->pll_kp < 0 || c->pll_ki < 0 || c->w_max <= 0) {
        return FW_ERR_EMF;
    }
    if (c->delay < 0 || c->delay > 1 || c->v_dt < 0 || c->k_idead < 0 || c->k_gw < 0) {
        return FW_ERR_EMF;
    }
    if (c->psi_shift < 0 || c->psi_shift > 15 || c->i_psi < 0) {
        return FW_ERR_EMF;
    }
    if (c->psi_lo <= 0 || c->psi_lo > c->psi_f || c->psi_hi < c->psi_f ||
        (int64_t)c->psi_hi > 2 * (int64_t)c->psi_f) {
        return FW_ERR_EMF;
    }
    return FW_OK;
}

/** eta from the flux and the currents, and its angle. */
static void fw_emf_angle(fw_emf_state_t *s, int64_t i_al, int64_t i_be)
{
    s->eta_al = fw_sat32(fw_rshift_round(s->x_al - fw_rshift_round(i_al * s->k_lq, 8), 10));
    s->eta_be = fw_sat32(fw_rshift_round(s->x_be - fw_rshift_round(i_be * s->k_lq, 8), 10));
    s->theta = fw_cordic_atan2(s->eta_be, s->eta_al);
}

/** The voltage a leg loses to the dead time v_dt (Q10 V) at phase current i (Q10 A), Q10 V. */
static int64_t fw_emf_dead_time(const fw_emf_cfg_t *c, int64_t v_dt, int64_t i)
{
    int64_t x = fw_clamp(fw_rshift_round(i * c->k_idead, 16), (int64_t)1 << 15);
    return -fw_rshift_round(v_dt * x, 15);
}

int64_t fw_emf_gain(const fw_emf_cfg_t *c, int64_t w, int64_t p)
{
    int64_t cap;
    if ((p > 0 && w > 0) || (p < 0 && w < 0)) {
        cap = fw_rshift_round((w < 0 ? -w : w) * c->k_gw, 16);
        return cap < c->k_g ? cap : c->k_g;
    }
    return c->k_g;
}

void fw_emf_adapt_psi(fw_emf_state_t *s, const fw_emf_cfg_t *c, int64_t err, int64_t g,
                      int64_t i_al, int64_t i_be, int64_t free)
{
    int64_t p;
    int64_t d;
    int64_t psi;
    if (c->psi_shift == 0 || free == 0) {
        return;
    }
    if (i_al * i_al + i_be * i_be >= (int64_t)c->i_psi * c->i_psi) {
        return;
    }
    p = fw_rshift_round(s->psi, 10); /* Q20 Wb */
    d = fw_rshift_round_31(fw_rshift_round(p * fw_rshift_round(err, 10), 20) * g,
                           (uint32_t)(16 + c->psi_shift));
    psi = (int64_t)s->psi - d;
    psi = psi > c->psi_lo ? psi : c->psi_lo;
    s->psi = (int32_t)(psi < c->psi_hi ? psi : c->psi_hi);
}

void fw_emf_step(fw_emf_state_t *s, const fw_emf_cfg_t *c, int64_t i_al, int64_t i_be, int64_t v_dt,
                 int64_t free)
{
    int32_t d = c->delay;
    int64_t i_b = fw_rshift_round((int64_t)s->i_be * FW_K_SQRT3_2, 15) - ((int64_t)s->i_al >> 1);
    int64_t i_c = -fw_rshift_round((int64_t)s->i_be * FW_K_SQRT3_2, 15) - ((int64_t)s->i_al >> 1);
    int32_t dt_al;
    int32_t dt_be;
    int64_t v_al;
    int64_t v_be;
    int64_t r_al;
    int64_t r_be;
    int64_t x_al;
    int64_t x_be;
    int64_t e_al;
    int64_t e_be;
    int64_t err;
    int64_t dot;
    int64_t lam;
    int64_t g;
    int64_t lim = c->x_max;
    int64_t e;
    fw_transforms_clarke(fw_emf_dead_time(c, v_dt, s->i_al), fw_emf_dead_time(c, v_dt, i_b),
                         fw_emf_dead_time(c, v_dt, i_c), &dt_al, &dt_be);
    v_al = (int64_t)s->v_al[d] + dt_al;
    v_be = (int64_t)s->v_be[d] + dt_be;
    r_al = fw_rshift_round((i_al + s->i_al) * c->k_r, 17);
    r_be = fw_rshift_round((i_be + s->i_be) * c->k_r, 17);
    x_al = s->x_al + fw_rshift_round((v_al - r_al) * c->k_ts, 16);
    x_be = s->x_be + fw_rshift_round((v_be - r_be) * c->k_ts, 16);
    /* correction with the active flux of the new flux: (gamma/2) T_s eta (lambda^2 - |eta|^2) */
    e_al = fw_rshift_round(x_al - fw_rshift_round(i_al * s->k_lq, 8), 10); /* Q20 Wb */
    e_be = fw_rshift_round(x_be - fw_rshift_round(i_be * s->k_lq, 8), 10);
    e_al = fw_clamp(e_al, (int64_t)1 << 22);
    e_be = fw_clamp(e_be, (int64_t)1 << 22);
    /* lambda = psi_f + (L_d - L_q) i.eta / psi_f in Q20 Wb (i Q10 A, eta Q20 Wb) */
    dot = i_al * e_al + i_be * e_be;
    lam = fw_rshift_round(s->psi, 10) + fw_rshift_round(fw_rshift_round(dot, 10) * c->k_sal, 20);
    lam = lam > 0 ? lam : 0; /* in [0, 4 psi_f]: keeps the products below in int64 */
    lam = lam < fw_rshift_round(c->psi_f, 8) ? lam : fw_rshift_round(c->psi_f, 8);
    err = lam * lam - (e_al * e_al + e_be * e_be); /* Q40 Wb^2 */
    g = fw_emf_gain(c, s->w, e_al * i_be - e_be * i_al);
    x_al += fw_rshift_round(fw_rshift_round(e_al * fw_rshift_round(err, 10), 20) * g, 16);
    x_be += fw_rshift_round(fw_rshift_round(e_be * fw_rshift_round(err, 10), 20) * g, 16);
    fw_emf_adapt_psi(s, c, err, g, i_al, i_be, free);
    s->x_al = fw_clamp(x_al, lim);
    s->x_be = fw_clamp(x_be, lim);
    s->i_al = (int32_t)i_al;
    s->i_be = (int32_t)i_be;
    fw_emf_angle(s, i_al, i_be);
    e = fw_angle_diff(s->theta, s->pll_theta);
    s->pll_theta = s->pll_theta + (uint32_t)((int64_t)s->w + fw_rshift_round(c->pll_kp * e, 16));
    s->w_acc = fw_clamp(s->w_acc + c->pll_ki * e, (int64_t)c->w_max * 65536);
    s->w = fw_sat32(fw_rshift_round(s->w_acc, 16));
}

void fw_emf_command(fw_emf_state_t *s, int64_t v_al, int64_t v_be)
{
    s->v_al[1] = s->v_al[0];
    s->v_be[1] = s->v_be[0];
    s->v_al[0] = (int32_t)v_al;
    s->v_be[0] = (int32_t)v_be;
}

void fw_emf_pin(fw_emf_state_t *s, int64_t i_al, int64_t i_be, uint32_t theta, int64_t w)
{
    s->x_al = fw_rshift_round(i_al * s->k_lq, 8) +
              fw_rshift_round((int64_t)s->psi * fw_cos_q15(theta), 15);
    s->x_be = fw_rshift_round(i_be * s->k_lq, 8) +
              fw_rshift_round((int64_t)s->psi * fw_sin_q15(theta), 15);
    fw_emf_angle(s, i_al, i_be);
    s->pll_theta = theta;
    s->w_acc = w * 65536;
    s->w = fw_sat32(w);
}
