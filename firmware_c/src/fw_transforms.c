/* fw_transforms.c - Clarke / Park / inverse Park; Python twin: sim/fw_ref/transforms.py. */
#include "fw_transforms.h"

#include "fw_qmath.h"

void fw_transforms_clarke(int64_t a, int64_t b, int64_t c, int32_t *al, int32_t *be)
{
    *al = fw_sat32(fw_rshift_round((2 * a - b - c) * FW_K_THIRD, 15));
    *be = fw_sat32(fw_rshift_round((b - c) * FW_K_INV_SQRT3, 15));
}

void fw_transforms_park(int32_t al, int32_t be, uint32_t angle, int32_t *d, int32_t *q)
{
    int32_t s = fw_sin_q15(angle);
    int32_t c = fw_cos_q15(angle);
    *d = fw_sat32(fw_rshift_round((int64_t)al * c + (int64_t)be * s, 15));
    *q = fw_sat32(fw_rshift_round((int64_t)be * c - (int64_t)al * s, 15));
}

void fw_transforms_inv_park(int64_t d, int64_t q, uint32_t angle, int32_t *al, int32_t *be)
{
    int64_t s = fw_sin_q15(angle);
    int64_t c = fw_cos_q15(angle);
    *al = fw_sat32(fw_rshift_round(d * c - q * s, 15));
    *be = fw_sat32(fw_rshift_round(d * s + q * c, 15));
}
