/*
 * fw_qmath.h - the fixed-point kit; Python twin: sim/fw_ref/qmath.py (same names, no fw_).
 * Inline here: saturation, rounding shifts, clamps, the table sine/cosine; fw_qmath.c holds the
 * sine table's definition and the integer square root.
 *
 * Intermediates are int64_t; results are saturated to the stated width. The one rounding rule
 * of the project is fw_rshift_round: (x + (1 << (n - 1))) >> n with an arithmetic shift of a
 * signed value (round half up). C99 leaves right shifts of negative values
 * implementation-defined; gcc and arm-none-eabi-gcc define them as arithmetic, checked below.
 * Binary angles are uint32_t: 2^32 is one electrical turn, wrapping is well defined.
 */
#ifndef FW_QMATH_H
#define FW_QMATH_H

#include <stdint.h>

#include "fw_sin_table.h"

/* Compile-time checks that >> of a negative value is arithmetic and that narrowing to int32
 * keeps the low word (modulo 2^32, fw_sat32) on this compiler. */
typedef char fw_qmath_arith_shift_check[((-8 >> 1) == -4) ? 1 : -1];
typedef char fw_qmath_wrap_check[((int32_t)(int64_t)0x180000000 == INT32_MIN) ? 1 : -1];

/** Saturate to int16 [-32768, 32767]. */
static inline int16_t fw_sat16(int64_t x)
{
    if (x > INT16_MAX) {
        return INT16_MAX;
    }
    if (x < INT16_MIN) {
        return INT16_MIN;
    }
    return (int16_t)x;
}

/**
 * Saturate to int32 [-2^31, 2^31 - 1]. x fits int32 exactly when its high word is the sign
 * extension of its low word; otherwise x > INT32_MAX when the high word is >= 0, else
 * x < INT32_MIN, and (hi >> 31) ^ INT32_MAX is INT32_MAX or INT32_MIN accordingly (32-bit
 * operations only: the compiler keeps the result as one register). The narrowing of x to its
 * low word is modulo 2^32 (implementation-defined in C99, as >>; checked above).
 */
static inline int32_t fw_sat32(int64_t x)
{
    int32_t lo = (int32_t)x;
    int32_t hi = (int32_t)(x >> 32);
    if (hi != (lo >> 31)) {
        lo = (hi >> 31) ^ INT32_MAX;
    }
    return lo;
}

/** Shift right by n >= 1 bits rounding half up; n == 0 returns x. Exact for |x| < 2^62. */
static inline int64_t fw_rshift_round(int64_t x, int32_t n)
{
    if (n <= 0) {
        return x;
    }
    return (x + ((int64_t)1 << (n - 1))) >> n;
}

/**
 * x >> n (arithmetic) for a count 0 <= n <= 31 known at run time only (a cfg shift validated to
 * that range): the same value as x >> n, in 32-bit halves, without the n >= 32 case of the
 * general 64-bit shift. (hi << 1) << (31 - n) is hi << (32 - n), and 0 for n == 0.
 */
static inline int64_t fw_asr64_31(int64_t x, uint32_t n)
{
    uint32_t lo = (uint32_t)((uint64_t)x & 0xFFFFFFFFu);
    int32_t hi = (int32_t)(x >> 32);
    lo = (lo >> n) | (((uint32_t)hi << 1) << (31u - n));
    return (int64_t)(hi >> n) * 4294967296 + (int64_t)lo;
}

/** fw_rshift_round(x, n) for a run-time count 0 <= n <= 31 (as fw_asr64_31): the same value;
 * the half (1 << n) >> 1 is 0 for n == 0. Exact for |x| < 2^62. */
static inline int64_t fw_rshift_round_31(int64_t x, uint32_t n)
{
    return fw_asr64_31(x + (int64_t)((UINT32_C(1) << n) >> 1), n);
}

/** x * 2^n for a run-time count 0 <= n <= 31 (as fw_asr64_31) when the product fits int64:
 * the same value, shifted in 32-bit halves ((lo >> 1) >> (31 - n) is lo >> (32 - n), and 0
 * for n == 0); the high word back to int32 modulo 2^32 as in fw_sat32. */
static inline int64_t fw_mul_pow2_31(int64_t x, uint32_t n)
{
    uint32_t lo = (uint32_t)((uint64_t)x & 0xFFFFFFFFu);
    uint32_t hi = (uint32_t)((uint64_t)x >> 32);
    hi = (hi << n) | ((lo >> 1) >> (31u - n));
    lo <<= n;
    return (int64_t)(int32_t)hi * 4294967296 + (int64_t)lo;
}

/** Clamp x to [-lim, lim] (lim >= 0); Python twin qmath.clamp. */
static inline int64_t fw_clamp(int64_t x, int64_t lim)
{
    if (x > lim) {
        return lim;
    }
    if (x < -lim) {
        return -lim;
    }
    return x;
}

/** Signed difference a - b of two binary angles, in [-2^31, 2^31). */
static inline int32_t fw_angle_diff(uint32_t a, uint32_t b)
{
    uint32_t d = a - b;
    return (d >= 0x80000000u) ? (int32_t)(d - 0x80000000u) + INT32_MIN : (int32_t)d;
}

/** a / b truncated toward zero (C99 division), b != 0; Python twin qmath.div_trunc. */
static inline int64_t fw_div_trunc(int64_t a, int64_t b)
{
    return a / b;
}

/**
 * trunc(a b / c) for c > 0 (C99 division of the exact product); Python twin
 * qmath.mul_div_trunc. With |a| <= 32767, 0 <= b <= 65535 and c < 2^31 the product fits int32
 * and one 32-bit SDIV gives the same quotient as the 64-bit division (a libgcc call).
 */
static inline int64_t fw_mul_div_trunc(int64_t a, int64_t b, int64_t c)
{
    if (a >= -32767 && a <= 32767 && b >= 0 && b <= 65535 && c <= INT32_MAX) {
        return (int32_t)(a * b) / (int32_t)c;
    }
    return a * b / c;
}

#define FW_SIN_FRAC_SHIFT (32 - FW_SIN_TABLE_BITS) /* angle bits below one table step (22) */
#define FW_SIN_FRAC_USE   16                       /* interpolation weight bits, Q16 */

/* fw_sin_q15 inline (it runs 4-6 times a tick). In int32: |t[i+1] - t[i]| <= 202 (one table
 * step of a Q15 sine; tests/test_fw_c_qmath.py checks the table) and w < 2^16, so the product
 * and its rounding stay far below 2^31. */
static inline int32_t fw_sin_q15(uint32_t angle)
{
    uint32_t i = angle >> FW_SIN_FRAC_SHIFT;
    int32_t w = (int32_t)((angle >> (FW_SIN_FRAC_SHIFT - FW_SIN_FRAC_USE)) & 0xFFFFu);
    int32_t t0 = fw_sin_table[i];
    int32_t t1 = fw_sin_table[i + 1u];
    return t0 + (((t1 - t0) * w + (INT32_C(1) << (FW_SIN_FRAC_USE - 1))) >> FW_SIN_FRAC_USE);
}

static inline int32_t fw_cos_q15(uint32_t angle)
{
    return fw_sin_q15(angle + 0x40000000u);
}

/* cffi-begin */
int16_t fw_sat16(int64_t x);
int32_t fw_sat32(int64_t x);
int64_t fw_rshift_round(int64_t x, int32_t n);
int64_t fw_asr64_31(int64_t x, uint32_t n);
int64_t fw_rshift_round_31(int64_t x, uint32_t n);
int64_t fw_mul_pow2_31(int64_t x, uint32_t n);
int32_t fw_angle_diff(uint32_t a, uint32_t b);
int64_t fw_div_trunc(int64_t a, int64_t b);
int64_t fw_clamp(int64_t x, int64_t lim);
int64_t fw_mul_div_trunc(int64_t a, int64_t b, int64_t c);

/** sin of a binary angle (2^32 = one turn), Q15 in [-32767, 32767]: table of
 * FW_SIN_TABLE_LEN entries (fw_sin_table.h), index = angle >> 22, linear interpolation with
 * the next 16 bits as Q16 weight w: t[i] + rshift_round((t[i+1] - t[i]) w, 16). */
int32_t fw_sin_q15(uint32_t angle);

/** cos of a binary angle in Q15: fw_sin_q15(angle + 2^30). */
int32_t fw_cos_q15(uint32_t angle);

/** floor(sqrt(x)) for 0 <= x < 2^62 (0 for x <= 0), bit by bit; in 32-bit arithmetic from the
 * highest power of 4 <= x when x < 2^32 (same result, the 64-bit loop otherwise). */
int64_t fw_isqrt(int64_t x);
/* cffi-end */

#endif /* FW_QMATH_H */
