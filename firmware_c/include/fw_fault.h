/*
 * fw_fault.h - fault supervisor: four trips to a latched safe state; Python twin:
 * sim/fw_ref/fault.py (the specification; read its module docstring for the trips OVERSPEED,
 * LOCK_UNRECOVERED, DISAGREE, WRONG_WAY, the choice of the safe state and the restart). Run once
 * per slow task by fw_ctrl_slow_step outside DETECT; s->code is the outputs' fault code.
 * FW_FAULT_VDC_LOW is latched by the controller itself (fw_ctrl_vdc_update, fw_fault_latch).
 */
#ifndef FW_FAULT_H
#define FW_FAULT_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_FAULT_NONE             0 /* no fault */
#define FW_FAULT_OVERSPEED        1 /* |w_hat| above w_max, or above |w_ref| + w_excess */
#define FW_FAULT_LOCK_UNRECOVERED 2 /* n_lock lock-loss actions, each within lock_gap */
#define FW_FAULT_DISAGREE         3 /* HFI and EMF angles apart by more than dis_trip */
#define FW_FAULT_WRONG_WAY        4 /* w_hat beyond w_wrong against the sign of w_ref */
#define FW_FAULT_VDC_LOW          5 /* the measured DC-link voltage below cfg vdc_min */

typedef struct {
    int32_t enabled;  /* 1: supervise; 0: never trip */
    int32_t w_max;    /* |w_hat| trip, BAPT (> 0) */
    int32_t w_excess; /* |w_hat| - |w_ref| trip, BAPT (> 0) */
    int32_t n_over;   /* consecutive slow tasks of OVERSPEED, >= 1 */
    int32_t n_lock;   /* lock-loss actions in a run that trips LOCK_UNRECOVERED, >= 1 */
    int32_t lock_gap; /* slow tasks within which an action continues the run, 0..2^30-1 */
    int32_t dis_trip; /* |e_HFI - (1 - b) e_EMF| trip, Q15 rad (> 0) */
    int32_t n_dis;    /* consecutive slow tasks of DISAGREE, >= 1 */
    int32_t i_rest;   /* |i| below which the rotor counts as at rest, Q10 A (1..2^20) */
    int32_t n_rest;   /* consecutive slow tasks at rest before a restart, >= 1 */
    int32_t w_wrong;  /* w_hat beyond this against the sign of w_ref trips, BAPT (> 0) */
} fw_fault_cfg_t;

typedef struct {
    int32_t code;    /* FW_FAULT_NONE, or the latched trip */
    int32_t n_over;  /* slow tasks the OVERSPEED condition has held */
    int32_t n_dis;   /* slow tasks the DISAGREE condition has held */
    int32_t n_lock;  /* lock-loss actions in the current run */
    int32_t since;   /* slow tasks since the last action (counted up to lock_gap + 1) */
    int32_t events;  /* the lock-loss event counter as last seen */
    int32_t n_rest;  /* slow tasks at rest in the safe state */
    int32_t n_wrong; /* slow tasks beyond w_wrong since w_hat left the side of w_ref */
} fw_fault_state_t;

/** Clear the fault and the counters; FW_ERR_FAULT if an enabled cfg is out of range. */
fw_status_t fw_fault_init(fw_fault_state_t *s, const fw_fault_cfg_t *c);

/** One slow task: w_hat the block mean speed estimate and w_ref the reference (BAPT), events
 * the lock-loss action counter, e_hfi the demodulator's error and e_emf = theta_EMF -
 * theta_hat (Q15 rad), weight the handover weight (Q15); the trip (FW_FAULT_*), latched in
 * s->code when not FW_FAULT_NONE. */
int32_t fw_fault_step(fw_fault_state_t *s, const fw_fault_cfg_t *c, int64_t w_hat, int64_t w_ref,
                      int32_t events, int64_t e_hfi, int64_t e_emf, int64_t weight);

/** Latch the trip code (not FW_FAULT_NONE) and restart the count at rest. */
void fw_fault_latch(fw_fault_state_t *s, int32_t code);

/** One slow task in the safe state: counts it at rest when |(i_al, i_be)| (Q10 A) < i_rest. */
void fw_fault_rest(fw_fault_state_t *s, const fw_fault_cfg_t *c, int32_t i_al, int32_t i_be);

/** 1 if a fault is latched and the rotor has been at rest for n_rest slow tasks, else 0. */
int32_t fw_fault_restart_ok(const fw_fault_state_t *s, const fw_fault_cfg_t *c);
/* cffi-end */

#endif /* FW_FAULT_H */
