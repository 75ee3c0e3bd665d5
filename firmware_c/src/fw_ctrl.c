/* fw_ctrl.c - the controller tick; Python twin: sim/fw_ref/ctrl.py (formats in fw_ctrl.h). */
#include "fw_ctrl.h"

#include <stddef.h>

#include "fw_qmath.h"
#include "fw_transforms.h"

/* FW_PERTURB_K_ADV (test builds only) adds to cfg.k_adv: proves lock-step can fail. */
#ifndef FW_PERTURB_K_ADV
#define FW_PERTURB_K_ADV 0
#endif

/** st if it is an error already, else next: the first invalid part wins. */
static fw_status_t fw_ctrl_first(fw_status_t st, fw_status_t next)
{
    return (st != FW_OK) ? st : next;
}

int32_t fw_ctrl_actor_ok(const fw_mlp_model_t *actor)
{
    if (fw_mlp_validate(actor, (uint32_t)(2 * FW_CTRL_MLP_MAX_WIDTH)) != FW_OK) {
        return 0; /* NULL, an invalid model, or wider than mlp_scratch holds */
    }
    if ((actor->n_in != 5u && actor->n_in != 6u) || actor->n_out != 1u) {
        return 0;
    }
    return 1;
}

fw_status_t fw_ctrl_init(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                         const fw_mlp_model_t *actor)
{
    /* every block init runs (each resets its state); the first non-FW_OK code is the status */
    fw_status_t st = fw_pi_init(&s->id_pi, &c->id_pi);
    int32_t bad;
    int k;
    st = fw_ctrl_first(st, fw_pi_init(&s->iq_pi, &c->iq_pi));
    st = fw_ctrl_first(st, fw_pi_init(&s->w_pi, &c->w_pi));
    st = fw_ctrl_first(st, fw_bpf_init(&s->bpf_d, &c->bpf));
    st = fw_ctrl_first(st, fw_bpf_init(&s->bpf_q, &c->bpf));
    st = fw_ctrl_first(st, fw_bpf_init(&s->bpf_h, &c->bpf_h));
    st = fw_ctrl_first(st, fw_carrier_init(&s->carrier, &c->carrier));
    st = fw_ctrl_first(st, fw_demod_init(&s->demod, &c->demod));
    st = fw_ctrl_first(st, fw_observer_init(&s->obs, &c->obs));
    st = fw_ctrl_first(st, fw_vh_law_init(&s->vh, &c->vh));
    bad = c->n_slow < 1 || c->adc_gain <= 0 || c->k_avg <= 0 || c->v_lim <= 0;
    bad = bad || c->iq_filt_shift < 0 || c->iq_filt_shift > 15;
    bad = bad || c->svpwm.v_dc <= 0 || c->svpwm.k_duty <= 0;
    st = fw_ctrl_first(st, bad ? FW_ERR_CTRL : FW_OK);
    if (c->vh.policy == FW_VH_ACTOR && fw_ctrl_actor_ok(actor) == 0) {
        st = fw_ctrl_first(st, FW_ERR_ACTOR);
    }
    fw_demod_set_vh(&s->demod, &c->demod, s->vh.vh);
    s->acc_id = 0;
    s->acc_iq = 0;
    s->acc_w = 0;
    s->acc_te = 0;
    s->i_alpha = 0;
    s->i_beta = 0;
    s->i_d = 0;
    s->i_q = 0;
    s->i_d_lf = 0;
    s->i_q_lf = 0;
    s->i_qh = 0;
    s->id_ref = 0;
    s->iq_ref = 0;
    s->iq_cmd = 0;
    s->v_d = 0;
    s->v_q = 0;
    s->v_alpha = 0;
    s->v_beta = 0;
    s->te_hat = 0;
    s->slow_count = 0;
    s->acc_n = 0;
    for (k = 0; k < 6; k++) {
        s->obs_vec[k] = 0;
    }
    s->actor_out[0] = 0;
    for (k = 0; k < 2 * FW_CTRL_MLP_MAX_WIDTH; k++) {
        s->mlp_scratch[k] = 0;
    }
    return st;
}

int32_t fw_ctrl_torque_estimate(const fw_ctrl_cfg_t *c, int64_t i_d, int64_t i_q)
{
    int64_t t = fw_rshift_round(i_q * c->k_t, 16);
    t += fw_rshift_round(fw_rshift_round(i_d * i_q, 10) * c->k_rel, 24);
    return fw_sat32(t);
}

void fw_ctrl_form_obs(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, int16_t *out)
{
    int64_t k = c->k_avg;
    int64_t i_d = fw_rshift_round(s->acc_id * k, 16);
    int64_t i_q = fw_rshift_round(s->acc_iq * k, 16);
    int64_t w = fw_rshift_round(s->acc_w * k, 16);
    int64_t te = fw_rshift_round(s->acc_te * k, 16);
    out[0] = fw_sat16(fw_rshift_round(i_d, 2));
    out[1] = fw_sat16(fw_rshift_round(i_q, 2));
    out[2] = fw_sat16(fw_rshift_round(w * c->k_obs_w, 30));
    out[3] = fw_sat16(te);
    out[4] = fw_sat16(s->obs.tl);
    out[5] = fw_sat16((int64_t)s->vh.vh * 4); /* V_h Q10 -> Q12 */
}

void fw_ctrl_slow_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                       const fw_mlp_model_t *actor, int64_t w_ref, int64_t vh_cmd)
{
    int64_t k = c->k_avg;
    int64_t w_avg = fw_rshift_round(s->acc_w * k, 16);
    int64_t iq_avg = fw_rshift_round(s->acc_iq * k, 16);
    int64_t lim = c->w_pi.out_max;
    int64_t iq;
    int64_t dvh;
    int64_t vh;
    fw_ctrl_form_obs(s, c, s->obs_vec);
    if (s->acc_n == 0) {
        w_avg = s->obs.w;
    }
    s->acc_id = 0;
    s->acc_iq = 0;
    s->acc_w = 0;
    s->acc_te = 0;
    s->acc_n = 0;
    iq = fw_pi_step(&s->w_pi, &c->w_pi, w_ref - w_avg);
    iq += fw_rshift_round((int64_t)s->obs.tl * c->k_tl_iq, 16);
    iq = iq > -lim ? iq : -lim;
    s->iq_ref = (int32_t)(iq < lim ? iq : lim);
    s->id_ref = 0;
    if (c->vh.policy == FW_VH_ACTOR) {
        fw_mlp_step(actor, s->obs_vec, s->mlp_scratch, s->actor_out);
        dvh = fw_vh_law_command_dvh(&s->vh, &c->vh, fw_vh_law_actor_cmd(&c->vh, s->actor_out[0]));
    } else {
        dvh = fw_vh_law_target_dvh(&s->vh, &c->vh, iq_avg, w_avg, vh_cmd);
    }
    vh = fw_vh_law_step(&s->vh, &c->vh, dvh);
    fw_demod_set_vh(&s->demod, &c->demod, vh);
}

void fw_ctrl_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                  const fw_mlp_model_t *actor, const fw_ctrl_in_t *restrict in,
                  fw_ctrl_out_t *restrict out)
{
    int64_t g = c->adc_gain;
    int64_t ia = fw_rshift_round(((int64_t)in->adc[0] - c->adc_offset[0]) * g, 16);
    int64_t ib = fw_rshift_round(((int64_t)in->adc[1] - c->adc_offset[1]) * g, 16);
    int64_t ic = fw_rshift_round(((int64_t)in->adc[2] - c->adc_offset[2]) * g, 16);
    uint32_t theta = s->obs.theta;
    int32_t al;
    int32_t be;
    int32_t i_d;
    int32_t i_q;
    int64_t i_d_lf;
    int64_t i_q_lf;
    int32_t i_qh;
    int32_t te;
    uint32_t phase;
    int32_t e;
    int64_t w;
    int64_t wld;
    int64_t wlq;
    int64_t ff_d;
    int64_t ff_q;
    int64_t vmax;
    int64_t pd;
    int64_t pq;
    int64_t v_d;
    int64_t v_q;
    int64_t mag;
    int64_t adv;
    int32_t v_al;
    int32_t v_be;

    fw_transforms_clarke(ia, ib, ic, &al, &be);
    fw_transforms_park(al, be, theta, &i_d, &i_q);
    i_d_lf = (int64_t)i_d - fw_bpf_step(&s->bpf_d, &c->bpf, i_d);
    i_q_lf = (int64_t)i_q - fw_bpf_step(&s->bpf_q, &c->bpf, i_q);
    i_qh = fw_bpf_step(&s->bpf_h, &c->bpf_h, (int64_t)i_q - s->i_q);
    te = fw_ctrl_torque_estimate(c, i_d_lf, i_q_lf);
    s->i_alpha = al;
    s->i_beta = be;
    s->i_d = i_d;
    s->i_q = i_q;
    s->i_d_lf = (int32_t)i_d_lf;
    s->i_q_lf = (int32_t)i_q_lf;
    s->i_qh = i_qh;
    s->te_hat = te;

    if (s->slow_count == 0) {
        fw_ctrl_slow_step(s, c, actor, in->w_ref, in->vh_cmd);
        s->slow_count = c->n_slow - 1;
    } else {
        s->slow_count = s->slow_count - 1;
    }
    s->acc_id += i_d_lf;
    s->acc_iq += i_q_lf;
    s->acc_w += s->obs.w;
    s->acc_te += te;
    s->acc_n += 1;

    s->iq_cmd =
        (int32_t)(s->iq_cmd + fw_rshift_round((int64_t)s->iq_ref - s->iq_cmd, c->iq_filt_shift));
    phase = fw_carrier_step(&s->carrier, &c->carrier);
    e = fw_demod_step(&s->demod, &c->demod, i_qh, phase);

    w = s->obs.w;
    wld = fw_rshift_round(w * c->k_ld, 24);
    wlq = fw_rshift_round(w * c->k_lq, 24);
    ff_d = -fw_rshift_round(wlq * i_q_lf, 16);
    ff_q = fw_rshift_round(wld * i_d_lf, 16) + fw_rshift_round(w * c->k_psi, 24);
    /* voltage limit: a circle of radius v_lim - V_h for (v_d*, v_q*) so the carrier always
     * fits; each PI limited to what its axis may use after its decoupling term; a vector
     * outside the circle is scaled back, keeping its angle */
    vmax = (int64_t)c->v_lim - s->vh.vh;
    vmax = vmax > 1 ? vmax : 1;
    pd = fw_pi_step_lim(&s->id_pi, &c->id_pi, (int64_t)s->id_ref - i_d_lf, -vmax - ff_d,
                        vmax - ff_d);
    pq = fw_pi_step_lim(&s->iq_pi, &c->iq_pi, (int64_t)s->iq_cmd - i_q_lf, -vmax - ff_q,
                        vmax - ff_q);
    v_d = fw_clamp(pd + ff_d, vmax);
    v_q = fw_clamp(pq + ff_q, vmax);
    /* isqrt(v_d^2 + v_q^2) > vmax exactly when v_d^2 + v_q^2 >= (vmax + 1)^2: the root only
     * on the scale-back branch */
    mag = v_d * v_d + v_q * v_q;
    if (mag > vmax * vmax + 2 * vmax) {
        mag = fw_isqrt(mag);
        v_d = fw_mul_div_trunc(v_d, vmax, mag);
        v_q = fw_mul_div_trunc(v_q, vmax, mag);
    }
    v_d += fw_rshift_round((int64_t)s->vh.vh * fw_sin_q15(phase), 15);
    s->v_d = (int32_t)v_d;
    s->v_q = (int32_t)v_q;

    adv = fw_rshift_round(w * ((int64_t)c->k_adv + FW_PERTURB_K_ADV), 8);
    fw_transforms_inv_park(v_d, v_q, theta + (uint32_t)adv, &v_al, &v_be);
    s->v_alpha = v_al;
    s->v_beta = v_be;
    fw_svpwm_step(&c->svpwm, v_al, v_be, out->duty);

    fw_observer_step(&s->obs, &c->obs, e, te);
}
