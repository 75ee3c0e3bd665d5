/*
 * fw_svpwm.h - SVPWM duties with the hexagon limit; Python twin: sim/fw_ref/svpwm.py.
 * (v_alpha, v_beta) Q10 V -> phase voltages -> min-max zero sequence -> duties Q15
 * (0..32768). A phase-voltage span above V_dc is scaled back by V_dc / span (truncating
 * division, keeps the angle, puts the vector on the hexagon).
 */
#ifndef FW_SVPWM_H
#define FW_SVPWM_H

#include <stdint.h>

/* cffi-begin */
typedef struct {
    int32_t v_dc;   /* DC-bus voltage, Q10 V */
    int32_t k_duty; /* duty per volt: 2^15 / V_dc in Q16 per Q10 V, i.e. 2^21 / V_dc[V] */
} fw_svpwm_cfg_t;

/** Duties (Q15, 0..32768) of phases a, b, c into duty[0..2] from the int32 (saturated)
 * v_alpha, v_beta of the inverse Park or the start-up pulse. */
void fw_svpwm_step(const fw_svpwm_cfg_t *c, int32_t v_al, int32_t v_be, uint16_t *duty);
/* cffi-end */

#endif /* FW_SVPWM_H */
