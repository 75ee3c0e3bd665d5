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
/** Zero a snapshot (age 0: none held; ctrl._snap_clear). */
static void fw_ctrl_snap_clear(fw_ctrl_snap_t *p)
{
    p->integ = 0;
    p->theta = 0;
    p->w = 0;
    p->tl = 0;
    p->blend = 0;
    p->age = 0;
}

static fw_status_t fw_ctrl_first(fw_status_t st, fw_status_t next)
{
    return (st != FW_OK) ? st : next;
}

/** 1 if the DC-link measurement's cfg is valid (ctrl.vdc_cfg_ok): vdc_on 0, or 1 with
 * vdc_gain > 0, vdc_shift 1..15, v_dc / 4 <= vdc_min <= v_dc <= vdc_max <= 2 v_dc. */
static int32_t fw_ctrl_vdc_cfg_ok(const fw_ctrl_cfg_t *c)
{
    int64_t v_nom = c->svpwm.v_dc;
    int32_t ok;
    if (c->vdc_on == 0) {
        return 1;
    }
    ok = c->vdc_on == 1 && c->vdc_gain > 0 && c->vdc_shift >= 1 && c->vdc_shift <= 15;
    ok = ok && 4 * (int64_t)c->vdc_min >= v_nom && c->vdc_min <= v_nom;
    return ok && c->vdc_max >= v_nom && (int64_t)c->vdc_max <= 2 * v_nom;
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
    fw_status_t sq_st;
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
    bad = bad || c->k_vpred < 0;
    bad = bad || c->tl_ff_shift < 0 || c->tl_ff_shift > 15;
    bad = bad || c->k_w_emf < 256 || c->k_w_emf > FW_CTRL_K_W_EMF_MAX || c->k_w_db < 0;
    bad = bad || c->svpwm.v_dc <= 0 || c->svpwm.k_duty <= 0;
    bad = bad || c->startup_on < 0 || c->startup_on > 1 || c->k_tl_hold < 0 || c->n_hold < 0;
    bad = bad || fw_ctrl_vdc_cfg_ok(c) == 0;
    st = fw_ctrl_first(st, bad ? FW_ERR_CTRL : FW_OK);
    if (c->vh.policy == FW_VH_ACTOR && fw_ctrl_actor_ok(actor) == 0) {
        st = fw_ctrl_first(st, FW_ERR_ACTOR);
    }
    st = fw_ctrl_first(st, fw_startup_init(&s->su, &c->su));
    st = fw_ctrl_first(st, fw_emf_init(&s->emf, &c->emf));
    st = fw_ctrl_first(st, fw_handover_init(&c->ho));
    st = fw_ctrl_first(st, fw_lockloss_init(&s->lock, &c->lock));
    st = fw_ctrl_first(st, fw_fault_init(&s->fault, &c->fault));
    sq_st = fw_sqdemod_init(&s->sq, &c->sq);
    st = fw_ctrl_first(st, (c->injection == FW_CTRL_SQUARE) ? sq_st : FW_OK);
    if (c->injection != FW_CTRL_SINE && c->injection != FW_CTRL_SQUARE) {
        st = fw_ctrl_first(st, FW_ERR_SQDEMOD);
    }
    fw_demod_set_vh(&s->demod, &c->demod, s->vh.vh);
    fw_sqdemod_set_vh(&s->sq, &c->sq, s->vh.vh);
    s->acc_id = 0;
    s->acc_iq = 0;
    s->acc_w = 0;
    s->acc_te = 0;
    s->tl_lp = 0;
    s->i_alpha = 0;
    s->i_beta = 0;
    s->i_d = 0;
    s->i_q = 0;
    s->i_d_lf = 0;
    s->i_q_lf = 0;
    s->i_qh = 0;
    s->vq_drive_1 = 0;
    s->vq_drive_2 = 0;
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
    s->acc_e = 0;
    s->acc_vq = 0;
    s->mode = (c->startup_on == 1) ? FW_CTRL_DETECT : FW_CTRL_HFI;
    s->blend = 0;
    s->vh_app = (c->startup_on == 1) ? 0 : s->vh.vh;
    s->e_emf = 0;
    s->hold = 0;
    s->settle = 0;
    fw_ctrl_snap_clear(&s->snap_new);
    fw_ctrl_snap_clear(&s->snap_ok);
    s->vdc_lp = (int64_t)c->svpwm.v_dc * 65536;
    s->k_vdc = FW_CTRL_VDC_ONE;
    s->v_lim_link = c->v_lim;
    s->v_dt_link = c->emf.v_dt;
    s->vdc_seeded = 0;
    return st;
}

int32_t fw_ctrl_emf_used(const fw_ctrl_cfg_t *c)
{
    return (c->ho.enabled != 0 || c->lock.enabled != 0) ? 1 : 0;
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

/** The estimate jumps to (theta, w (BAPT)): load estimate, current and speed integrators,
 * i_q*, filters and demodulator restart from zero; the measured d, q currents of this tick
 * are turned into the new frame (ctrl._realign). */
static void fw_ctrl_realign(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                            uint32_t theta, int64_t w)
{
    int32_t i_d;
    int32_t i_q;
    s->obs.theta = theta;
    s->obs.w_acc = w * 65536;
    s->obs.w = fw_sat32(w);
    s->obs.tl_acc = 0;
    s->obs.tl = 0;
    s->tl_lp = 0;
    s->id_pi.integ = 0;
    s->iq_pi.integ = 0;
    s->w_pi.integ = 0;
    s->iq_ref = 0;
    s->iq_cmd = 0;
    (void)fw_bpf_init(&s->bpf_d, &c->bpf);
    (void)fw_bpf_init(&s->bpf_q, &c->bpf);
    (void)fw_bpf_init(&s->bpf_h, &c->bpf_h);
    s->demod.y = 0;
    s->demod.e = 0;
    fw_transforms_park(s->i_alpha, s->i_beta, s->obs.theta, &i_d, &i_q);
    s->i_d = i_d;
    s->i_q = i_q;
    s->i_d_lf = i_d;
    s->i_q_lf = i_q;
    s->sq.y = 0;
    s->sq.e = 0;
    s->sq.i1 = i_q;
    s->sq.i2 = i_q;
    s->vq_drive_1 = 0;
    s->vq_drive_2 = 0;
    s->settle = FW_CTRL_SETTLE_TICKS;
    fw_ctrl_snap_clear(&s->snap_new);
    fw_ctrl_snap_clear(&s->snap_ok);
}

/** The slow task's snapshots after the detector ran (ctrl._snapshot): a clean block promotes
 * snap_new (the state at its start) to snap_ok; snap_ok ages (up to roll_age + 1); snap_new
 * takes the state now. */
static void fw_ctrl_snapshot(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                             int32_t clean)
{
    if (clean) {
        s->snap_ok = s->snap_new;
        s->snap_ok.age = 0;
    }
    if ((s->snap_ok.age > 0 && s->snap_ok.age <= c->lock.roll_age) || clean) {
        s->snap_ok.age = s->snap_ok.age + 1;
    }
    s->snap_new.integ = s->w_pi.integ;
    s->snap_new.theta = s->obs.theta;
    s->snap_new.w = s->obs.w;
    s->snap_new.tl = s->obs.tl;
    s->snap_new.blend = s->blend;
}

/** ROLLBACK (ctrl._rollback): the estimate restarts from snap_ok, its angle carried forward
 * at its speed over its age, the speed integrator, load estimate and handover weight from it,
 * i_q* its integrator's, the EMF observer pinned to the new estimate. */
static void fw_ctrl_rollback(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c)
{
    int64_t integ = s->snap_ok.integ;
    int64_t w = s->snap_ok.w;
    int64_t tl = s->snap_ok.tl;
    uint32_t adv = (uint32_t)(w * c->n_slow) * (uint32_t)s->snap_ok.age; /* modulo 2^32 */
    int32_t iq;
    s->blend = s->snap_ok.blend;
    fw_ctrl_realign(s, c, s->snap_ok.theta + adv, w);
    s->obs.tl_acc = tl * 65536;
    s->obs.tl = fw_sat32(tl);
    s->tl_lp = tl * 65536;
    s->w_pi.integ = integ;
    iq = fw_sat32(integ >> c->w_pi.ki_shift);
    s->iq_ref = iq;
    s->iq_cmd = iq;
    fw_emf_pin(&s->emf, s->i_alpha, s->i_beta, s->obs.theta, s->obs.w);
}

/** One slow task of the start-up load hold (ctrl._load_hold): T_L_hat / K_t added to i_q*
 * for n_hold slow tasks, then handed to the speed integrator. */
static void fw_ctrl_load_hold(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c)
{
    s->hold = s->hold - 1;
    if (s->hold == 0) {
        int64_t ff = fw_rshift_round((int64_t)s->obs.tl * c->k_tl_hold, 16);
        int64_t one = (int64_t)1 << c->w_pi.ki_shift;
        int64_t top = (int64_t)c->w_pi.out_max * one;
        int64_t low = (int64_t)c->w_pi.out_min * one;
        int64_t integ = s->w_pi.integ + ff * one;
        integ = integ > low ? integ : low;
        s->w_pi.integ = integ < top ? integ : top;
    }
}

int64_t fw_ctrl_speed_feedback(const fw_ctrl_state_t *s, int64_t w_avg)
{
    return w_avg + fw_rshift_round(((int64_t)s->emf.w - w_avg) * s->blend, 15);
}

int64_t fw_ctrl_speed_error(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, int64_t err,
                            int64_t w_ref)
{
    int64_t db = c->k_w_db;
    int64_t inside = err > db ? db : (err < -db ? -db : err);
    int64_t g = fw_rshift_round(((int64_t)c->k_w_emf - 256) * s->blend, 15);
    if (!((err < 0 && w_ref > 0) || (err > 0 && w_ref < 0))) {
        return err;
    }
    return err + fw_rshift_round((err - inside) * g, 8);
}

int64_t fw_ctrl_q_step_predicted(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c)
{
    int64_t v;
    if (c->k_vpred == 0) {
        return 0;
    }
    v = c->emf.delay == 0 ? (int64_t)s->vq_drive_1 : (int64_t)s->vq_drive_2;
    v -= fw_rshift_round((int64_t)s->i_q_lf * c->emf.k_r, 16);
    return fw_rshift_round(v * c->k_vpred, 16);
}

int64_t fw_ctrl_tl_feedforward(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c)
{
    int64_t x = (int64_t)s->obs.tl * 65536; /* Q10 -> Q26 N·m */
    s->tl_lp = s->tl_lp + fw_rshift_round(x - s->tl_lp, c->tl_ff_shift);
    return fw_rshift_round(fw_rshift_round(s->tl_lp, 16) * c->k_tl_iq, 16);
}

/** Enter the safe state (ctrl._trip): mode FAULT, no current commands, no carrier. */
static void fw_ctrl_trip(fw_ctrl_state_t *s)
{
    s->mode = FW_CTRL_FAULT;
    s->id_ref = 0;
    s->iq_ref = 0;
    s->iq_cmd = 0;
    s->id_pi.integ = 0;
    s->iq_pi.integ = 0;
    s->w_pi.integ = 0;
    s->blend = 0;
    s->vh_app = 0;
}

void fw_ctrl_vdc_sample(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c, int32_t code)
{
    int64_t x = (int64_t)code * c->vdc_gain; /* Q26 V */
    if (s->vdc_seeded == 0) {
        s->vdc_lp = x;
        s->vdc_seeded = 1;
    } else {
        s->vdc_lp = s->vdc_lp + fw_rshift_round_31(x - s->vdc_lp, (uint32_t)c->vdc_shift);
    }
}

void fw_ctrl_vdc_update(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c)
{
    int64_t v = fw_rshift_round(s->vdc_lp, 16); /* Q10 V */
    int64_t v_nom = c->svpwm.v_dc;
    int64_t r_vdc;
    if (v < c->vdc_min && c->fault.enabled != 0 && s->mode != FW_CTRL_FAULT) {
        fw_fault_latch(&s->fault, FW_FAULT_VDC_LOW);
        fw_ctrl_trip(s);
    }
    v = v > c->vdc_min ? v : c->vdc_min;
    v = v < c->vdc_max ? v : c->vdc_max;
    s->k_vdc = (int32_t)((v_nom * 65536) / v); /* <= 4 2^16 (fw_ctrl_vdc_cfg_ok) */
    r_vdc = (v * 65536) / v_nom;               /* Q16, <= 2 2^16 */
    s->v_lim_link = (int32_t)fw_rshift_round(c->v_lim * r_vdc, 16);
    s->v_dt_link = (int32_t)fw_rshift_round(c->emf.v_dt * r_vdc, 16);
}

/** The lock-loss detector of the slow task and its action (ctrl._supervise). */
static void fw_ctrl_supervise(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                              int64_t acc_e, int64_t acc_vq, int64_t w_avg, int64_t iq_avg)
{
    int64_t e_abs = fw_rshift_round(acc_e * c->k_avg, 16);
    int64_t vq_avg = fw_rshift_round(acc_vq * c->k_avg, 16);
    int64_t diff = fw_angle_diff(s->emf.theta, s->obs.theta);
    int64_t e_q = vq_avg - fw_rshift_round(iq_avg * c->emf.k_r, 16);
    int64_t v_emf = fw_rshift_round(w_avg * c->k_psi, 24);
    int32_t checked = s->lock.holdoff == 0;
    int64_t trusted = (s->snap_ok.age > 0 && s->snap_ok.age <= c->lock.roll_age) ? 1 : 0;
    int32_t act = fw_lockloss_step(&s->lock, &c->lock, e_abs, s->obs.tl, w_avg, diff, s->blend, e_q,
                                   v_emf, iq_avg, trusted);
    fw_ctrl_snapshot(s, c,
                     checked && act == FW_LOCK_NONE && s->lock.n_pol + s->lock.n_tl == 0 &&
                         s->lock.n_e + s->lock.n_emf == 0);
    if (act == FW_LOCK_ROLLBACK) {
        fw_ctrl_rollback(s, c);
    } else if (act == FW_LOCK_FLIP) {
        fw_ctrl_realign(s, c, s->obs.theta + 0x80000000u, s->obs.w);
    } else if (act == FW_LOCK_RESEED) {
        fw_ctrl_realign(s, c, s->emf.theta, s->emf.w);
    } else if (act == FW_LOCK_PIN) {
        fw_emf_pin(&s->emf, s->i_alpha, s->i_beta, s->obs.theta, s->obs.w);
    } else if (act == FW_LOCK_REACQUIRE) {
        s->mode = FW_CTRL_DETECT;
        fw_startup_start(&s->su, s->obs.theta);
        s->iq_ref = 0;
    }
}

void fw_ctrl_slow_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                       const fw_mlp_model_t *actor, int64_t w_ref, int64_t vh_cmd)
{
    int64_t k = c->k_avg;
    int64_t w_avg = fw_rshift_round(s->acc_w * k, 16);
    int64_t iq_avg = fw_rshift_round(s->acc_iq * k, 16);
    int64_t acc_e = s->acc_e;
    int64_t acc_vq = s->acc_vq;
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
    s->acc_e = 0;
    s->acc_vq = 0;
    s->acc_n = 0;
    if (s->mode == FW_CTRL_DETECT) {
        s->iq_ref = 0;
    } else {
        iq = fw_pi_step(&s->w_pi, &c->w_pi,
                        fw_ctrl_speed_error(s, c, w_ref - fw_ctrl_speed_feedback(s, w_avg), w_ref));
        iq += fw_ctrl_tl_feedforward(s, c);
        if (s->hold > 0) {
            fw_ctrl_load_hold(s, c);
            iq += fw_rshift_round((int64_t)s->obs.tl * c->k_tl_hold, 16);
        }
        iq = iq > -lim ? iq : -lim;
        s->iq_ref = (int32_t)(iq < lim ? iq : lim);
    }
    s->id_ref = 0;
    if (c->vh.policy == FW_VH_ACTOR) {
        fw_mlp_step(actor, s->obs_vec, s->mlp_scratch, s->actor_out);
        dvh = fw_vh_law_command_dvh(&s->vh, &c->vh, fw_vh_law_actor_cmd(&c->vh, s->actor_out[0]),
                                    iq_avg, w_avg);
    } else {
        dvh = fw_vh_law_target_dvh(&s->vh, &c->vh, iq_avg, w_avg, vh_cmd);
    }
    vh = fw_vh_law_step(&s->vh, &c->vh, dvh, iq_avg);
    if (c->injection == FW_CTRL_SQUARE) { /* the other demodulator's gain keeps its init value */
        fw_sqdemod_set_vh(&s->sq, &c->sq, vh);
    } else {
        fw_demod_set_vh(&s->demod, &c->demod, vh);
    }
    if (s->mode != FW_CTRL_DETECT) {
        s->blend = (int32_t)fw_handover_weight(&c->ho, s->blend, w_avg, iq_avg);
        if (c->lock.enabled != 0) { /* disabled, the detector never acts */
            fw_ctrl_supervise(s, c, acc_e, acc_vq, w_avg, iq_avg);
        }
    }
    s->vh_app =
        (int32_t)fw_rshift_round((int64_t)s->vh.vh * (FW_HANDOVER_ONE - (int64_t)s->blend), 15);
    if (s->mode == FW_CTRL_DETECT) {
        s->vh_app = 0; /* no carrier during the start-up pulses */
    } else {
        s->mode = (s->blend == 0) ? FW_CTRL_HFI
                                  : ((s->blend == FW_HANDOVER_ONE) ? FW_CTRL_EMF : FW_CTRL_BLEND);
        if (c->fault.enabled != 0) {
            int32_t e_hfi = (c->injection == FW_CTRL_SQUARE) ? s->sq.e : s->demod.e;
            if (fw_fault_step(&s->fault, &c->fault, w_avg, w_ref, s->lock.events, e_hfi, s->e_emf,
                              s->blend) != FW_FAULT_NONE) {
                fw_ctrl_trip(s);
            }
        }
    }
    if (c->vdc_on != 0) {
        fw_ctrl_vdc_update(s, c);
    }
}

int32_t fw_ctrl_restart(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                        const fw_mlp_model_t *actor)
{
    if (fw_fault_restart_ok(&s->fault, &c->fault) == 0) {
        return 0;
    }
    (void)fw_ctrl_init(s, c, actor);
    return 1;
}

/** The safe state's output (ctrl._zero_vector): zero voltage, every duty 50 %. */
static void fw_ctrl_zero_vector(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                                fw_ctrl_out_t *restrict out)
{
    s->v_d = 0;
    s->v_q = 0;
    s->v_alpha = 0;
    s->v_beta = 0;
    fw_svpwm_step(&c->svpwm, 0, 0, out->duty);
}

/** A FAULT tick (ctrl._fault_tick): the zero vector; on the slow task's tick the rest count. */
static void fw_ctrl_fault_tick(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                               fw_ctrl_out_t *restrict out)
{
    if (s->slow_count == 0) {
        fw_fault_rest(&s->fault, &c->fault, s->i_alpha, s->i_beta);
        s->slow_count = c->n_slow - 1;
    } else {
        s->slow_count = s->slow_count - 1;
    }
    fw_ctrl_zero_vector(s, c, out);
}

/** The duties that apply the commanded (v_al, v_be) (Q10 V) on the measured link
 * (ctrl._modulate): the command scaled by k_vdc into the modulator, which assumes V_nom. */
static void fw_ctrl_modulate(const fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                             int32_t v_al, int32_t v_be, fw_ctrl_out_t *restrict out)
{
    int32_t a = fw_sat32(fw_rshift_round((int64_t)v_al * s->k_vdc, 16));
    int32_t b = fw_sat32(fw_rshift_round((int64_t)v_be * s->k_vdc, 16));
    fw_svpwm_step(&c->svpwm, a, b, out->duty);
}

/** After the start-up pulses (ctrl._take_lq): the back-EMF observer's L_q is the cfg's times
 * the measured su.lq_gain (Q16). */
static void fw_ctrl_take_lq(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c)
{
    s->emf.k_lq = fw_sat32(fw_rshift_round((int64_t)c->emf.k_lq * s->su.lq_gain, 16));
}

/** A DETECT tick (ctrl._detect_tick): the start-up pulse straight to the modulator, the
 * observer held; when the sequence completes, the estimate takes its angle, the demodulators'
 * normalization the measured HF loop gain (hfi_gain), the back-EMF observer the measured L_q
 * (fw_ctrl_take_lq), mode HFI. */
static void fw_ctrl_detect_tick(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                                int32_t al, int32_t be, uint32_t theta, fw_ctrl_out_t *restrict out)
{
    int32_t done = fw_startup_step(&s->su, &c->su, al, be);
    int32_t use_emf = fw_ctrl_emf_used(c);
    int32_t v_d;
    int32_t v_q;
    fw_transforms_park(s->su.v[0], s->su.v[1], theta, &v_d, &v_q);
    s->v_d = v_d;
    s->v_q = v_q;
    s->v_alpha = s->su.v[0];
    s->v_beta = s->su.v[1];
    fw_ctrl_modulate(s, c, s->su.v[0], s->su.v[1], out);
    if (use_emf != 0) {
        fw_emf_command(&s->emf, s->su.v[0], s->su.v[1]);
    }
    if (done == 1) {
        fw_ctrl_realign(s, c, s->su.theta, 0);
        fw_ctrl_take_lq(s, c);
        if (use_emf != 0) {
            fw_emf_pin(&s->emf, al, be, s->obs.theta, 0);
        }
        s->demod.scale = s->su.hfi_gain; /* the carrier signal the pulses measured */
        s->sq.scale = s->su.hfi_gain;
        if (c->injection == FW_CTRL_SQUARE) {
            fw_sqdemod_set_vh(&s->sq, &c->sq, s->vh.vh);
        } else {
            fw_demod_set_vh(&s->demod, &c->demod, s->vh.vh);
        }
        s->blend = 0;
        s->vh_app = s->vh.vh;
        s->mode = FW_CTRL_HFI;
        s->lock.holdoff = c->lock.n_holdoff; /* the filters and the observer settle first */
        s->hold = c->n_hold;
    }
}

void fw_ctrl_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                  const fw_mlp_model_t *actor, const fw_ctrl_in_t *restrict in,
                  fw_ctrl_out_t *restrict out)
{
    /* (adc - offset) gain as adc gain - offset gain: two 32x32 products, the same integer */
    int64_t g = c->adc_gain;
    int64_t ia = fw_rshift_round((int64_t)in->adc[0] * g - (int64_t)c->adc_offset[0] * g, 16);
    int64_t ib = fw_rshift_round((int64_t)in->adc[1] * g - (int64_t)c->adc_offset[1] * g, 16);
    int64_t ic = fw_rshift_round((int64_t)in->adc[2] * g - (int64_t)c->adc_offset[2] * g, 16);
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
    int32_t e_hfi; /* a demodulator's sat16 error or 0, Q15 rad */
    int32_t e_emf;
    int32_t sq_sign;
    int32_t e; /* e_hfi + blend (e_emf - e_hfi, or e_emf without ho.fade_hfi) / 2^15: |e| <= 2^16 */
    int64_t d; /* e_emf - e_hfi (ho.fade_hfi) or e_emf, Q15 rad */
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
    int32_t use_emf = fw_ctrl_emf_used(c);

    fw_transforms_clarke(ia, ib, ic, &al, &be);
    fw_transforms_park(al, be, theta, &i_d, &i_q);
    if (c->injection == FW_CTRL_SQUARE) { /* the two-tap mean is zero at f_s / 2 */
        i_d_lf = fw_rshift_round((int64_t)i_d + s->i_d, 1);
        i_q_lf = fw_rshift_round((int64_t)i_q + s->i_q, 1);
        i_qh = 0;
    } else { /* the notch takes the carrier out */
        i_d_lf = (int64_t)i_d - fw_bpf_step(&s->bpf_d, &c->bpf, i_d);
        i_q_lf = (int64_t)i_q - fw_bpf_step(&s->bpf_q, &c->bpf, i_q);
        i_qh = fw_bpf_step(&s->bpf_h, &c->bpf_h,
                           (int64_t)i_q - s->i_q - fw_ctrl_q_step_predicted(s, c));
    }
    te = fw_ctrl_torque_estimate(c, i_d_lf, i_q_lf);
    s->i_alpha = al;
    s->i_beta = be;
    s->i_d = i_d;
    s->i_q = i_q;
    s->i_d_lf = (int32_t)i_d_lf;
    s->i_q_lf = (int32_t)i_q_lf;
    s->i_qh = i_qh;
    s->te_hat = te;
    if (c->vdc_on != 0) {
        fw_ctrl_vdc_sample(s, c, in->adc_vdc);
    }
    out->fault = (uint16_t)s->fault.code; /* 0..5 */
    if (s->mode == FW_CTRL_FAULT) {
        fw_ctrl_fault_tick(s, c, out);
        return;
    }
    if (use_emf != 0) {
        fw_emf_step(&s->emf, &c->emf, al, be, s->v_dt_link, s->blend);
    }

    if (s->slow_count == 0) {
        fw_ctrl_slow_step(s, c, actor, in->w_ref, in->vh_cmd);
        s->slow_count = c->n_slow - 1;
    } else {
        s->slow_count = s->slow_count - 1;
    }
    if (s->mode == FW_CTRL_FAULT) { /* tripped in this slow task */
        out->fault = (uint16_t)s->fault.code;
        fw_ctrl_zero_vector(s, c, out);
        return;
    }
    s->acc_id += i_d_lf;
    s->acc_iq += i_q_lf;
    s->acc_w += s->obs.w;
    s->acc_te += te;
    s->acc_n += 1;
    phase = fw_carrier_step(&s->carrier, &c->carrier);
    if (s->mode == FW_CTRL_DETECT) {
        fw_ctrl_detect_tick(s, c, al, be, theta, out);
        return;
    }

    s->iq_cmd = (int32_t)(s->iq_cmd + fw_rshift_round_31((int64_t)s->iq_ref - s->iq_cmd,
                                                         (uint32_t)c->iq_filt_shift)); /* 0..15 */
    sq_sign = s->sq.sign;
    if (c->injection == FW_CTRL_SQUARE) {
        e_hfi = fw_sqdemod_step(&s->sq, &c->sq, i_q);
    } else {
        e_hfi = fw_demod_step(&s->demod, &c->demod, i_qh, phase);
    }
    if (s->settle > 0) { /* the filters restart from zero after a re-alignment */
        s->settle = s->settle - 1;
        e_hfi = 0;
    }
    if (c->lock.enabled != 0) { /* the sums only the lock-loss detector reads */
        s->acc_e += e_hfi < 0 ? -e_hfi : e_hfi;
    }
    e = e_hfi;
    if (use_emf != 0) {
        /* s->obs.theta: this tick's theta unless the slow task just re-aligned the estimate */
        e_emf = fw_sat16(fw_rshift_round(
            (int64_t)fw_angle_diff(s->emf.theta, s->obs.theta) * FW_CTRL_K_RAD_Q15, 30));
        s->e_emf = e_emf;
        /* e_hfi + blend (e_emf - e_hfi) with the fade: the carrier's fade takes (1 - blend)
         * of the HF signal but none of its noise (sim/fw_ref/handover.py); e_hfi + blend e_emf
         * without */
        d = (int64_t)e_emf - (c->ho.fade_hfi != 0 ? (int64_t)e : 0);
        e += (int32_t)fw_rshift_round((int64_t)s->blend * d, 15);
    }

    w = s->obs.w;
    wld = fw_rshift_round(w * c->k_ld, 24);
    wlq = fw_rshift_round(w * c->k_lq, 24);
    ff_d = -fw_rshift_round(wlq * i_q_lf, 16);
    ff_q = fw_rshift_round(wld * i_d_lf, 16) + fw_rshift_round(w * c->k_psi, 24);
    /* voltage limit: a circle of radius v_lim - V_h for (v_d*, v_q*) so the carrier always
     * fits; each PI limited to what its axis may use after its decoupling term; a vector
     * outside the circle is scaled back, keeping its angle */
    vmax = (int64_t)s->v_lim_link - s->vh_app; /* the real link's */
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
    if (c->injection == FW_CTRL_SQUARE) {
        v_d += (int64_t)sq_sign * s->vh_app;
    } else {
        v_d += fw_rshift_round((int64_t)s->vh_app * fw_sin_q15(phase), 15);
    }
    s->v_d = (int32_t)v_d;
    s->v_q = (int32_t)v_q;
    s->vq_drive_2 = s->vq_drive_1;
    s->vq_drive_1 = fw_sat32(v_q - ff_q);
    if (c->lock.enabled != 0) {
        s->acc_vq += v_q;
    }

    adv = fw_rshift_round(w * ((int64_t)c->k_adv + FW_PERTURB_K_ADV), 8);
    fw_transforms_inv_park(v_d, v_q, theta + (uint32_t)adv, &v_al, &v_be);
    s->v_alpha = v_al;
    s->v_beta = v_be;
    fw_ctrl_modulate(s, c, v_al, v_be, out);
    if (use_emf != 0) {
        fw_emf_command(&s->emf, v_al, v_be);
        if (s->blend == 0) {
            fw_emf_pin(&s->emf, al, be, theta, w);
        }
    }

    fw_observer_step(&s->obs, &c->obs, e, te);
}
