/* fw_cordic.c - CORDIC atan2; Python twin: sim/fw_ref/cordic.py (formats in fw_cordic.h). */
#include "fw_cordic.h"

#include "fw_compiler.h"
#include "fw_qmath.h"

/* floor(atan(2^-i) 2^32 / (2 pi) + 0.5), i = 0 .. 23: cordic.ATAN_TABLE (all < 2^30) */
static const uint32_t fw_cordic_atan_table[FW_CORDIC_ITERATIONS] = {
    536870912u, 316933406u, 167458907u, 85004756u, 42667331u, 21354465u, 10679838u, 5340245u,
    2670163u,   1335087u,   667544u,    333772u,   166886u,   83443u,    41722u,    20861u,
    10430u,     5215u,      2608u,      1304u,     652u,      326u,      163u,      81u};

uint32_t fw_cordic_atan2(int64_t y, int64_t x)
{
    int64_t xs = fw_sat32(x);
    int64_t ys = fw_sat32(y);
    /* the angle accumulates mod 2^32: the Python twin's int64 sum wrapped at the end
     * (qmath.wrap_u32) is the same number, as wrapping commutes with + and - */
    uint32_t z = 0u;
    int64_t t;
    int i;
    if (xs == 0 && ys == 0) {
        return 0u;
    }
    if (xs < 0) {
        xs = -xs;
        ys = -ys;
        z = 0x80000000u;
    }
    xs *= (int64_t)1 << FW_CORDIC_PRESCALE;
    ys *= (int64_t)1 << FW_CORDIC_PRESCALE;
    /* unrolled: every shift count a constant (a 64-bit shift by a variable count is a branchy
     * sequence on the M4) */
    FW_UNROLL_24
    for (i = 0; i < FW_CORDIC_ITERATIONS; i++) {
        if (ys > 0) {
            t = xs + (ys >> i);
            ys = ys - (xs >> i);
            z += fw_cordic_atan_table[i];
        } else {
            t = xs - (ys >> i);
            ys = ys + (xs >> i);
            z -= fw_cordic_atan_table[i];
        }
        xs = t;
    }
    return z;
}
