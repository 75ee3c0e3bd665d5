/*
 * pil_data.c - a test function for the PIL harness (tests/test_pil.py): initialized and
 * zero-initialized static data, to check that pil_init copies .data and zeroes .bss.
 */
#include <stdint.h>

int32_t pil_data_next(void);

static int32_t pil_data_start = 41; /* .data, 4 bytes */
static int32_t pil_data_calls[4];   /* .bss, 16 bytes */

/** After pil_init: 41, 43, 45, ... (start + calls so far, both counting up by one). */
int32_t pil_data_next(void)
{
    int32_t i = (pil_data_start >> 8) & 3; /* 0 while start < 256, unknown to the compiler */
    int32_t k = pil_data_calls[i];
    pil_data_calls[i] = k + 1;
    return pil_data_start++ + k;
}

int32_t pil_data_sum6(int32_t a, int32_t b, int32_t c, int32_t d, int32_t e, int32_t f);

/** a + 2b + 3c + 4d + 5e + 6f: order-sensitive, two arguments on the stack (AAPCS). */
int32_t pil_data_sum6(int32_t a, int32_t b, int32_t c, int32_t d, int32_t e, int32_t f)
{
    return a + 2 * b + 3 * c + 4 * d + 5 * e + 6 * f;
}
