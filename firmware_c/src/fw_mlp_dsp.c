/*
 * fw_mlp_dsp.c - the dense layer of fw_mlp.c on packed int16 pairs with the Cortex-M4 dual
 * multiply-accumulates (contract and formats in fw_mlp_dsp.h and fw_mlp.h).
 *
 * The row loops are two assembly routines (gcc 12 interleaves loads with MACs and spills
 * accumulators, which costs the pipelining of back-to-back loads; see the cycle model in
 * export/cycles.py). Each takes a job (a small struct: x, rows, bias, pair counts, number of
 * row blocks), copies it to its stack frame and runs all its blocks in one call:
 * - fw_mlp_dsp_blocks4_32 (acc64 == 0, int32 proven by the exporter): blocks of four rows; one
 *   activation pair is loaded once for the four rows and the five loads of a step are issued
 *   back to back, then four SMLAD. SMLAD adds both products and the accumulator exactly and
 *   keeps the low 32 bits: exact, since the proof bounds every partial sum below 2^31.
 *   Requantized in the assembly (FW_MLP_DSP_REQ32). A layer with three pairs (the actor's
 *   layer 1) runs fw_mlp_dsp_rows3_32 instead: x in registers, one pass per row.
 * - fw_mlp_dsp_blocks2_64 (acc64 == 1): blocks of two rows, two pairs per step (six loads back
 *   to back, four SMLALD into two 64-bit accumulators), requantized in the assembly
 *   (FW_MLP_DSP_REQ64_*, the 32-bit form of fw_mlp_dsp_out64).
 * Both run eight pairs per loop iteration, then the remaining pairs one by one. Leftover rows
 * (n_out not a multiple of 4 or 2) run in C with the ACLE intrinsic __smlald. Every
 * accumulation and requantization is exact, so the result equals the portable path (and
 * sim/fw_ref/mlp.py) bit for bit. Cycle figures: pirlhfi bench latency.
 */
#include "fw_mlp_dsp.h"

#include "fw_qmath.h"

#if defined(__ARM_FEATURE_DSP)

#include <arm_acle.h>

/* The job parameter of the naked assembly routines is read from r0 by the asm. */
#define FW_MLP_DSP_ASM_ARG __attribute__((unused))

/** The int16 pair (p[0] low half, p[1] high half) as one 32-bit word. */
static inline int16x2_t fw_mlp_dsp_pair(const int16_t *p)
{
    int16x2_t v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}

/* One step of fw_mlp_dsp_blocks4_32: x pair in r8; rows r+1, r+3, r, r+2 in r9, r10, r11, r0. */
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

/* Requantization of one int32 row (acc in the register a, shift n in the register n), as in
 * FW_MLP_DSP_ROW3: t = acc >> (n - 1), (t >> 1) + carry, n = 0 keeps acc; then sat. */
#define FW_MLP_DSP_REQ32(a, n, sat, label)                                                         \
    "subs " n ", " n ", #1\n\t"                                                                    \
    "bmi " label "f\n\t"                                                                           \
    "asr " a ", " a ", " n "\n\t"                                                                  \
    "asrs " a ", " a ", #1\n\t"                                                                    \
    "adc " a ", " a ", #0\n\t" label ":\n\t" sat "strh " a ", [r1], #2\n\t"

/**
 * Work of fw_mlp_dsp_blocks4_32: n_blocks consecutive blocks of four rows of an int32-proven
 * layer. Pair counts are given in bytes of x (4 per pair), split into the groups of eight pairs
 * the loop runs per iteration and the rest.
 */
typedef struct {
    const int16_t *x;      /* activation pairs */
    const int16_t *w;      /* first row of the first block; rows follow at stride_bytes */
    const int32_t *b;      /* bias of that row, int32 [4 n_blocks] */
    const uint8_t *shift;  /* its requantization shift, [4 n_blocks], 0..62 */
    int16_t *y;            /* out: its output, int16 [4 n_blocks] */
    uint32_t stride_bytes; /* bytes from one row to the next (2 L->stride) */
    uint32_t group_bytes;  /* 4 (n_pairs & ~7) */
    uint32_t rest_bytes;   /* 4 (n_pairs & 7) */
    uint32_t n_blocks;     /* >= 1 */
    uint32_t relu;         /* 1: ReLU (USAT #15), 0: SSAT #16 */
} fw_mlp_dsp_job4_t;

/**
 * For each block of rows r..r+3: acc = b[r+i] + sum over pairs k of SMLAD(row r+i pair k,
 * x pair k), y[r+i] = sat16(rshift_round(acc, shift[r+i])), ReLU if relu. The job is copied to
 * the stack frame (sp+0 .. sp+36, field order of fw_mlp_dsp_job4_t) and advanced there block
 * by block; between blocks every register but r3 (stride) is reloaded from it.
 * AAPCS: job in r0.
 */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_32(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job4_t *job)
{
    __asm__ volatile(
        "push {r4-r11, lr}\n\t"
        "ldm r0, {r1-r10}\n\t"
        "push {r1-r10}\n\t"
        "mov r3, r6\n\t" /* stride_bytes */
        "5:\n\t"
        "ldr r1, [sp, #0]\n\t"  /* x */
        "ldr r2, [sp, #4]\n\t"  /* row r */
        "ldr lr, [sp, #24]\n\t" /* group_bytes */
        "ldr r0, [sp, #8]\n\t"  /* b */
        "ldm r0!, {r4-r7}\n\t"
        "str r0, [sp, #8]\n\t"
        "add r12, r2, r3, lsl #1\n\t" /* row r+2 */
        "add lr, r1, lr\n\t"          /* end of the groups in x */
        "cmp r1, lr\n\t"
        "beq 2f\n\t"
        "1:\n\t" FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4
            FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 FW_MLP_DSP_STEP4 "cmp r1, lr\n\t"
        "bne 1b\n\t"
        "2:\n\t"
        "ldr lr, [sp, #28]\n\t" /* rest_bytes */
        "add lr, r1, lr\n\t"    /* end of x */
        "cmp r1, lr\n\t"
        "beq 4f\n\t"
        "3:\n\t" FW_MLP_DSP_STEP4 "cmp r1, lr\n\t"
        "bne 3b\n\t"
        "4:\n\t"
        "ldr r0, [sp, #12]\n\t" /* shift */
        "ldr r1, [sp, #16]\n\t" /* y */
        "ldr r2, [sp, #36]\n\t" /* relu */
        "ldrb r8, [r0], #1\n\t"
        "ldrb r9, [r0], #1\n\t"
        "ldrb r10, [r0], #1\n\t"
        "ldrb r11, [r0], #1\n\t"
        "str r0, [sp, #12]\n\t"
        "cmp r2, #0\n\t"
        "bne 6f\n\t" FW_MLP_DSP_REQ32("r4", "r8", "ssat r4, #16, r4\n\t", "20") FW_MLP_DSP_REQ32(
            "r5", "r9", "ssat r5, #16, r5\n\t", "21")
            FW_MLP_DSP_REQ32("r6", "r10", "ssat r6, #16, r6\n\t", "22") FW_MLP_DSP_REQ32(
                "r7", "r11", "ssat r7, #16, r7\n\t",
                "23") "b 7f\n\t"
                      "6:\n\t" FW_MLP_DSP_REQ32("r4", "r8", "usat r4, #15, r4\n\t", "24")
                          FW_MLP_DSP_REQ32("r5", "r9", "usat r5, #15, r5\n\t", "25")
                              FW_MLP_DSP_REQ32("r6", "r10", "usat r6, #15, r6\n\t", "26")
                                  FW_MLP_DSP_REQ32(
                                      "r7", "r11", "usat r7, #15, r7\n\t",
                                      "27") "7:\n\t"
                                            "str r1, [sp, #16]\n\t"
                                            "ldr r2, [sp, #4]\n\t"
                                            "add r2, r2, r3, lsl #2\n\t" /* next block: row r+4 */
                                            "str r2, [sp, #4]\n\t"
                                            "ldr r0, [sp, #32]\n\t" /* n_blocks */
                                            "subs r0, r0, #1\n\t"
                                            "str r0, [sp, #32]\n\t"
                                            "bne 5b\n\t"
                                            "add sp, sp, #40\n\t"
                                            "pop {r4-r11, pc}\n\t");
}

/* One step of fw_mlp_dsp_blocks2_64: two x pairs (r4, r5), two pairs of each row (r6-r7, r8-r9);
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

/* One pair of fw_mlp_dsp_blocks2_64 (the rest after the groups). */
#define FW_MLP_DSP_STEP1                                                                           \
    "ldr r4, [r1], #4\n\t"                                                                         \
    "ldr r6, [r2], #4\n\t"                                                                         \
    "ldr r8, [r3], #4\n\t"                                                                         \
    "smlald r10, r11, r6, r4\n\t"                                                                  \
    "smlald r12, lr, r8, r4\n\t"

/* Requantization of one 64-bit row (r10 low, r11 high word, shift n in r4; see
 * fw_mlp_dsp_out64): t = sat32(acc >> (n - 1)), v = (t >> 1) + carry, sat16, ReLU by mask r9.
 * n - 1 in 0..31 here; n = 0 and n >= 33 branch to 6f (after the function's return). */
#define FW_MLP_DSP_REQ64_6                                                                         \
    "subs r4, r4, #1\n\t"                                                                          \
    "cmp r4, #31\n\t"                                                                              \
    "bhi 6f\n\t"                                                                                   \
    "lsr r6, r10, r4\n\t"                                                                          \
    "rsb r5, r4, #32\n\t"                                                                          \
    "lsl r7, r11, r5\n\t"                                                                          \
    "orr r6, r6, r7\n\t"                                                                           \
    "asr r7, r11, r4\n\t"                                                                          \
    "cmp r7, r6, asr #31\n\t"                                                                      \
    "itt ne\n\t"                                                                                   \
    "mvnne r6, #0x80000000\n\t"                                                                    \
    "eorne r6, r6, r7, asr #31\n\t"                                                                \
    "7:\n\t"                                                                                       \
    "asrs r6, r6, #1\n\t"                                                                          \
    "adc r6, r6, #0\n\t"                                                                           \
    "8:\n\t"                                                                                       \
    "ssat r6, #16, r6\n\t"                                                                         \
    "and r7, r9, r6, asr #31\n\t"                                                                  \
    "bic r6, r6, r7\n\t"

/* The rare shifts of FW_MLP_DSP_REQ64_6: n >= 33 (t = high word >> (n - 33)) and n = 0
 * (v = sat32(acc), no rounding). */
#define FW_MLP_DSP_REQ64_SLOW_6                                                                    \
    "6:\n\t"                                                                                       \
    "adds r5, r4, #1\n\t"                                                                          \
    "beq 60f\n\t"                                                                                  \
    "sub r5, r4, #32\n\t"                                                                          \
    "asr r6, r11, r5\n\t"                                                                          \
    "b 7b\n\t"                                                                                     \
    "60:\n\t"                                                                                      \
    "mov r6, r10\n\t"                                                                              \
    "cmp r11, r10, asr #31\n\t"                                                                    \
    "itt ne\n\t"                                                                                   \
    "mvnne r6, #0x80000000\n\t"                                                                    \
    "eorne r6, r6, r11, asr #31\n\t"                                                               \
    "b 8b\n\t"

/* Requantization of one 64-bit row (r12 low, lr high word, shift n in r8; see
 * fw_mlp_dsp_out64): t = sat32(acc >> (n - 1)), v = (t >> 1) + carry, sat16, ReLU by mask r9.
 * n - 1 in 0..31 here; n = 0 and n >= 33 branch to 9f (after the function's return). */
#define FW_MLP_DSP_REQ64_9                                                                         \
    "subs r8, r8, #1\n\t"                                                                          \
    "cmp r8, #31\n\t"                                                                              \
    "bhi 9f\n\t"                                                                                   \
    "lsr r6, r12, r8\n\t"                                                                          \
    "rsb r5, r8, #32\n\t"                                                                          \
    "lsl r7, lr, r5\n\t"                                                                           \
    "orr r6, r6, r7\n\t"                                                                           \
    "asr r7, lr, r8\n\t"                                                                           \
    "cmp r7, r6, asr #31\n\t"                                                                      \
    "itt ne\n\t"                                                                                   \
    "mvnne r6, #0x80000000\n\t"                                                                    \
    "eorne r6, r6, r7, asr #31\n\t"                                                                \
    "10:\n\t"                                                                                      \
    "asrs r6, r6, #1\n\t"                                                                          \
    "adc r6, r6, #0\n\t"                                                                           \
    "11:\n\t"                                                                                      \
    "ssat r6, #16, r6\n\t"                                                                         \
    "and r7, r9, r6, asr #31\n\t"                                                                  \
    "bic r6, r6, r7\n\t"

/* The rare shifts of FW_MLP_DSP_REQ64_9: n >= 33 (t = high word >> (n - 33)) and n = 0
 * (v = sat32(acc), no rounding). */
#define FW_MLP_DSP_REQ64_SLOW_9                                                                    \
    "9:\n\t"                                                                                       \
    "adds r5, r8, #1\n\t"                                                                          \
    "beq 90f\n\t"                                                                                  \
    "sub r5, r8, #32\n\t"                                                                          \
    "asr r6, lr, r5\n\t"                                                                           \
    "b 10b\n\t"                                                                                    \
    "90:\n\t"                                                                                      \
    "mov r6, r12\n\t"                                                                              \
    "cmp lr, r12, asr #31\n\t"                                                                     \
    "itt ne\n\t"                                                                                   \
    "mvnne r6, #0x80000000\n\t"                                                                    \
    "eorne r6, r6, lr, asr #31\n\t"                                                                \
    "b 11b\n\t"

/** Work of fw_mlp_dsp_blocks2_64: n_blocks consecutive blocks of two rows of a 64-bit layer.
 *  Pair counts in bytes of x (4 per pair), split as in fw_mlp_dsp_job4_t. */
typedef struct {
    const int16_t *x;      /* activation pairs */
    const int16_t *w;      /* first row of the first block; rows follow at stride_bytes */
    const int32_t *b;      /* bias of that row, int32 [2 n_blocks] */
    const uint8_t *shift;  /* its requantization shift, [2 n_blocks], 0..62 */
    int16_t *y;            /* out: its output, int16 [2 n_blocks] */
    uint32_t stride_bytes; /* bytes from one row to the next (2 L->stride) */
    uint32_t group_bytes;  /* 4 (n_pairs & ~7) */
    uint32_t rest_bytes;   /* 4 (n_pairs & 7) */
    uint32_t n_blocks;     /* >= 1 */
    uint32_t relu_mask;    /* 0xFFFFFFFF: ReLU, 0: none */
} fw_mlp_dsp_job2_t;

/**
 * For each block of rows r, r+1: acc = b[r+i] + sum over pairs k of SMLALD(row r+i pair k,
 * x pair k) in int64, then y[r+i] = sat16(rshift_round(acc, shift[r+i])), ReLU by the mask.
 * The job is copied to the stack frame (sp+0 .. sp+36, field order of fw_mlp_dsp_job2_t) and
 * advanced there block by block. AAPCS: job in r0.
 */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks2_64(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job2_t *job)
{
    __asm__ volatile("push {r4-r11, lr}\n\t"
                     "ldm r0, {r1-r10}\n\t"
                     "push {r1-r10}\n\t"
                     "5:\n\t"
                     "ldr r1, [sp, #0]\n\t"  /* x */
                     "ldr r2, [sp, #4]\n\t"  /* row r */
                     "ldr r3, [sp, #20]\n\t" /* stride_bytes */
                     "ldr r0, [sp, #8]\n\t"  /* b */
                     "ldrd r10, r12, [r0], #8\n\t"
                     "str r0, [sp, #8]\n\t"
                     "asr r11, r10, #31\n\t"
                     "asr lr, r12, #31\n\t"
                     "add r3, r2, r3\n\t"    /* row r+1 */
                     "ldr r0, [sp, #24]\n\t" /* group_bytes */
                     "add r0, r1, r0\n\t"    /* end of the groups in x */
                     "cmp r1, r0\n\t"
                     "beq 2f\n\t"
                     "1:\n\t" FW_MLP_DSP_STEP2 FW_MLP_DSP_STEP2 FW_MLP_DSP_STEP2 FW_MLP_DSP_STEP2
                     "cmp r1, r0\n\t"
                     "bne 1b\n\t"
                     "2:\n\t"
                     "ldr r0, [sp, #28]\n\t" /* rest_bytes */
                     "add r0, r1, r0\n\t"    /* end of x */
                     "cmp r1, r0\n\t"
                     "beq 4f\n\t"
                     "3:\n\t" FW_MLP_DSP_STEP1 "cmp r1, r0\n\t"
                     "bne 3b\n\t"
                     "4:\n\t"
                     "ldr r0, [sp, #12]\n\t" /* shift */
                     "ldr r1, [sp, #16]\n\t" /* y */
                     "ldr r9, [sp, #36]\n\t" /* relu_mask */
                     "ldrb r4, [r0], #1\n\t"
                     "ldrb r8, [r0], #1\n\t"
                     "str r0, [sp, #12]\n\t" FW_MLP_DSP_REQ64_6
                     "strh r6, [r1], #2\n\t" FW_MLP_DSP_REQ64_9 "strh r6, [r1], #2\n\t"
                     "str r1, [sp, #16]\n\t"
                     "ldr r2, [sp, #4]\n\t"
                     "ldr r3, [sp, #20]\n\t"
                     "add r2, r2, r3, lsl #1\n\t" /* next block: row r+2 */
                     "str r2, [sp, #4]\n\t"
                     "ldr r0, [sp, #32]\n\t" /* n_blocks */
                     "subs r0, r0, #1\n\t"
                     "str r0, [sp, #32]\n\t"
                     "bne 5b\n\t"
                     "add sp, sp, #40\n\t"
                     "pop {r4-r11, pc}\n\t" FW_MLP_DSP_REQ64_SLOW_6 FW_MLP_DSP_REQ64_SLOW_9);
}

/** Work of fw_mlp_dsp_rows3_32: every row of an int32-proven layer with three pairs. */
typedef struct {
    const int16_t *x;     /* the three activation pairs */
    const int16_t *w;     /* row 0; rows follow at 12 bytes (stride 6) */
    const int32_t *b;     /* int32 [n_out] */
    const uint8_t *shift; /* [n_out], 0..62 */
    int16_t *y;           /* out: int16 [n_out] */
    uint32_t n_out;       /* >= 1 */
    uint32_t relu;        /* 1: ReLU (USAT #15), 0: SSAT #16 */
} fw_mlp_dsp_job3_t;

/* One row of fw_mlp_dsp_rows3_32: bias, the row's three pairs and its shift n in one chain of
 * loads, three SMLAD, then rshift_round as t = acc >> (n - 1), (t >> 1) + carry: exact for
 * n = 1..62 (a register shift by 32 or more gives the sign, and rshift_round of an int32 by
 * n >= 32 is 0, as t = 0 or -1 gives); n = 0 keeps acc. */
#define FW_MLP_DSP_ROW3(sat, label)                                                                \
    "ldr r7, [r1], #4\n\t"                                                                         \
    "ldr r8, [r2], #4\n\t"                                                                         \
    "ldr r9, [r2], #4\n\t"                                                                         \
    "ldr r10, [r2], #4\n\t"                                                                        \
    "ldrb r11, [r3], #1\n\t"                                                                       \
    "smlad r7, r8, r4, r7\n\t"                                                                     \
    "smlad r7, r9, r5, r7\n\t"                                                                     \
    "smlad r7, r10, r6, r7\n\t"                                                                    \
    "subs r11, r11, #1\n\t"                                                                        \
    "bmi " label "f\n\t"                                                                           \
    "asr r7, r7, r11\n\t"                                                                          \
    "asrs r7, r7, #1\n\t"                                                                          \
    "adc r7, r7, #0\n\t" label ":\n\t" sat "strh r7, [r0], #2\n\t"

/**
 * y[r] = sat16(rshift_round(b[r] + sum_k SMLAD(row r pair k, x pair k), shift[r])), ReLU if
 * relu, for all rows of a layer with three pairs (the actor's layer 1: 5 observations): the x
 * pairs stay in r4-r6 and each row is one pass. AAPCS: job in r0.
 */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_rows3_32(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job3_t *job)
{
    __asm__ volatile(
        "push {r4-r11, lr}\n\t"
        "ldr r7, [r0, #0]\n\t"
        "ldr r2, [r0, #4]\n\t"
        "ldr r1, [r0, #8]\n\t"
        "ldr r3, [r0, #12]\n\t"
        "ldr r12, [r0, #16]\n\t"
        "ldr lr, [r0, #20]\n\t"
        "ldr r11, [r0, #24]\n\t"
        "ldm r7, {r4-r6}\n\t"
        "mov r0, r12\n\t"             /* y */
        "add lr, r12, lr, lsl #1\n\t" /* end of y */
        "cmp r11, #0\n\t"
        "bne 2f\n\t"
        "1:\n\t" FW_MLP_DSP_ROW3("ssat r7, #16, r7\n\t",
                                 "3") "cmp r0, lr\n\t"
                                      "bne 1b\n\t"
                                      "pop {r4-r11, pc}\n\t"
                                      "2:\n\t" FW_MLP_DSP_ROW3("usat r7, #15, r7\n\t",
                                                               "4") "cmp r0, lr\n\t"
                                                                    "bne 2b\n\t"
                                                                    "pop {r4-r11, pc}\n\t");
}

/** a saturated to int32 (a fits when its high word is the sign of its low word). */
static inline int32_t fw_mlp_dsp_sat32(int64_t a)
{
    int32_t lo = (int32_t)a;
    int32_t hi = (int32_t)(a >> 32);
    if (hi != (lo >> 31)) {
        lo = (hi >> 31) ^ INT32_MAX;
    }
    return lo;
}

/**
 * int64 accumulator -> int16 output: sat16(rshift_round(acc, n)), ReLU if relu (0 <= n <= 62).
 * With t = floor(acc / 2^(n-1)), rshift_round(acc, n) = floor((t + 1) / 2) = (t >> 1) + (t & 1);
 * the map from t to the output is monotone and saturated already at t = 2^31 - 1 (2^30) and
 * t = -2^31 (-2^30), so t may be saturated to int32 first: the rest is 32-bit.
 */
static inline int16_t fw_mlp_dsp_out64(int64_t acc, uint32_t n, uint8_t relu)
{
    int32_t v;
    if (n == 0u) {
        v = fw_mlp_dsp_sat32(acc);
    } else {
        int32_t t = fw_mlp_dsp_sat32(acc >> (n - 1u));
        v = (t >> 1) + (t & 1);
    }
    return (int16_t)((relu != 0u) ? __builtin_arm_usat(v, 15) : __builtin_arm_ssat(v, 16));
}

/** Rows 0 .. 4 (n_out / 4) - 1 of an int32-proven layer with SMLAD, requantized in the asm. */
static void fw_mlp_dsp_rows4_32(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y)
{
    uint32_t pairs = (uint32_t)L->stride / 2u;
    fw_mlp_dsp_job4_t job = {x,
                             L->w,
                             L->b,
                             L->shift,
                             y,
                             2u * (uint32_t)L->stride,
                             4u * (pairs & ~7u),
                             4u * (pairs & 7u),
                             (uint32_t)L->n_out / 4u,
                             L->relu};
    fw_mlp_dsp_blocks4_32(&job);
}

/** Rows 0 .. 2 (n_out / 2) - 1 of a 64-bit layer with SMLALD, requantized in the asm. */
static void fw_mlp_dsp_rows2_64(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y)
{
    uint32_t pairs = (uint32_t)L->stride / 2u;
    fw_mlp_dsp_job2_t job = {x,
                             L->w,
                             L->b,
                             L->shift,
                             y,
                             2u * (uint32_t)L->stride,
                             4u * (pairs & ~7u),
                             4u * (pairs & 7u),
                             (uint32_t)L->n_out / 2u,
                             (L->relu != 0u) ? 0xFFFFFFFFu : 0u};
    fw_mlp_dsp_blocks2_64(&job);
}

/** Row r alone with SMLALD (exact for either accumulator width). */
static void fw_mlp_dsp_row1(const fw_mlp_layer_t *L, uint32_t r, uint32_t pairs, const int16_t *x,
                            int16_t *y)
{
    const int16_t *w0 = L->w + r * L->stride;
    uint32_t n0 = L->shift[r];
    int64_t a0 = L->b[r];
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
        if (n_out >= 2u) {
            fw_mlp_dsp_rows2_64(L, x, y);
            r = n_out & ~1u;
        }
    } else if (pairs == 3u) {
        fw_mlp_dsp_job3_t job = {x, L->w, L->b, L->shift, y, n_out, L->relu};
        fw_mlp_dsp_rows3_32(&job);
        r = n_out;
    } else if (n_out >= 4u) {
        fw_mlp_dsp_rows4_32(L, x, y);
        r = n_out & ~3u;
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
