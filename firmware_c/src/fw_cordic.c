/* fw_cordic.c - CORDIC atan2; Python twin: sim/fw_ref/cordic.py (formats in fw_cordic.h). */
#include "fw_cordic.h"

#include "fw_qmath.h"

/* floor(atan(2^-i) 2^32 / (2 pi) + 0.5), i = 0 .. 23: cordic.ATAN_TABLE */
static const int64_t fw_cordic_atan_table[FW_CORDIC_ITERATIONS] = {
    536870912, 316933406, 167458907, 85004756, 42667331, 21354465, 10679838, 5340245,
    2670163,   1335087,   667544,    333772,   166886,   83443,    41722,    20861,
    10430,     5215,      2608,      1304,     652,      326,      163,      81};

uint32_t fw_cordic_atan2(int64_t y, int64_t x)
{
    int64_t xs = fw_sat32(x);
    int64_t ys = fw_sat32(y);
    int64_t z = 0;
    int64_t t;
    int i;
    if (xs == 0 && ys == 0) {
        return 0u;
    }
    if (xs < 0) {
        xs = -xs;
        ys = -ys;
        z = (int64_t)1 << 31;
    }
    xs *= (int64_t)1 << FW_CORDIC_PRESCALE;
    ys *= (int64_t)1 << FW_CORDIC_PRESCALE;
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
    return (uint32_t)z; /* mod 2^32, as qmath.wrap_u32 */
}
