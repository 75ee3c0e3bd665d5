/*
 * pil_dot.c - a test function for the PIL harness (tests/test_pil.py), independent of the
 * exported MLP: a Q12 dot product with the project's rounding rule and int16 saturation.
 */
#include <stdint.h>

int32_t pil_dot_q12(const int16_t *a, const int16_t *b, int32_t n, int16_t *out);

/** sat16((sum a[i] * b[i] + 2^11) >> 12) of Q12 x Q12 terms, stored in *out and returned. */
int32_t pil_dot_q12(const int16_t *a, const int16_t *b, int32_t n, int16_t *out)
{
    int64_t acc = 0;
    for (int32_t i = 0; i < n; i++) {
        acc += (int32_t)a[i] * (int32_t)b[i];
    }
    acc = (acc + 2048) >> 12;
    if (acc > INT16_MAX) {
        acc = INT16_MAX;
    }
    if (acc < INT16_MIN) {
        acc = INT16_MIN;
    }
    *out = (int16_t)acc;
    return (int32_t)acc;
}
