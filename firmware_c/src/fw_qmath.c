/*
 * fw_qmath.c - the out-of-line part of the fixed-point kit (fw_qmath.h): table sine/cosine
 * and integer square root. Python twin: sim/fw_ref/qmath.py (sin_q15, cos_q15, isqrt).
 */
#include "fw_qmath.h"

#include "fw_sin_table.h"

#define FW_SIN_FRAC_SHIFT (32 - FW_SIN_TABLE_BITS) /* angle bits below one table step (22) */
#define FW_SIN_FRAC_USE   16                       /* interpolation weight bits, Q16 */

/* In int32: |t[i+1] - t[i]| <= 202 (one table step of a Q15 sine; tests/test_fw_c_qmath.py
 * checks the table) and w < 2^16, so the product and its rounding stay far below 2^31. */
int32_t fw_sin_q15(uint32_t angle)
{
    uint32_t i = angle >> FW_SIN_FRAC_SHIFT;
    int32_t w = (int32_t)((angle >> (FW_SIN_FRAC_SHIFT - FW_SIN_FRAC_USE)) & 0xFFFFu);
    int32_t t0 = fw_sin_table[i];
    int32_t t1 = fw_sin_table[i + 1u];
    return t0 + (((t1 - t0) * w + (INT32_C(1) << (FW_SIN_FRAC_USE - 1))) >> FW_SIN_FRAC_USE);
}

int32_t fw_cos_q15(uint32_t angle)
{
    return fw_sin_q15(angle + 0x40000000u);
}

/** fw_isqrt of 0 < v < 2^32: the same digit loop in 32 bits, from the highest power of 4 <= v. */
static uint32_t fw_isqrt32(uint32_t v)
{
    uint32_t res = 0;
#if defined(__GNUC__)
    uint32_t bit = UINT32_C(1) << ((31u - (uint32_t)__builtin_clz(v)) & ~1u);
#else
    uint32_t bit = UINT32_C(1) << 30;
    while (bit > v) {
        bit >>= 2;
    }
#endif
    while (bit != 0u) {
        uint32_t t = res + bit;
        res >>= 1;
        if (v >= t) {
            v -= t;
            res += bit;
        }
        bit >>= 2;
    }
    return res;
}

int64_t fw_isqrt(int64_t x)
{
    int64_t res = 0;
    int64_t bit = (int64_t)1 << 60;
    if (x <= 0) {
        return 0;
    }
    if (x <= (int64_t)UINT32_MAX) {
        return fw_isqrt32((uint32_t)x);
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
