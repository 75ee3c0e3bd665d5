/*
 * fw_ctrl.h - the controller: one 100 us tick of sensorless FOC with HFI; Python twin:
 * sim/fw_ref/ctrl.py (the specification, bit for bit; read its module docstring for the
 * algorithm). Call fw_ctrl_init once (it validates cfg), then fw_ctrl_step once per PWM
 * period with the phase-current ADC codes of that period; it writes the three duties to apply
 * in the next period. Formats: fw_formats.h and the comment at each field.
 *
 * Embedded actor (policy FW_VH_ACTOR): the slow task runs fw_mlp_step(actor, obs_vec,
 * mlp_scratch, actor_out) on the observation it just formed (the model's first n_in = 5 or 6
 * entries) and takes its command fw_vh_law_actor_cmd(actor_out[0]) (fw_vh_law.h: a dV_h, a
 * target or a correction to the schedule's target, per cfg.vh.cmd_mode). actor is the generated
 * <prefix>_model (export), or NULL for the other policies; pass the same pointer to init
 * (which checks the pairing and runs fw_mlp_validate on the model, FW_ERR_ACTOR) and to every
 * step.
 *
 * Modes (mode, a small state machine in the state): FW_CTRL_DETECT (the start-up pulses,
 * fw_startup.h) -> FW_CTRL_HFI -> FW_CTRL_BLEND -> FW_CTRL_EMF (the handover weight blend,
 * fw_handover.h) and back; the slow task runs the lock-loss detector (fw_lockloss.h) and
 * re-aligns the estimate (flip, re-acquire, reseed from the EMF observer, roll back to the
 * last trusted state) without a reset of the controller, or restarts the EMF observer from the
 * estimate (pin: in the blend its angle contradicted the HF axis); lock.events counts the lock
 * losses detected. The fault supervisor (fw_fault.h) trips to FW_CTRL_FAULT, the latched safe
 * state (the zero voltage vector); out->fault carries its code; fw_ctrl_restart is the restart.
 *
 * DC-link measurement (cfg vdc_on 1): in->adc_vdc is low-passed every tick
 * (fw_ctrl_vdc_sample); the slow task turns it into k_vdc = V_nom / V_meas and, by r_vdc =
 * V_meas / V_nom, the link's v_lim_link and v_dt_link (fw_ctrl_vdc_update, two divisions per
 * slow task; FW_FAULT_VDC_LOW below vdc_min when the supervisor is on); per tick the command
 * into the modulator is scaled by k_vdc, the current loop limited by v_lim_link and the EMF
 * observer given v_dt_link. vdc_on 0: k_vdc = 2^16, v_lim_link = v_lim, v_dt_link = emf.v_dt.
 *
 * Preconditions of fw_ctrl_step (what keeps every int64 intermediate exact): the cfg passed
 * fw_ctrl_init; adc and adc_vdc codes in 0..65535.
 */
#ifndef FW_CTRL_H
#define FW_CTRL_H

#include <stdint.h>

#include "fw_bpf.h"
#include "fw_carrier.h"
#include "fw_demod.h"
#include "fw_emf.h"
#include "fw_fault.h"
#include "fw_handover.h"
#include "fw_lockloss.h"
#include "fw_mlp.h"
#include "fw_observer.h"
#include "fw_pi.h"
#include "fw_sqdemod.h"
#include "fw_startup.h"
#include "fw_svpwm.h"
#include "fw_types.h"
#include "fw_vh_law.h"

/* cffi-begin */
#define FW_CTRL_MLP_MAX_WIDTH 64    /* widest actor layer (input included) mlp_scratch holds */
#define FW_CTRL_DETECT        0     /* mode: start-up pulses (fw_startup.h) */
#define FW_CTRL_HFI           1     /* mode: the HF carrier alone steers the observer */
#define FW_CTRL_BLEND         2     /* mode: HFI and EMF angle errors mixed */
#define FW_CTRL_EMF           3     /* mode: the back-EMF observer alone, no carrier */
#define FW_CTRL_FAULT         4     /* mode: the latched safe state (zero vector, fw_fault.h) */
#define FW_CTRL_K_RAD_Q15     51472 /* 2 pi 2^13: binary angle * k >> 30 = Q15 rad */
#define FW_CTRL_SETTLE_TICKS  30    /* ticks without e_HFI after a re-alignment */
#define FW_CTRL_K_W_EMF_MAX   4096  /* largest k_w_emf (16x, Q8) */
#define FW_CTRL_SINE          0     /* injection: V_h sin(carrier phase) on d (the paper's) */
#define FW_CTRL_SQUARE        1     /* injection: +-V_h on alternate ticks (fw_sqdemod.h) */
#define FW_CTRL_VDC_ONE       65536 /* k_vdc, r_vdc of the nominal link (Q16) */

typedef struct {
    fw_pi_cfg_t id_pi;        /* d current PI: Q10 A in, Q10 V out */
    fw_pi_cfg_t iq_pi;        /* q current PI: Q10 A in, Q10 V out */
    fw_pi_cfg_t w_pi;         /* speed PI: BAPT in, Q10 A out (i_q*), every n_slow ticks */
    fw_bpf_cfg_t bpf;         /* band-pass at f_h of the notch, shared by the d and q axes */
    fw_bpf_cfg_t bpf_h;       /* narrower band-pass at f_h of the demodulator input */
    fw_carrier_cfg_t carrier; /* carrier phase increment */
    fw_demod_cfg_t demod;     /* demodulator */
    fw_observer_cfg_t obs;    /* angle / speed / load observer */
    fw_svpwm_cfg_t svpwm;     /* modulator */
    fw_vh_cfg_t vh;           /* amplitude law */
    int32_t adc_offset[3];    /* ADC code of 0 A per phase */
    int32_t adc_gain;         /* Q10 A per ADC code, Q16 */
    int32_t n_slow;           /* ticks per slow task (10: 1 ms) */
    int32_t k_avg;            /* 1 / n_slow, Q16 */
    int32_t v_lim;            /* |v_dq| limit incl. the carrier (V_dc/sqrt3), Q10 V */
    int32_t k_ld;             /* L_d per BAPT: w k_ld >> 24 = w L_d in Q16 ohm */
    int32_t k_lq;             /* L_q per BAPT, same format */
    int32_t k_psi;            /* psi_f per BAPT: w k_psi >> 24 = w psi_f in Q10 V */
    int32_t k_t;              /* 1.5 n_p psi_f, Q16 N·m/A (Q10 A -> Q10 N·m) */
    int32_t k_rel;            /* 1.5 n_p (L_d - L_q): (i_d i_q >> 10) k_rel >> 24, Q10 N·m */
    int32_t k_tl_iq;          /* 1 / (1.5 n_p psi_f), Q16 (Q10 N·m -> Q10 A); 0: no load ff */
    int32_t tl_ff_shift;      /* low-pass of T_L_hat per slow task: 2^-shift (0..15) */
    int32_t k_adv;            /* inverse-Park angle advance in ticks of w_hat, Q8 */
    int32_t k_obs_w;          /* BAPT -> obs Q6 rad/s, Q30 */
    int32_t iq_filt_shift;    /* per-tick low-pass of i_q* -> i_q_cmd: 2^-shift (0..15) */
    int32_t k_vpred;          /* T_s / L_q of the model, Q16 A per V (>= 0; 0: no prediction) */
    fw_startup_cfg_t su;      /* start-up pulses (polarity detection) */
    fw_emf_cfg_t emf;         /* back-EMF observer */
    fw_handover_cfg_t ho;     /* HFI/EMF handover weight */
    fw_lockloss_cfg_t lock;   /* lock-loss detector */
    int32_t startup_on;       /* 1: start (init) in FW_CTRL_DETECT; 0: in HFI at theta_hat 0 */
    int32_t k_tl_hold;        /* 1 / K_t, Q16: T_L_hat feed-forward while hold counts down */
    int32_t n_hold;           /* slow tasks of load feed-forward after the start-up pulses */
    fw_sqdemod_cfg_t sq;      /* square-wave demodulator */
    int32_t injection;        /* FW_CTRL_SINE or FW_CTRL_SQUARE */
    fw_fault_cfg_t fault;     /* fault supervisor */
    int32_t k_w_emf;          /* speed-error gain at blend ONE (EMF), Q8 (256: 1) */
    int32_t k_w_db;           /* |speed error| below which that gain stays 1, BAPT (>= 0) */
    int32_t vdc_on;           /* 1: duties, v_lim and v_dt follow the measured V_dc; 0: nominal */
    int32_t vdc_gain;         /* Q10 V per V_dc ADC code, Q16 (code * gain: Q26 V; > 0 if on) */
    int32_t vdc_shift;        /* per-tick low-pass of V_dc: 2^-shift (1..15; 3: 0.8 ms) */
    int32_t vdc_min;          /* V_meas below trips VDC_LOW (supervisor on), Q10 V; clamp */
    int32_t vdc_max;          /* upper clamp of V_meas, Q10 V (svpwm.v_dc..2 svpwm.v_dc) */
} fw_ctrl_cfg_t;

/* A state the lock-loss detector's FW_LOCK_ROLLBACK restarts from (ctrl.snap_t). */
typedef struct {
    int64_t integ;  /* speed PI integrator, Q10 A Q(w_pi.ki_shift) */
    uint32_t theta; /* observer angle, binary angle */
    int32_t w;      /* observer speed, BAPT */
    int32_t tl;     /* observer load estimate T_L_hat, Q10 N·m */
    int32_t blend;  /* handover weight, Q15 */
    int32_t age;    /* slow tasks since it was taken; in snap_ok 0: none held */
} fw_ctrl_snap_t;

typedef struct {
    fw_pi_state_t id_pi;
    fw_pi_state_t iq_pi;
    fw_pi_state_t w_pi;
    int64_t acc_id; /* block sum of i_d (notched), Q10 A */
    int64_t acc_iq; /* block sum of i_q (notched), Q10 A */
    int64_t acc_w;  /* block sum of w_hat, BAPT */
    int64_t acc_te; /* block sum of T_e_hat, Q10 N·m */
    int64_t tl_lp;  /* T_L_hat low-passed for the load feed-forward, Q26 N·m */
    fw_bpf_state_t bpf_d;
    fw_bpf_state_t bpf_q;
    fw_bpf_state_t bpf_h;
    fw_carrier_state_t carrier;
    fw_demod_state_t demod;
    fw_observer_state_t obs;
    fw_vh_state_t vh;
    int32_t i_alpha;      /* measured alpha current, Q10 A */
    int32_t i_beta;       /* measured beta current, Q10 A */
    int32_t i_d;          /* measured d current, estimated frame, incl. carrier, Q10 A */
    int32_t i_q;          /* measured q current, estimated frame, incl. carrier, Q10 A */
    int32_t i_d_lf;       /* i_d with the carrier notched out (PI feedback), Q10 A */
    int32_t i_q_lf;       /* i_q with the carrier notched out (PI feedback), Q10 A */
    int32_t i_qh;         /* band-passed q-current difference (demod input), Q10 A */
    int32_t vq_drive_1;   /* v_q* - ff_q of the last tick (R i_q + L_q di_q/dt), Q10 V */
    int32_t vq_drive_2;   /* the same, of the tick before */
    int32_t id_ref;       /* i_d*, Q10 A */
    int32_t iq_ref;       /* i_q* from the speed loop (every n_slow ticks), Q10 A */
    int32_t iq_cmd;       /* i_q* low-passed per tick (PI reference), Q10 A */
    int32_t v_d;          /* commanded v_d incl. the carrier, Q10 V (estimated frame) */
    int32_t v_q;          /* commanded v_q, Q10 V */
    int32_t v_alpha;      /* commanded v_alpha, Q10 V */
    int32_t v_beta;       /* commanded v_beta, Q10 V */
    int32_t te_hat;       /* torque estimate from the notched currents, Q10 N·m */
    int32_t slow_count;   /* ticks until the next slow task (0: this tick) */
    int32_t acc_n;        /* ticks summed in the acc_* fields */
    int16_t obs_vec[6];   /* actor observation, fw_formats.h FW_Q_OBS_* */
    int32_t actor_out[1]; /* last actor output (policy actor), actor output LSBs */
    int16_t mlp_scratch[2 * FW_CTRL_MLP_MAX_WIDTH]; /* actor activations (fw_mlp_step) */
    fw_startup_state_t su;
    fw_emf_state_t emf;
    fw_lockloss_state_t lock;
    int64_t acc_e;           /* block sum of |e_HFI|, Q15 rad (lock-loss detector on; else 0) */
    int64_t acc_vq;          /* block sum of the commanded v_q, Q10 V (the same) */
    int32_t mode;            /* FW_CTRL_DETECT, _HFI, _BLEND or _EMF */
    int32_t blend;           /* handover weight of the EMF angle, Q15 (0..FW_HANDOVER_ONE) */
    int32_t vh_app;          /* carrier amplitude applied, V_h (1 - blend), Q10 V */
    int32_t e_emf;           /* theta_EMF - theta_hat, Q15 rad (saturated to +-1 rad) */
    int32_t hold;            /* slow tasks of load feed-forward left (start-up load hold) */
    int32_t settle;          /* ticks left in which e_HFI is not used (after a re-alignment) */
    fw_ctrl_snap_t snap_new; /* the state at the start of the block the detector checks next */
    fw_ctrl_snap_t snap_ok;  /* the state at the start of the last block that passed every check */
    fw_sqdemod_state_t sq;
    fw_fault_state_t fault;
    int64_t vdc_lp;     /* V_dc low-passed, Q26 V (vdc_on; else V_nom 2^16) */
    int32_t k_vdc;      /* V_nom / V_meas, Q16 (the command's scale before the modulator) */
    int32_t v_lim_link; /* the current loop's voltage limit on the link, Q10 V */
    int32_t v_dt_link;  /* the EMF observer's dead-time voltage on the link, Q10 V */
    int32_t vdc_seeded; /* 0 after init: the next sample seeds vdc_lp; then 1 */
} fw_ctrl_state_t;

typedef struct {
    int32_t adc[3];  /* phase-current ADC codes a, b, c */
    int32_t w_ref;   /* electrical speed reference, BAPT */
    int32_t vh_cmd;  /* external amplitude command (policy FW_VH_EXTERNAL), Q10 V: dV_h per slow
                        task, or the target minus cfg.vh.cmd_center or minus the schedule's
                        target (fw_vh_law.h) */
    int32_t adc_vdc; /* DC-link voltage ADC code (0..65535; read when cfg vdc_on) */
} fw_ctrl_in_t;

typedef struct {
    uint16_t duty[3]; /* duties of phases a, b, c, Q15 unsigned (32768 = 1.0) */
    uint16_t fault;   /* fault code: FW_FAULT_NONE (0) or the latched trip (fw_fault.h) */
} fw_ctrl_out_t;

/** 1 if actor fits the controller: it passes fw_mlp_validate with the scratch mlp_scratch
 * holds (2 FW_CTRL_MLP_MAX_WIDTH words: widest rounded up to even <= FW_CTRL_MLP_MAX_WIDTH)
 * and has n_in 5 or 6 and one output; 0 otherwise or for NULL. */
int32_t fw_ctrl_actor_ok(const fw_mlp_model_t *actor);

/** Reset every state field and validate cfg and the actor pairing (actor: the model of
 * policy FW_VH_ACTOR, may be NULL otherwise; fw_ctrl_actor_ok); FW_OK or the first invalid
 * part in the order FW_ERR_PI .. FW_ERR_FAULT (fw_types.h). */
fw_status_t fw_ctrl_init(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                         const fw_mlp_model_t *actor);

/** 1 if the back-EMF observer can affect an output: the handover may blend its angle in
 * (ho.enabled) or the lock-loss detector may read it and reseed from it (lock.enabled); with
 * both off fw_ctrl_step does not run it (s->emf and s->e_emf keep their init values). */
int32_t fw_ctrl_emf_used(const fw_ctrl_cfg_t *c);

/** T_e_hat = 1.5 n_p (psi_f i_q + (L_d - L_q) i_d i_q), nominal parameters, Q10 N·m. */
int32_t fw_ctrl_torque_estimate(const fw_ctrl_cfg_t *c, int64_t i_d, int64_t i_q);

/** The observation int16[6] from the block sums into out (no state change). */
void fw_ctrl_form_obs(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, int16_t *out);

/** The speed the speed PI holds to w* (ctrl.speed_feedback, BAPT): w_avg (the block mean of
 * w_hat, BAPT) blended toward the back-EMF PLL's speed emf.w by the handover weight,
 * w_avg + (emf.w - w_avg) blend >> 15 (w_avg exactly at blend 0). */
int64_t fw_ctrl_speed_feedback(const fw_ctrl_state_t *s, int64_t w_avg);

/** The speed PI's input (ctrl.speed_error, BAPT): err (w* - the speed feedback, BAPT); when
 * it brakes an overspeed (err of the sign opposite to w_ref, BAPT), plus its part beyond
 * +-k_w_db times a gain from 0 at blend 0 to k_w_emf / 256 - 1 at blend ONE, linear in the
 * handover weight. */
int64_t fw_ctrl_speed_error(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c, int64_t err,
                            int64_t w_ref);

/** The step of the q current over the last tick that the q voltage explains
 * (ctrl.q_step_predicted, Q10 A): (vq_drive - R_s i_q_lf) k_vpred >> 16 with vq_drive the
 * command of emf.delay + 1 ticks ago (vq_drive_1 or _2, Q10 V), R_s i_q_lf = i_q_lf emf.k_r >>
 * 16 (Q16 ohm), k_vpred = T_s / L_q (Q16 A per V); 0 when k_vpred is 0. The demodulator's
 * band-pass takes the measured step less it. */
int64_t fw_ctrl_q_step_predicted(const fw_ctrl_state_t *s, const fw_ctrl_cfg_t *c);

/** The speed loop's load feed-forward (ctrl.tl_feedforward), Q10 A added to i_q*: T_L_hat
 * low-passed per slow task, tl_lp += (T_L_hat 2^16 - tl_lp) 2^-tl_ff_shift (Q26 N·m), times
 * k_tl_iq (1 / K_t, Q16; 0 when the feed-forward is off). */
int64_t fw_ctrl_tl_feedforward(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c);

/** One tick of the DC-link low-pass (ctrl.vdc_sample): vdc_lp += (code vdc_gain - vdc_lp)
 * 2^-vdc_shift (Q26 V; code the ADC code, 0..65535); the first sample after init sets it. */
void fw_ctrl_vdc_sample(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c, int32_t code);

/** The slow task's DC-link step (ctrl.vdc_update): V_meas below vdc_min trips
 * FW_FAULT_VDC_LOW when the supervisor is on; clamped to [vdc_min, vdc_max] it gives k_vdc =
 * V_nom 2^16 / V_meas and r_vdc = V_meas 2^16 / V_nom (truncating divisions, Q16), and by
 * r_vdc v_lim_link and v_dt_link (Q10 V, rounded). */
void fw_ctrl_vdc_update(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c);

/** The 1 ms task: observation, speed PI -> i_q*, amplitude law, demodulator 1/V_h, handover
 * weight, lock-loss detector. */
void fw_ctrl_slow_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                       const fw_mlp_model_t *actor, int64_t w_ref, int64_t vh_cmd);

/** One control tick: in (ADC codes, speed reference, external dV_h) -> out->duty; actor as
 * given to fw_ctrl_init. */
void fw_ctrl_step(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                  const fw_mlp_model_t *actor, const fw_ctrl_in_t *restrict in,
                  fw_ctrl_out_t *restrict out);

/** The restart after a fault (ctrl.restart): if fw_fault_restart_ok (a fault latched, the rotor
 * at rest for cfg fault.n_rest slow tasks), fw_ctrl_init again and return 1; else change
 * nothing and return 0. c and actor as given to the fw_ctrl_init that succeeded. */
int32_t fw_ctrl_restart(fw_ctrl_state_t *restrict s, const fw_ctrl_cfg_t *restrict c,
                        const fw_mlp_model_t *actor);
/* cffi-end */

#endif /* FW_CTRL_H */
