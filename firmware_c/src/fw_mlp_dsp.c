/*
 * fw_mlp_dsp.c - the dense layer of fw_mlp.c on packed int16 pairs with the Cortex-M4 dual
 * multiply-accumulates (contract and formats in fw_mlp_dsp.h and fw_mlp.h).
 *
 * The inner loops are two small assembly routines (gcc 12 interleaves loads with MACs and
 * spills accumulators, which costs the pipelining of back-to-back loads; see the cycle model
 * in export/cycles.py):
 * - fw_mlp_dsp_dot4_32 (acc64 == 0, int32 proven by the exporter): four rows at a time; one
 *   activation pair is loaded once for the four rows and the five loads of a step are issued
 *   back to back, then four SMLAD. SMLAD adds both products and the accumulator exactly and
 *   keeps the low 32 bits: exact, since the proof bounds every partial sum below 2^31.
 * - fw_mlp_dsp_dot2_64 (acc64 == 1): two rows at a time, two pairs per step (six loads back
 *   to back, four SMLALD into two 64-bit accumulators).
 * Both run four pairs per loop iteration, then the remaining pairs one by one. Leftover rows
 * (n_out not a multiple of 4 or 2) run in C with the ACLE intrinsic __smlald. The rounding
 * constant 2^(shift-1) of the 64-bit rows is added to the initial accumulator, so their
 * requantization is one shift. Every accumulation is exact, so the result equals the
 * portable path (and sim/fw_ref/mlp.py) bit for bit. Cycle figures: pirlhfi bench latency.
 */
#include "fw_mlp_dsp.h"

#include "fw_qmath.h"

#if defined(__ARM_FEATURE_DSP)

#include <arm_acle.h>

/* Parameters of the naked assembly routines are read from r0-r3 and the stack by the asm. */
#define FW_MLP_DSP_ASM_ARG __attribute__((unused))

/** The int16 pair (p[0] low half, p[1] high half) as one 32-bit word. */
static inline int16x2_t fw_mlp_dsp_pair(const int16_t *p)
{
    int16x2_t v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}

/* One step of fw_mlp_dsp_dot4_32: x pair in r8; rows r+1, r+3, r, r+2 in r9, r10, r11, r0. */
#define FW_MLP_DSP_STEP4                                                                           \
    "ldr r8, [r1], #4\n\t"                                                                         \
    "ldr r9, [r2, r3]\n\t"                                                                         \
    "ldr r10, [r12, r3]\n\t"                                                                       \
    "ldr r11, [r2], #4\n\t"                                                                        \
    "ldr r0, [r12], #4\n\t"                                                                        \
    "smlad r5, r9, r8, r5\n\t"                                                                     \
    "smlad r7, r10, r8, r7\n\t"                                                                    \
    "smlad r4, r11, r8, r4\n\t"                                                                    \
    "smlad r6, r0, r8, r6\n\t"

/**
 * acc[i] += sum over pairs k < n_pairs of SMLAD(row r+i pair k, x pair k), i = 0..3.
 * acc: int32 [4] (in: partial sums, out: sums); x: activation pairs; w: row r, rows r+1..r+3
 * follow at stride_bytes each; n_pairs >= 0. Groups of four pairs per loop iteration, then
 * the rest one by one. AAPCS: r0-r3 arguments, n_pairs on the stack.
 */
__attribute__((naked, noinline)) static void
fw_mlp_dsp_dot4_32(FW_MLP_DSP_ASM_ARG int32_t *acc, FW_MLP_DSP_ASM_ARG const int16_t *x,
                   FW_MLP_DSP_ASM_ARG const int16_t *w, FW_MLP_DSP_ASM_ARG uint32_t stride_bytes,
                   FW_MLP_DSP_ASM_ARG uint32_t n_pairs)
{
    __asm__ volatile("push {r4-r11, lr}\n\t"
                     "ldr lr, [sp, #36]\n\t" /* n_pairs */
                     "push {r0}\n\t"
                     "bic lr, lr, #3\n\t"
                     "add lr, r1, lr, lsl #2\n\t"  /* end of the groups in x */
                     "add r12, r2, r3, lsl #1\n\t" /* row r+2 */
                     "ldm r0, {r4-r7}\n\t"
                     "cmp r1, lr\n\t"
                     "beq 2f\n\t"
                     "1:\n\t" FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4
                     "cmp r1, lr\n\t"
                     "bne 1b\n\t"
                     "2:\n\t"
                     "ldr lr, [sp, #40]\n\t" /* n_pairs */
                     "and lr, lr, #3\n\t"
                     "add lr, r1, lr, lsl #2\n\t" /* end of x */
                     "cmp r1, lr\n\t"
                     "beq 4f\n\t"
                     "3:\n\t" FW_MLP_DSP_STEP4 "cmp r1, lr\n\t"
                     "bne 3b\n\t"
                     "4:\n\t"
                     "pop {r0}\n\t"
                     "stm r0, {r4-r7}\n\t"
                     "pop {r4-r11, pc}\n\t");
}

/* One step of fw_mlp_dsp_dot2_64: two x pairs (r4, r5), two pairs of each row (r6-r7, r8-r9);
 * accumulators r10:r11 (row r) and r12:lr (row r+1), low word first. */
#define FW_MLP_DSP_STEP2                                                                           \
    "ldr r4, [r1], #4\n\t"                                                                         \
    "ldr r5, [r1], #4\n\t"                                                                         \
    "ldr r6, [r2], #4\n\t"                                                                         \
    "ldr r7, [r2], #4\n\t"                                                                         \
    "ldr r8, [r3], #4\n\t"                                                                         \
    "ldr r9, [r3], #4\n\t"                                                                         \
    "smlald r10, r11, r6, r4\n\t"                                                                  \
    "smlald r12, lr, r8, r4\n\t"                                                                   \
    "smlald r10, r11, r7, r5\n\t"                                                                  \
    "smlald r12, lr, r9, r5\n\t"

/* One pair of fw_mlp_dsp_dot2_64 (the rest after the groups). */
#define FW_MLP_DSP_STEP1                                                                           \
    "ldr r4, [r1], #4\n\t"                                                                         \
    "ldr r6, [r2], #4\n\t"                                                                         \
    "ldr r8, [r3], #4\n\t"                                                                         \
    "smlald r10, r11, r6, r4\n\t"                                                                  \
    "smlald r12, lr, r8, r4\n\t"

/**
 * acc[i] += sum over pairs k < n_pairs of SMLALD(row i pair k, x pair k), i = 0, 1.
 * acc: int64 [2] (in: partial sums, out: sums); x: activation pairs; w0, w1: the two rows;
 * n_pairs >= 0. Groups of four pairs per loop iteration, then the rest one by one.
 * AAPCS: r0-r3 arguments, n_pairs on the stack.
 */
__attribute__((naked, noinline)) static void
fw_mlp_dsp_dot2_64(FW_MLP_DSP_ASM_ARG int64_t *acc, FW_MLP_DSP_ASM_ARG const int16_t *x,
                   FW_MLP_DSP_ASM_ARG const int16_t *w0, FW_MLP_DSP_ASM_ARG const int16_t *w1,
                   FW_MLP_DSP_ASM_ARG uint32_t n_pairs)
{
    __asm__ volatile("push {r4-r11, lr}\n\t"
                     "ldr r4, [sp, #36]\n\t" /* n_pairs */
                     "push {r0}\n\t"
                     "ldrd r10, r11, [r0, #0]\n\t"
                     "ldrd r12, lr, [r0, #8]\n\t"
                     "bic r4, r4, #3\n\t"
                     "add r0, r1, r4, lsl #2\n\t" /* end of the groups in x */
                     "cmp r1, r0\n\t"
                     "beq 2f\n\t"
                     "1:\n\t" FW_MLP_DSP_STEP2 FW_MLP_DSP_STEP2 "cmp r1, r0\n\t"
                     "bne 1b\n\t"
                     "2:\n\t"
                     "ldr r4, [sp, #40]\n\t" /* n_pairs */
                     "and r4, r4, #3\n\t"
                     "add r0, r1, r4, lsl #2\n\t" /* end of x */
                     "cmp r1, r0\n\t"
                     "beq 4f\n\t"
                     "3:\n\t" FW_MLP_DSP_STEP1 "cmp r1, r0\n\t"
                     "bne 3b\n\t"
                     "4:\n\t"
                     "pop {r0}\n\t"
                     "strd r10, r11, [r0, #0]\n\t"
                     "strd r12, lr, [r0, #8]\n\t"
                     "pop {r4-r11, pc}\n\t");
}

/** rshift_round(a, n) of an int32 accumulator, exact without a wider type: for 1 <= n <= 31,
 *  (a + 2^(n-1)) >> n = (a >> n) + bit n-1 of a; for n >= 32, |a| < 2^(n-1) gives 0. */
static inline int32_t fw_mlp_dsp_round32(int32_t a, uint32_t n)
{
    if (n >= 32u) {
        return 0;
    }
    if (n == 0u) {
        return a;
    }
    return (a >> n) + ((a >> (n - 1u)) & 1);
}

/** Four int32 accumulators -> int16 outputs: sat16 (SSAT #16), or with ReLU max(sat16, 0)
 *  (USAT #15); the ReLU test is made once for the four rows. */
static inline void fw_mlp_dsp_out4(const int32_t a[4], const uint8_t *shift, uint8_t relu,
                                   int16_t *y)
{
    if (relu != 0u) {
        for (uint32_t i = 0; i < 4u; i++) {
            y[i] = (int16_t)__builtin_arm_usat(fw_mlp_dsp_round32(a[i], shift[i]), 15);
        }
    } else {
        for (uint32_t i = 0; i < 4u; i++) {
            y[i] = (int16_t)__builtin_arm_ssat(fw_mlp_dsp_round32(a[i], shift[i]), 16);
        }
    }
}

/** Initial 64-bit accumulator of a row: bias plus the rounding constant of a shift by n. */
static inline int64_t fw_mlp_dsp_bias64(int32_t b, uint32_t n)
{
    return (int64_t)b + ((n > 0u) ? ((int64_t)1 << (n - 1u)) : 0);
}

/** Pre-biased 64-bit accumulator -> int16 output: sat16(acc >> n), ReLU if relu. */
static inline int16_t fw_mlp_dsp_out64(int64_t acc, uint32_t n, uint8_t relu)
{
    int16_t v = fw_sat16(acc >> n);
    if ((relu != 0u) && (v < 0)) {
        v = 0;
    }
    return v;
}

/** Rows r..r+3 of an int32-proven layer with SMLAD. */
static void fw_mlp_dsp_rows4(const fw_mlp_layer_t *L, uint32_t r, uint32_t pairs, const int16_t *x,
                             int16_t *y)
{
    int32_t a[4] = {L->b[r], L->b[r + 1u], L->b[r + 2u], L->b[r + 3u]};
    fw_mlp_dsp_dot4_32(a, x, L->w + r * L->stride, 2u * (uint32_t)L->stride, pairs);
    fw_mlp_dsp_out4(a, L->shift + r, L->relu, y + r);
}

/** Rows r, r+1 of a 64-bit layer with SMLALD. */
static void fw_mlp_dsp_rows2_64(const fw_mlp_layer_t *L, uint32_t r, uint32_t pairs,
                                const int16_t *x, int16_t *y)
{
    const int16_t *w0 = L->w + r * L->stride;
    uint32_t n0 = L->shift[r];
    uint32_t n1 = L->shift[r + 1u];
    int64_t a[2] = {fw_mlp_dsp_bias64(L->b[r], n0), fw_mlp_dsp_bias64(L->b[r + 1u], n1)};
    fw_mlp_dsp_dot2_64(a, x, w0, w0 + L->stride, pairs);
    y[r] = fw_mlp_dsp_out64(a[0], n0, L->relu);
    y[r + 1u] = fw_mlp_dsp_out64(a[1], n1, L->relu);
}

/** Row r alone with SMLALD (exact for either accumulator width). */
static void fw_mlp_dsp_row1(const fw_mlp_layer_t *L, uint32_t r, uint32_t pairs, const int16_t *x,
                            int16_t *y)
{
    const int16_t *w0 = L->w + r * L->stride;
    uint32_t n0 = L->shift[r];
    int64_t a0 = fw_mlp_dsp_bias64(L->b[r], n0);
    for (uint32_t k = 0; k < 2u * pairs; k += 2u) {
        a0 = __smlald(fw_mlp_dsp_pair(w0 + k), fw_mlp_dsp_pair(x + k), a0);
    }
    y[r] = fw_mlp_dsp_out64(a0, n0, L->relu);
}

void fw_mlp_dsp_layer(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y)
{
    uint32_t n_out = L->n_out;
    uint32_t pairs = (uint32_t)L->stride / 2u;
    uint32_t r = 0;
    if (L->acc64 != 0u) {
        for (; r + 2u <= n_out; r += 2u) {
            fw_mlp_dsp_rows2_64(L, r, pairs, x, y);
        }
    } else {
        for (; r + 4u <= n_out; r += 4u) {
            fw_mlp_dsp_rows4(L, r, pairs, x, y);
        }
    }
    for (; r < n_out; r++) {
        fw_mlp_dsp_row1(L, r, pairs, x, y);
    }
    if ((n_out & 1u) != 0u) {
        y[n_out] = 0;
    }
}

#else
/* Without the DSP extension this file is empty; ISO C wants a declaration in it. */
typedef int fw_mlp_dsp_unused_t;
#endif
