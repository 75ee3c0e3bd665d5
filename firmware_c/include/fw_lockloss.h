/*
 * fw_lockloss.h - lock-loss detection from signals the firmware has: which re-acquisition the
 * controller needs; Python twin: sim/fw_ref/lockloss.py (the specification; read its module
 * docstring for the four conditions POLARITY, TORQUE, TRACKING, EMF and their actions). Run
 * once per slow task; s->events counts the actions (the lock-loss event counter).
 */
#ifndef FW_LOCKLOSS_H
#define FW_LOCKLOSS_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_LOCK_NONE      0 /* no action */
#define FW_LOCK_FLIP      1 /* theta_hat += pi */
#define FW_LOCK_REACQUIRE 2 /* start-up pulses again */
#define FW_LOCK_RESEED    3 /* theta_hat, w_hat from the EMF observer */
#define FW_LOCK_PIN       4 /* the EMF observer restarts from theta_hat, w_hat */
#define FW_LOCK_ROLLBACK  5 /* the estimate and the speed loop restart from the trusted state */

typedef struct {
    int32_t enabled;   /* 1: detect and recover; 0: never act */
    int32_t tl_trip;   /* |T_L_hat| trip, Q10 N·m */
    int32_t e_trip;    /* block mean |e_HFI| trip, Q15 rad */
    int32_t emf_trip;  /* |theta_EMF - theta_hat| trip, binary angle (< 2^31) */
    int32_t w_slow;    /* |w_hat| below which REACQUIRE, not RESEED, BAPT */
    int32_t n_trip;    /* consecutive slow tasks a condition must hold, >= 1 */
    int32_t n_holdoff; /* slow tasks without detection after an action, >= 0 */
    int32_t v_pol;     /* |w_hat psi_f| above which POLARITY is checked, Q10 V */
    int32_t r_marg;    /* R_s share of the POLARITY margin, Q16 ohm */
    int32_t roll_age;  /* slow tasks a trusted state stays usable by ROLLBACK (0..1000; 0: never) */
} fw_lockloss_cfg_t;

typedef struct {
    int32_t n_pol;   /* slow tasks the POLARITY condition has held */
    int32_t n_tl;    /* slow tasks the TORQUE condition has held */
    int32_t n_e;     /* slow tasks the TRACKING condition has held */
    int32_t n_emf;   /* slow tasks the EMF condition has held */
    int32_t holdoff; /* slow tasks left without detection */
    int32_t events;  /* actions taken since init (lock losses detected) */
    int32_t last; /* the last action: FW_LOCK_NONE, _FLIP, _REACQUIRE, _RESEED, _PIN, _ROLLBACK */
} fw_lockloss_state_t;

/** Zero the counters; FW_ERR_LOCK if an enabled cfg is out of range, else FW_OK. */
fw_status_t fw_lockloss_init(fw_lockloss_state_t *s, const fw_lockloss_cfg_t *c);

/** The action of the EMF condition at the handover weight (Q15): FW_LOCK_RESEED in the EMF
 * region (weight FW_HANDOVER_ONE), FW_LOCK_PIN while the carrier is on (the EMF angle is then
 * the less trustworthy one: sim/fw_ref/lockloss.py). */
int32_t fw_lockloss_emf_action(int64_t weight);

/** One slow task: e_abs block mean |e_HFI| (Q15 rad), tl = T_L_hat (Q10 N·m), w_hat (BAPT),
 * emf_diff = theta_EMF - theta_hat (binary angle), weight the handover weight (Q15), e_q =
 * v_q - R_s i_q and v_emf = w_hat psi_f (Q10 V), i_q the block mean (Q10 A), trusted 1 when
 * the controller holds a trusted state to roll back to (else 0); the action. */
int32_t fw_lockloss_step(fw_lockloss_state_t *s, const fw_lockloss_cfg_t *c, int64_t e_abs,
                         int64_t tl, int64_t w_hat, int64_t emf_diff, int64_t weight, int64_t e_q,
                         int64_t v_emf, int64_t i_q, int64_t trusted);
/* cffi-end */

#endif /* FW_LOCKLOSS_H */
