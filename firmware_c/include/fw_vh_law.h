/*
 * fw_vh_law.h - carrier amplitude law V_h = clip(V_h + dV_h, max(vh_min, V_floor), vh_max),
 * every 1 ms; Python twin: sim/fw_ref/vh_law.py (the policies and the floor's derivation and
 * measured constants are described there).
 *   FIXED      dV_h = vh_fixed - V_h
 *   HEURISTIC  target = fw_vh_law_schedule_target = va + vi min(|i_q|/I_n, 1)
 *              - vw min(|w|/w_n, 1) clipped to [vh_min, vh_max]; dV_h = target - V_h
 *   VESC       target = va + vi min(|i_q|/I_n, 1) (V_run .. V_max); dV_h = target - V_h
 *   EXTERNAL   the command vh_cmd of the controller input (the RL agent)
 *   ACTOR      the command rshift_round(y, actor_shift), y the embedded actor's output in LSBs
 *              of 2^-(10 + actor_shift) V (fw_ctrl's slow task runs the actor)
 * The command of EXTERNAL and ACTOR (fw_vh_law_command_dvh): mode DELTA, dV_h = cmd (the
 * paper's action); mode TARGET, the target V_h = cmd_center + cmd, approached at most cmd_slew
 * per slow task: dV_h = clamp(cmd_center + cmd - V_h, -cmd_slew, cmd_slew); mode SCHEDULE, a
 * correction to the schedule: the target V_h = fw_vh_law_schedule_target(i_q, w) + corr, the
 * correction corr approaching cmd at most cmd_slew per slow task while the schedule part
 * follows the operating point at once (a zero command is the heuristic on every slow task).
 * The floor, for every policy: V_floor = floor_v0 + floor_vi min(|i_q|/I_n, 1), |i_q| the slow
 * task's block mean (0 and 0: vh_min alone, the law without a floor).
 * Voltages Q10 V, |i_q| Q10 A, |w| BAPT.
 */
#ifndef FW_VH_LAW_H
#define FW_VH_LAW_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_VH_FIXED           0
#define FW_VH_HEURISTIC       1
#define FW_VH_VESC            2
#define FW_VH_EXTERNAL        3
#define FW_VH_ACTOR           4
#define FW_VH_ACTOR_SHIFT_MAX 20 /* finest actor output LSB: 2^-(10 + 20) V */
#define FW_VH_CMD_DELTA       0  /* the command is dV_h */
#define FW_VH_CMD_TARGET      1  /* the command is the target V_h minus cmd_center */
#define FW_VH_CMD_SCHEDULE    2  /* the command is the target V_h minus the schedule's */

typedef struct {
    int32_t policy;      /* FW_VH_FIXED, _HEURISTIC, _VESC, _EXTERNAL or _ACTOR */
    int32_t vh_min;      /* Q10 V, > 0 */
    int32_t vh_max;      /* Q10 V, >= vh_min */
    int32_t vh_fixed;    /* Q10 V: FIXED amplitude and the initial V_h of every policy */
    int32_t va;          /* Q10 V: schedule (heuristic) / VESC base amplitude (V_a, V_run) */
    int32_t vi;          /* Q10 V: schedule / VESC amplitude added at rated |i_q| */
    int32_t vw;          /* Q10 V: schedule amplitude removed at rated speed */
    int32_t k_i;         /* 1 / I_n, Q30 per Q10 A: |i_q| -> fraction of rated current, Q20 */
    int32_t k_w;         /* 1 / w_n, Q20 per BAPT: speed -> fraction of rated speed, Q20 */
    int32_t actor_shift; /* ACTOR output LSB 2^-(10 + actor_shift) V, 0..20 */
    int32_t cmd_mode;    /* FW_VH_CMD_DELTA, _TARGET or _SCHEDULE (EXTERNAL, ACTOR commands) */
    int32_t cmd_center;  /* Q10 V: target V_h of a zero command (mode TARGET) */
    int32_t cmd_slew;    /* Q10 V per slow task: largest |dV_h| toward the target, > 0 (TARGET,
                            SCHEDULE) */
    int32_t floor_v0;    /* Q10 V: the floor at zero current, >= 0 */
    int32_t floor_vi;    /* Q10 V: the floor's rise at rated |i_q|, >= 0, v0 + vi <= vh_max */
} fw_vh_cfg_t;

typedef struct {
    int32_t vh;   /* carrier amplitude in use, Q10 V */
    int32_t corr; /* mode SCHEDULE: the slewed correction to the schedule, Q10 V */
} fw_vh_state_t;

/** V_h = clip(vh_fixed, fw_vh_law_floor_vh(c, 0), vh_max), corr = 0; FW_ERR_VH if the policy
 * or the limits are invalid, else FW_OK. */
fw_status_t fw_vh_law_init(fw_vh_state_t *s, const fw_vh_cfg_t *c);

/** dV_h (Q10 V) of an EXTERNAL or ACTOR command cmd (Q10 V) in the cfg's command mode; i_q
 * (Q10 A) and w (BAPT), the slow task's block means, feed the schedule (mode SCHEDULE).
 * Mode SCHEDULE moves s->corr toward cmd by at most cmd_slew (corr stays between 0 and the
 * commands it has had, so within int32) and returns schedule_target + corr - V_h. */
int64_t fw_vh_law_command_dvh(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t cmd, int64_t i_q,
                              int64_t w);

/** min(|i_q| / I_n, 1) in Q20 from i_q (Q10 A): (|i_q| k_i) >> 20, k_i = 2^30 / I_n. */
int64_t fw_vh_law_current_fraction(const fw_vh_cfg_t *c, int64_t i_q);

/** The lowest V_h allowed (Q10 V) at i_q (Q10 A): max(vh_min, floor_v0 + (floor_vi fi) >> 20),
 * fi = fw_vh_law_current_fraction(c, i_q) (Q20). */
int64_t fw_vh_law_floor_vh(const fw_vh_cfg_t *c, int64_t i_q);

/** The schedule's target V_h (Q10 V) at i_q (Q10 A) and w (BAPT): va + (vi fi) >> 20
 * - (vw fw) >> 20 clipped to [vh_min, vh_max], fi = fw_vh_law_current_fraction(c, i_q),
 * fw = min(|w| k_w >> 20, 2^20) (both Q20). */
int64_t fw_vh_law_schedule_target(const fw_vh_cfg_t *c, int64_t i_q, int64_t w);

/** dV_h (Q10 V) of the configured policy from i_q (Q10 A), w (BAPT) or the external command
 * vh_cmd (Q10 V, through fw_vh_law_command_dvh). */
int64_t fw_vh_law_target_dvh(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t i_q, int64_t w,
                             int64_t vh_cmd);

/** The actor's output y (LSBs of 2^-(10 + actor_shift) V) as a command in Q10 V. */
int64_t fw_vh_law_actor_cmd(const fw_vh_cfg_t *c, int64_t y);

/** V_h = clip(V_h + dvh, fw_vh_law_floor_vh(c, i_q), vh_max) (dvh Q10 V, i_q the block-mean
 * q current, Q10 A); returns the new V_h (Q10 V). */
int64_t fw_vh_law_step(fw_vh_state_t *s, const fw_vh_cfg_t *c, int64_t dvh, int64_t i_q);
/* cffi-end */

#endif /* FW_VH_LAW_H */
