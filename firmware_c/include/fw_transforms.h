/*
 * fw_transforms.h - Clarke, Park and inverse Park; Python twin: sim/fw_ref/transforms.py.
 * Amplitude-invariant Clarke; inputs and outputs share one format (Q10 A or Q10 V); angles
 * uint32 binary; sin/cos Q15 (fw_qmath.h); results rounded (rshift_round) and saturated to
 * int32. Clarke and inverse Park take int64_t inputs (the controller passes unsaturated
 * intermediates); Park takes the saturated int32 alpha, beta (its products are single 32x32
 * multiplies, |al cos + be sin| < 2^47).
 */
#ifndef FW_TRANSFORMS_H
#define FW_TRANSFORMS_H

#include <stdint.h>

/* cffi-begin */
#define FW_K_THIRD     10923 /* 1/3 in Q15 */
#define FW_K_INV_SQRT3 18919 /* 1/sqrt(3) in Q15 */
#define FW_K_SQRT3_2   28378 /* sqrt(3)/2 in Q15 */

/** (a, b, c) -> alpha = (2a - b - c)/3, beta = (b - c)/sqrt3. */
void fw_transforms_clarke(int64_t a, int64_t b, int64_t c, int32_t *al, int32_t *be);

/** (alpha, beta) -> d = al cos + be sin, q = be cos - al sin at the binary angle. */
void fw_transforms_park(int32_t al, int32_t be, uint32_t angle, int32_t *d, int32_t *q);

/** (d, q) -> alpha = d cos - q sin, beta = d sin + q cos at the binary angle. */
void fw_transforms_inv_park(int64_t d, int64_t q, uint32_t angle, int32_t *al, int32_t *be);
/* cffi-end */

#endif /* FW_TRANSFORMS_H */
