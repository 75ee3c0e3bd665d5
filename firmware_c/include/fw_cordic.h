/*
 * fw_cordic.h - angle of a vector by CORDIC (vectoring mode), integers only; Python twin:
 * sim/fw_ref/cordic.py. The inputs (saturated to int32) are moved to the right half-plane
 * (adding half a turn when x < 0), scaled by 2^24 into int64 and rotated towards the x axis
 * by +-atan(2^-i), i = 0 .. FW_CORDIC_ITERATIONS - 1 (the angles in fw_cordic.c's table, the
 * literal integers of cordic.ATAN_TABLE). Error below 2^-24 of a turn for |inputs| >= 2^10.
 */
#ifndef FW_CORDIC_H
#define FW_CORDIC_H

#include <stdint.h>

/* cffi-begin */
#define FW_CORDIC_ITERATIONS 24
#define FW_CORDIC_PRESCALE   24 /* bits the int32 inputs are shifted up (|x| < 2^55) */

/** Binary angle (2^32 = one turn) of the vector (x, y), inputs saturated to int32; 0 for
 * (0, 0). */
uint32_t fw_cordic_atan2(int64_t y, int64_t x);
/* cffi-end */

#endif /* FW_CORDIC_H */
