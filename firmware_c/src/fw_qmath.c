/*
 * fw_qmath.c - the out-of-line part of the fixed-point kit (fw_qmath.h): table sine/cosine
 * and integer square root. Python twin: sim/fw_ref/qmath.py (sin_q15, cos_q15, isqrt).
 */
#include "fw_qmath.h"

#include "fw_sin_table.h"

#define FW_SIN_FRAC_SHIFT (32 - FW_SIN_TABLE_BITS) /* angle bits below one table step (22) */
#define FW_SIN_FRAC_USE   16                       /* interpolation weight bits, Q16 */

int32_t fw_sin_q15(uint32_t angle)
{
    uint32_t i = angle >> FW_SIN_FRAC_SHIFT;
    int64_t w = (int64_t)((angle >> (FW_SIN_FRAC_SHIFT - FW_SIN_FRAC_USE)) & 0xFFFFu);
    int64_t t0 = fw_sin_table[i];
    int64_t t1 = fw_sin_table[i + 1u];
    return (int32_t)(t0 + fw_rshift_round((t1 - t0) * w, FW_SIN_FRAC_USE));
}

int32_t fw_cos_q15(uint32_t angle)
{
    return fw_sin_q15(angle + 0x40000000u);
}

int64_t fw_isqrt(int64_t x)
{
    int64_t res = 0;
    int64_t bit = (int64_t)1 << 60;
    if (x <= 0) {
        return 0;
    }
    while (bit > x) {
        bit >>= 2;
    }
    while (bit != 0) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return res;
}
