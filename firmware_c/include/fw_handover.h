/*
 * fw_handover.h - HFI / back-EMF handover weight from the speed estimate and the current with
 * hysteresis; Python twin: sim/fw_ref/handover.py (the band's rise with the load derived
 * there). r(w) ramps from 0 at w = w_lo to FW_HANDOVER_ONE at w_hi,
 * w = |w_hat| - min(k_iw |i_q|, w_rise_max) (floored at 0); weight = clamp(weight, r(w), r(w +
 * w_hyst)) (a play of w_hyst), moved by at most slew per call. The controller scales the carrier
 * by (1 - weight) and blends e = e_HFI (1 - weight) + weight e_EMF (Q15 weight; fade_hfi 0:
 * e = e_HFI + weight e_EMF): the smaller carrier scales the HF signal but not its noise.
 */
#ifndef FW_HANDOVER_H
#define FW_HANDOVER_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
#define FW_HANDOVER_ONE 32768 /* weight of the EMF angle alone, Q15 */

typedef struct {
    int32_t enabled;    /* 1: blend above w_lo; 0: HFI alone (weight 0) */
    int32_t w_lo;       /* |w_hat| where the ramp starts, BAPT */
    int32_t k_ramp;     /* 2^15 / (w_hi - w_lo), Q16 per BAPT */
    int32_t w_hyst;     /* play of the weight, BAPT (>= 0) */
    int32_t slew;       /* largest change of the weight per call (slow task), Q15 (> 0) */
    int32_t k_iw;       /* the band's rise per |i_q|: BAPT per Q10 A, Q16 (>= 0) */
    int32_t w_rise_max; /* the largest rise, BAPT (>= 0) */
    int32_t fade_hfi;   /* 1: the blend's HFI term is e_HFI (1 - weight); 0: e_HFI */
} fw_handover_cfg_t;

/** FW_ERR_HANDOVER if an enabled cfg is out of range, else FW_OK. */
fw_status_t fw_handover_init(const fw_handover_cfg_t *c);

/** r(w_abs) in [0, FW_HANDOVER_ONE] for a speed magnitude w_abs (BAPT). */
int64_t fw_handover_ramp(const fw_handover_cfg_t *c, int64_t w_abs);

/** The new weight (Q15) from the old one, the speed estimate w_hat (BAPT) and the q current
 * i_q (Q10 A, the slow task's block mean). */
int64_t fw_handover_weight(const fw_handover_cfg_t *c, int64_t w_old, int64_t w_hat, int64_t i_q);
/* cffi-end */

#endif /* FW_HANDOVER_H */
