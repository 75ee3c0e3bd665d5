/*
 * fw_qmath.c - the out-of-line part of the fixed-point kit (fw_qmath.h): the sine table's one
 * definition and the integer square root. Python twin: sim/fw_ref/qmath.py (isqrt).
 */
#define FW_SIN_TABLE_DEFINE /* fw_sin_table.h: the table is defined here */
#include "fw_qmath.h"

#include "fw_compiler.h"

/** fw_isqrt of 0 < v < 2^32: the same digit loop in 32 bits, from the highest power of 4 <= v. */
static uint32_t fw_isqrt32(uint32_t v)
{
    uint32_t res = 0;
#if FW_HAVE_CLZ32
    uint32_t bit = UINT32_C(1) << ((31u - FW_CLZ32(v)) & ~UINT32_C(1));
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
