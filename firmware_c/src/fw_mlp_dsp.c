/*
 * fw_mlp_dsp.c - the dense layer of fw_mlp.c on packed int16 pairs with the Cortex-M4 dual
 * multiply-accumulates (contract and formats in fw_mlp_dsp.h and fw_mlp.h).
 *
 * The weights come block-interleaved (fw_mlp.h: four rows per block, pair k of the block's
 * rows 0..3 in four consecutive words), so the whole of a block is one forward stream: per
 * activation pair one LDR of x and four LDR of weights issued back to back (the M4 pipelines
 * a load after a load: 6 cycles for the five), then four dual MACs: 10 cycles per 8 MACs. The
 * bias holds the rounding term of the requantization (fw_mlp.h), so a row's output is
 * sat(acc >> shift): one ASR by a register and one SSAT/USAT. The row loops are assembly
 * routines (gcc 12 interleaves loads with MACs and spills accumulators, which costs that
 * pipelining; see the cycle model in verify/cycles.py), each running all full blocks
 * of a layer in one call:
 * - fw_mlp_dsp_blocks4_32_relu / _lin (acc64 == 0, int32 proven by the exporter): four SMLAD
 *   per pair into four int32 accumulators, the pairs fully unrolled in chunks of 32 (x by
 *   immediate offsets, no loop counter; a computed entry for the leftover pairs), the block
 *   state in registers. SMLAD adds both products and the accumulator and keeps the low 32
 *   bits: exact, since the proof bounds every partial sum below 2^31.
 * - fw_mlp_dsp_blocks8_p32_relu / _lin (acc64 == 0 and exactly 32 pairs: the actor's 64x64
 *   layer): two blocks per pass into eight accumulators, so one x load serves eight rows
 *   (19 cycles per 16 MACs instead of 20); x is copied to the stack, as all fourteen
 *   registers are taken. An odd last block goes to fw_mlp_dsp_blocks4_32.
 * - fw_mlp_dsp_blocks4_64_p32_relu / _lin (acc64 == 1 and exactly 32 pairs: the 64x64 layer
 *   of an actor whose proof needs int64): four SMLALD per pair into four int64 accumulators
 *   (r4-r11); x copied to the stack, so one run of five loads per pair (10 cycles per 8 MACs),
 *   the 32 pairs fully unrolled, the block state in the frame.
 * - fw_mlp_dsp_blocks4_64 (acc64 == 1, other pair counts): the same MACs with x and w both
 *   by pointer (two runs of loads per pair), eight pairs per loop iteration, then the rest one
 *   by one.
 *   Both requantize in the assembly (FW_MLP_DSP_REQ64, the value of fw_mlp_dsp_out64, the C
 *   form used for the rows of a last block): a sum that fits int32 (the usual case) is ASR +
 *   SAT as in the int32 path after a 2-cycle check, a wider one takes an out-of-line 64-bit
 *   shift and saturation to int32 first.
 * - fw_mlp_dsp_rows3_32 (acc64 == 0 and three pairs: the actor's layer 1, 5 or 6
 *   observations): x in registers, one pass per row over its three interleaved words.
 * A last block of one row (the actor's output layer) has contiguous pairs: fw_mlp_dsp_dot1,
 * SMLALD in runs of eight loads; the rows of a last block of 2-3 rows run in C with the ACLE
 * intrinsic __smlald. Every accumulation and requantization is exact, so the result equals
 * the portable path (and sim/fw_ref/mlp.py) bit for bit. Cycle figures: pirlhfi bench latency.
 */
#include "fw_mlp_dsp.h"

#if defined(__ARM_FEATURE_DSP)

#include <arm_acle.h>

#include "fw_qmath.h"

/* The job parameter of the naked assembly routines is read from r0 by the asm. */
#define FW_MLP_DSP_ASM_ARG __attribute__((unused))

/** The int16 pair (p[0] low half, p[1] high half) as one 32-bit word. */
static inline int16x2_t fw_mlp_dsp_pair(const int16_t *p)
{
    int16x2_t v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}

/**
 * Work of fw_mlp_dsp_blocks4_64: n_blocks consecutive blocks of four rows. Pair counts are given
 * in bytes of x (4 per pair), split into the groups of eight pairs the loop runs per iteration
 * and the rest. Field order = stack frame layout of the routine (sp+0 .. sp+32).
 */
typedef struct {
    const int16_t *x;     /* activation pairs */
    const int16_t *w;     /* the first block; the next block follows the last pair */
    const int32_t *b;     /* bias of its first row, int32 [4 n_blocks] */
    const uint8_t *shift; /* its requantization shift, [4 n_blocks], 0..62 */
    int16_t *y;           /* out: its output, int16 [4 n_blocks] */
    uint32_t group_bytes; /* 4 (n_pairs & ~7) */
    uint32_t rest_bytes;  /* 4 (n_pairs & 7) */
    uint32_t n_blocks;    /* >= 1 */
    uint32_t relu;        /* 1: ReLU (USAT #15), 0: SSAT #16 */
} fw_mlp_dsp_job4_t;

/**
 * Work of fw_mlp_dsp_blocks4_32_relu / _lin: all full blocks of an int32-proven layer. The
 * pairs run in chunks of 32 (FW_MLP_DSP_CHUNK), the fully unrolled loop body, which addresses
 * x by immediate offsets from a chunk base; the first chunk holds the 1..32 pairs left over
 * (n_pairs - 32 (chunks - 1)) and starts skip_bytes into the body, with its base that much
 * (4 bytes per skipped pair) below x so that the offsets still match. The last four fields
 * are the stack frame (sp+0 .. sp+12) of the routine.
 */
typedef struct {
    const int16_t *w;     /* the first block; the next block follows the last pair */
    const int32_t *b;     /* bias of its first row, int32 [4 n_blocks] */
    const uint8_t *shift; /* its requantization shift, [4 n_blocks], 0..62 */
    int16_t *y;           /* out: its output, int16 [4 n_blocks] */
    uintptr_t x_first;    /* base of the first chunk: x - 4 (32 - pairs in it) */
    uint32_t skip_bytes;  /* FW_MLP_DSP_STEP_BYTES (32 - pairs in the first chunk) */
    uintptr_t x_last;     /* base of the last chunk: x + 4 n_pairs - 128 */
    int16_t *y_end;       /* y + 4 n_blocks */
} fw_mlp_dsp_job32_t;

/** Pairs per unrolled chunk of fw_mlp_dsp_blocks4_32 and code bytes per pair (9 wide insns). */
#define FW_MLP_DSP_CHUNK      32u
#define FW_MLP_DSP_STEP_BYTES 36u

/* Pair k of a chunk of fw_mlp_dsp_blocks4_32: x pair k from the chunk base r0 into r3, the four
 * rows' pairs into r8-r11 (one run of five pipelined loads), four SMLAD into r4-r7. Every
 * instruction is 32-bit (.w), so each pair is FW_MLP_DSP_STEP_BYTES of code. */
#define FW_MLP_DSP_STEP32(k)                                                                       \
    "ldr.w r3, [r0, #" #k "*4]\n\t"                                                                \
    "ldr.w r8, [r1], #4\n\t"                                                                       \
    "ldr.w r9, [r1], #4\n\t"                                                                       \
    "ldr.w r10, [r1], #4\n\t"                                                                      \
    "ldr.w r11, [r1], #4\n\t"                                                                      \
    "smlad r4, r8, r3, r4\n\t"                                                                     \
    "smlad r5, r9, r3, r5\n\t"                                                                     \
    "smlad r6, r10, r3, r6\n\t"                                                                    \
    "smlad r7, r11, r3, r7\n\t"
#define FW_MLP_DSP_STEPS8(a, b, c, d, e, f, g, h)                                                  \
    FW_MLP_DSP_STEP32(a)                                                                           \
    FW_MLP_DSP_STEP32(b)                                                                           \
    FW_MLP_DSP_STEP32(c)                                                                           \
    FW_MLP_DSP_STEP32(d)                                                                           \
    FW_MLP_DSP_STEP32(e) FW_MLP_DSP_STEP32(f) FW_MLP_DSP_STEP32(g) FW_MLP_DSP_STEP32(h)

/*
 * fw_mlp_dsp_blocks4_32 with the saturation sat ("ssat rX, #16, rX" or "usat rX, #15, rX" for
 * ReLU, rX = %0..%3 replaced below by name): for each block of rows r..r+3, acc = b[r+i] + sum
 * over pairs k of SMLAD(row r+i pair k, x pair k), y[r+i] = sat(acc >> shift[r+i]).
 * SMLAD adds both products and the accumulator and keeps the low 32 bits: exact, as the
 * exporter's proof bounds every partial sum below 2^31. The bias holds the rounding term
 * (fw_mlp.h), so the floor shift is the rounding one; ASR by a register of 32..62 gives the
 * sign, the floor of an int32 divided by 2^n for those n. Registers: r0 chunk base, r1 w (runs
 * on from block to block), r2 b, r12 shift, lr y, r3 x pair, r4-r7 accumulators, r8-r11 weight
 * pairs, then the shifts. AAPCS: job in r0.
 */
#define FW_MLP_DSP_BLOCKS4_32(sat4, sat5, sat6, sat7)                                              \
    "push {r4-r11, lr}\n\t"                                                                        \
    "ldm r0!, {r1, r2, r12, lr}\n\t"                                                               \
    "ldm r0, {r3-r6}\n\t"                                                                          \
    "sub sp, sp, #16\n\t"                                                                          \
    "cbz r4, 4f\n\t"                                                                               \
    "adr.w r7, 1f\n\t"                                                                             \
    "add r4, r4, r7\n\t"                                                                           \
    "orr r4, r4, #1\n\t" /* the entry address (Thumb) of the first chunk, 0: the body start */     \
    "4:\n\t"                                                                                       \
    "stm sp, {r3-r6}\n\t" /* x_first, entry, x_last, y_end */                                      \
    "5:\n\t"                                                                                       \
    "ldr r4, [r2], #4\n\t"                                                                         \
    "ldr r5, [r2], #4\n\t"                                                                         \
    "ldr r6, [r2], #4\n\t"                                                                         \
    "ldr r7, [r2], #4\n\t"                                                                         \
    "ldr r0, [sp, #0]\n\t"                                                                         \
    "ldr r3, [sp, #4]\n\t"                                                                         \
    "cmp r3, #0\n\t"                                                                               \
    "it ne\n\t"                                                                                    \
    "bxne r3\n\t"                                                                                  \
    "1:\n\t" FW_MLP_DSP_STEPS8(0, 1, 2, 3, 4, 5, 6, 7)                                             \
        FW_MLP_DSP_STEPS8(8, 9, 10, 11, 12, 13, 14, 15)                                            \
            FW_MLP_DSP_STEPS8(16, 17, 18, 19, 20, 21, 22, 23) FW_MLP_DSP_STEPS8(                   \
                24, 25, 26, 27, 28, 29, 30, 31) "ldr r3, [sp, #8]\n\t"                             \
                                                "ldrb r8, [r12], #1\n\t"                           \
                                                "ldrb r9, [r12], #1\n\t"                           \
                                                "ldrb r10, [r12], #1\n\t"                          \
                                                "ldrb r11, [r12], #1\n\t"                          \
                                                "cmp r0, r3\n\t"                                   \
                                                "bne 3f\n\t"                                       \
                                                "asr r4, r4, r8\n\t"                               \
                                                "asr r5, r5, r9\n\t"                               \
                                                "asr r6, r6, r10\n\t"                              \
                                                "asr r7, r7, r11\n\t" sat4 sat5 sat6 sat7          \
                                                "strh r4, [lr], #2\n\t"                            \
                                                "strh r5, [lr], #2\n\t"                            \
                                                "strh r6, [lr], #2\n\t"                            \
                                                "strh r7, [lr], #2\n\t"                            \
                                                "ldr r3, [sp, #12]\n\t"                            \
                                                "cmp lr, r3\n\t"                                   \
                                                "bne 5b\n\t"                                       \
                                                "add sp, sp, #16\n\t"                              \
                                                "pop {r4-r11, pc}\n\t"                             \
                                                "3:\n\t" /* next chunk */                          \
                                                "sub r12, r12, #4\n\t"                             \
                                                "add r0, r0, #128\n\t"                             \
                                                "b 1b\n\t"

/** fw_mlp_dsp_blocks4_32 of a hidden layer: ReLU (USAT #15 = max(sat16(v), 0)). */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_32_relu(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS4_32("usat r4, #15, r4\n\t", "usat r5, #15, r5\n\t",
                                           "usat r6, #15, r6\n\t", "usat r7, #15, r7\n\t"));
}

/** fw_mlp_dsp_blocks4_32 of an output layer: SSAT #16. */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_32_lin(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS4_32("ssat r4, #16, r4\n\t", "ssat r5, #16, r5\n\t",
                                           "ssat r6, #16, r6\n\t", "ssat r7, #16, r7\n\t"));
}

/* One pair of fw_mlp_dsp_blocks4_64: x pair in r2, rows 0-2 in r3, r12, lr, row 3 in r3;
 * accumulators r4:r5 .. r10:r11 (low word first). Five loads in two runs: four data registers
 * are all the 64-bit accumulators leave. */
#define FW_MLP_DSP_STEP64                                                                          \
    "ldr r2, [r0], #4\n\t"                                                                         \
    "ldr r3, [r1], #4\n\t"                                                                         \
    "ldr r12, [r1], #4\n\t"                                                                        \
    "ldr lr, [r1], #4\n\t"                                                                         \
    "smlald r4, r5, r3, r2\n\t"                                                                    \
    "smlald r6, r7, r12, r2\n\t"                                                                   \
    "smlald r8, r9, lr, r2\n\t"                                                                    \
    "ldr r3, [r1], #4\n\t"                                                                         \
    "smlald r10, r11, r3, r2\n\t"

/* Saturation of r to int16 (op "ssat", bits "16") or to 0..32767 for ReLU ("usat", "15"). */
#define FW_MLP_DSP_SAT(op, bits, r) op " " r ", #" bits ", " r "\n\t"

/* Requantization of one 64-bit row (lo, hi; shift n in sh) to t = sat32(acc >> n) in lo, then
 * sat (op/bits as FW_MLP_DSP_SAT): if acc fits int32 (hi is the sign of lo), acc >> n is lo >> n
 * (an ASR by a register of 32..62 gives the sign, the floor for those n too) and fits int32: two
 * cycles more than the int32 path. Otherwise the label s (after the function's return) shifts
 * the 64-bit value (FW_MLP_DSP_REQ64_SLOW) and comes back at d. */
#define FW_MLP_DSP_REQ64(lo, hi, sh, op, bits, s, d)                                               \
    "cmp " hi ", " lo ", asr #31\n\t"                                                              \
    "bne " s "f\n\t"                                                                               \
    "asr " lo ", " lo ", " sh "\n\t" d ":\n\t" FW_MLP_DSP_SAT(op, bits, lo)

/* The rows of FW_MLP_DSP_REQ64 beyond int32 (lr is free): for n = 0..31 the low word of acc >> n
 * is lo >> n | hi << (32 - n) (a register shift by 32 gives 0, so n = 0 is exact) and its high
 * word hi >> n; that is saturated to int32 (to INT32_MAX, or INT32_MIN for a negative high word,
 * when the high word is not the sign of the low word). For n = 32..62, acc >> n is
 * hi >> (n - 32), which fits int32. */
#define FW_MLP_DSP_REQ64_SLOW(lo, hi, sh, s, d)                                                    \
    s ":\n\t"                                                                                      \
      "cmp " sh ", #31\n\t"                                                                        \
      "bhi 9f\n\t"                                                                                 \
      "lsr " lo ", " lo ", " sh "\n\t"                                                             \
      "rsb lr, " sh ", #32\n\t"                                                                    \
      "lsl lr, " hi ", lr\n\t"                                                                     \
      "orr " lo ", " lo ", lr\n\t"                                                                 \
      "asr " hi ", " hi ", " sh "\n\t"                                                             \
      "cmp " hi ", " lo ", asr #31\n\t"                                                            \
      "itt ne\n\t"                                                                                 \
      "mvnne " lo ", #0x80000000\n\t"                                                              \
      "eorne " lo ", " lo ", " hi ", asr #31\n\t"                                                  \
      "b " d "b\n\t"                                                                               \
      "9:\n\t"                                                                                     \
      "sub lr, " sh ", #32\n\t"                                                                    \
      "asr " lo ", " hi ", lr\n\t"                                                                 \
      "b " d "b\n\t"

/* The four rows' requantization of fw_mlp_dsp_blocks4_64 (shifts read at [r1], r1 += 4; outputs
 * stored at [r0], r0 += 8), labels from the prefix p. */
#define FW_MLP_DSP_REQ64_BLOCK(op, bits, p)                                                        \
    "ldrb r2, [r1], #1\n\t" FW_MLP_DSP_REQ64(                                                      \
        "r4", "r5", "r2", op, bits, p "0",                                                         \
        p "1") "strh r4, [r0], #2\n\t"                                                             \
               "ldrb r2, [r1], #1\n\t" FW_MLP_DSP_REQ64(                                           \
                   "r6", "r7", "r2", op, bits, p "2",                                              \
                   p "3") "strh r6, [r0], #2\n\t"                                                  \
                          "ldrb r2, [r1], #1\n\t" FW_MLP_DSP_REQ64(                                \
                              "r8", "r9", "r2", op, bits, p "4",                                   \
                              p "5") "strh r8, [r0], #2\n\t"                                       \
                                     "ldrb r2, [r1], #1\n\t" FW_MLP_DSP_REQ64(                     \
                                         "r10", "r11", "r2", op, bits, p "6",                      \
                                         p "7") "strh r10, [r0], #2\n\t"

/* The slow paths of FW_MLP_DSP_REQ64_BLOCK(op, bits, p). */
#define FW_MLP_DSP_REQ64_SLOW_BLOCK(p)                                                             \
    FW_MLP_DSP_REQ64_SLOW("r4", "r5", "r2", p "0", p "1")                                          \
    FW_MLP_DSP_REQ64_SLOW("r6", "r7", "r2", p "2", p "3")                                          \
    FW_MLP_DSP_REQ64_SLOW("r8", "r9", "r2", p "4", p "5")                                          \
    FW_MLP_DSP_REQ64_SLOW("r10", "r11", "r2", p "6", p "7")

/**
 * For each block of rows r..r+3: acc = b[r+i] + sum over pairs k of SMLALD(row r+i pair k,
 * x pair k) in int64, then y[r+i] = sat16(acc >> shift[r+i]), ReLU if relu (the bias holds
 * the rounding term).
 * The job is copied to the stack frame (sp+0 .. sp+32, the loop end at sp+36; the weight
 * pointer is kept at sp+4 while r1 serves the requantization) and advanced there block by
 * block. AAPCS: job in r0.
 */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_64(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job4_t *job)
{
    __asm__ volatile(
        "push {r4-r11, lr}\n\t"
        "ldm r0, {r1-r9}\n\t"
        "push {r1-r10}\n\t" /* the job and one word: the loop end at sp+36 */
        "5:\n\t"
        "ldr r3, [sp, #8]\n\t" /* b */
        "ldm r3!, {r4, r6, r8, r10}\n\t"
        "str r3, [sp, #8]\n\t"
        "asr r5, r4, #31\n\t"
        "asr r7, r6, #31\n\t"
        "asr r9, r8, #31\n\t"
        "asr r11, r10, #31\n\t"
        "ldr r0, [sp, #0]\n\t"  /* x */
        "ldr r1, [sp, #4]\n\t"  /* w of this block */
        "ldr r2, [sp, #20]\n\t" /* group_bytes */
        "add r2, r0, r2\n\t"    /* end of the groups in x */
        "str r2, [sp, #36]\n\t" /* the loop's end: r2 is data in the loop */
        "cmp r0, r2\n\t"
        "beq 2f\n\t"
        "1:\n\t" FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64
            FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64 FW_MLP_DSP_STEP64
        "ldr r2, [sp, #36]\n\t"
        "cmp r0, r2\n\t"
        "bne 1b\n\t"
        "2:\n\t"
        "ldr r2, [sp, #24]\n\t" /* rest_bytes */
        "add r2, r0, r2\n\t"    /* end of x */
        "str r2, [sp, #36]\n\t"
        "cmp r0, r2\n\t"
        "beq 4f\n\t"
        "3:\n\t" FW_MLP_DSP_STEP64 "ldr r2, [sp, #36]\n\t"
        "cmp r0, r2\n\t"
        "bne 3b\n\t"
        "4:\n\t"
        "str r1, [sp, #4]\n\t"  /* the next block's weights */
        "ldr r1, [sp, #12]\n\t" /* shift */
        "ldr r0, [sp, #16]\n\t" /* y */
        "ldr lr, [sp, #32]\n\t" /* relu */
        "cmp lr, #0\n\t"
        "bne 6f\n\t" FW_MLP_DSP_REQ64_BLOCK(
            "ssat", "16", "7") "b 7f\n\t"
                               "6:\n\t" FW_MLP_DSP_REQ64_BLOCK(
                                   "usat", "15",
                                   "8") "7:\n\t"
                                        "str r1, [sp, #12]\n\t"
                                        "str r0, [sp, #16]\n\t"
                                        "ldr r0, [sp, #28]\n\t" /* n_blocks */
                                        "subs r0, r0, #1\n\t"
                                        "str r0, [sp, #28]\n\t"
                                        "bne 5b\n\t"
                                        "add sp, sp, #40\n\t"
                                        "pop {r4-r11, pc}\n\t" FW_MLP_DSP_REQ64_SLOW_BLOCK("7")
                                            FW_MLP_DSP_REQ64_SLOW_BLOCK("8"));
}

/**
 * Work of the routines that copy x to the stack (fw_mlp_dsp_blocks8_p32_*: an even number of
 * full blocks of an int32-proven layer, two per pass; fw_mlp_dsp_blocks4_64_p32_*: all full
 * blocks of an int64 layer): layers of exactly 32 pairs (64 inputs: the actor's hidden layer).
 * Field order = the order FW_MLP_DSP_P32_ENTRY loads them in.
 */
typedef struct {
    const int16_t *w;     /* the first block; the next block follows its 32 pairs (512 bytes) */
    const int32_t *b;     /* bias of its first row, int32 [one per row] */
    const uint8_t *shift; /* its requantization shift, [one per row], 0..62 */
    int16_t *y;           /* out: its output, int16 [one per row] */
    const int16_t *x;     /* the 32 activation pairs */
    int16_t *y_end;       /* y + the number of rows */
} fw_mlp_dsp_job_p32_t;

/* Entry of the routines on fw_mlp_dsp_job_p32_t (AAPCS: job in r0): r4-r11 and lr saved, w in
 * r1, a 144-byte frame with b, shift, y, y_end at sp+0 .. sp+12 and the 32 x pairs copied to
 * sp+16 .. sp+140, 8 per pass (LDR: x may be unaligned). */
#define FW_MLP_DSP_P32_ENTRY                                                                       \
    "push {r4-r11, lr}\n\t"                                                                        \
    "ldm r0, {r1-r6}\n\t" /* w, b, shift, y, x, y_end */                                           \
    "sub sp, sp, #144\n\t"                                                                         \
    "stm sp, {r2, r3, r4, r6}\n\t"                                                                 \
    "add r0, sp, #16\n\t"                                                                          \
    "mov r2, #4\n\t"                                                                               \
    "6:\n\t"                                                                                       \
    "ldr r4, [r5], #4\n\t"                                                                         \
    "ldr r6, [r5], #4\n\t"                                                                         \
    "ldr r7, [r5], #4\n\t"                                                                         \
    "ldr r8, [r5], #4\n\t"                                                                         \
    "ldr r9, [r5], #4\n\t"                                                                         \
    "ldr r10, [r5], #4\n\t"                                                                        \
    "ldr r11, [r5], #4\n\t"                                                                        \
    "ldr r12, [r5], #4\n\t"                                                                        \
    "stm r0!, {r4, r6-r12}\n\t"                                                                    \
    "subs r2, r2, #1\n\t"                                                                          \
    "bne 6b\n\t"

/* Pair k of fw_mlp_dsp_blocks8_p32: x pair k from its stack copy (sp + 16 + 4 k) into r3, then
 * two runs of four pipelined loads, each followed by its four SMLAD: the second block's pairs
 * (r1 + 512 ..: a block of 32 pairs is 512 bytes) into r8-r11, the first block's into r4-r7;
 * the last load moves r1 to the next pair. 19 cycles per 16 MACs: the x load is shared by
 * eight rows. */
#define FW_MLP_DSP_STEP8ROWS(k)                                                                    \
    "ldr.w r3, [sp, #16+" #k "*4]\n\t"                                                             \
    "ldr.w r0, [r1, #512]\n\t"                                                                     \
    "ldr.w r2, [r1, #516]\n\t"                                                                     \
    "ldr.w r12, [r1, #520]\n\t"                                                                    \
    "ldr.w lr, [r1, #524]\n\t"                                                                     \
    "smlad r8, r0, r3, r8\n\t"                                                                     \
    "smlad r9, r2, r3, r9\n\t"                                                                     \
    "smlad r10, r12, r3, r10\n\t"                                                                  \
    "smlad r11, lr, r3, r11\n\t"                                                                   \
    "ldr.w r0, [r1, #4]\n\t"                                                                       \
    "ldr.w r2, [r1, #8]\n\t"                                                                       \
    "ldr.w r12, [r1, #12]\n\t"                                                                     \
    "ldr.w lr, [r1], #16\n\t"                                                                      \
    "smlad r4, lr, r3, r4\n\t"                                                                     \
    "smlad r5, r0, r3, r5\n\t"                                                                     \
    "smlad r6, r2, r3, r6\n\t"                                                                     \
    "smlad r7, r12, r3, r7\n\t"
#define FW_MLP_DSP_STEPS8ROWS(a, b, c, d)                                                          \
    FW_MLP_DSP_STEP8ROWS(a)                                                                        \
    FW_MLP_DSP_STEP8ROWS(b) FW_MLP_DSP_STEP8ROWS(c) FW_MLP_DSP_STEP8ROWS(d)

/*
 * fw_mlp_dsp_blocks8_p32 with the saturation op/bits: for each two blocks, rows r..r+7,
 * acc = b[r+i] + sum over the 32 pairs k of SMLAD(row r+i pair k, x pair k), y[r+i] =
 * sat(acc >> shift[r+i]); exact as in fw_mlp_dsp_blocks4_32 (int32 proof, the rounding term in
 * the bias, ASR by a register). With eight accumulators (r4-r11), the weight pointer r1 and
 * four data registers all fourteen are taken, so x is copied once to the stack (addressed from
 * sp) and b, shift, y and the end of y live in the frame sp+0 .. sp+12. AAPCS: job in r0.
 */
#define FW_MLP_DSP_BLOCKS8_P32(op, bits)                                                           \
    FW_MLP_DSP_P32_ENTRY                                                                           \
    "5:\n\t"                                                                                       \
    "ldr r0, [sp, #0]\n\t"                                                                         \
    "ldr r4, [r0], #4\n\t"                                                                         \
    "ldr r5, [r0], #4\n\t"                                                                         \
    "ldr r6, [r0], #4\n\t"                                                                         \
    "ldr r7, [r0], #4\n\t"                                                                         \
    "ldr r8, [r0], #4\n\t"                                                                         \
    "ldr r9, [r0], #4\n\t"                                                                         \
    "ldr r10, [r0], #4\n\t"                                                                        \
    "ldr r11, [r0], #4\n\t"                                                                        \
    "str r0, [sp, #0]\n\t" FW_MLP_DSP_STEPS8ROWS(0, 1, 2, 3) FW_MLP_DSP_STEPS8ROWS(4, 5, 6, 7)     \
        FW_MLP_DSP_STEPS8ROWS(8, 9, 10, 11) FW_MLP_DSP_STEPS8ROWS(12, 13, 14, 15)                  \
            FW_MLP_DSP_STEPS8ROWS(16, 17, 18, 19) FW_MLP_DSP_STEPS8ROWS(20, 21, 22, 23)            \
                FW_MLP_DSP_STEPS8ROWS(24, 25, 26, 27) FW_MLP_DSP_STEPS8ROWS(                       \
                    28, 29, 30,                                                                    \
                    31) "add r1, r1, #512\n\t" /* past the second block */                         \
                        "ldr lr, [sp, #4]\n\t"                                                     \
                        "ldrb r0, [lr, #0]\n\t"                                                    \
                        "ldrb r2, [lr, #1]\n\t"                                                    \
                        "ldrb r3, [lr, #2]\n\t"                                                    \
                        "ldrb r12, [lr, #3]\n\t"                                                   \
                        "asr r4, r4, r0\n\t"                                                       \
                        "asr r5, r5, r2\n\t"                                                       \
                        "asr r6, r6, r3\n\t"                                                       \
                        "asr r7, r7, r12\n\t"                                                      \
                        "ldrb r0, [lr, #4]\n\t"                                                    \
                        "ldrb r2, [lr, #5]\n\t"                                                    \
                        "ldrb r3, [lr, #6]\n\t"                                                    \
                        "ldrb r12, [lr, #7]\n\t"                                                   \
                        "asr r8, r8, r0\n\t"                                                       \
                        "asr r9, r9, r2\n\t"                                                       \
                        "asr r10, r10, r3\n\t"                                                     \
                        "asr r11, r11, r12\n\t"                                                    \
                        "add lr, lr, #8\n\t"                                                       \
                        "str lr, [sp, #4]\n\t" FW_MLP_DSP_SAT(op, bits, "r4")                      \
                            FW_MLP_DSP_SAT(op, bits, "r5") FW_MLP_DSP_SAT(op, bits, "r6")          \
                                FW_MLP_DSP_SAT(op, bits, "r7") FW_MLP_DSP_SAT(op, bits, "r8")      \
                                    FW_MLP_DSP_SAT(op, bits, "r9") FW_MLP_DSP_SAT(op, bits, "r10") \
                                        FW_MLP_DSP_SAT(op, bits, "r11") "ldr lr, [sp, #8]\n\t"     \
                                                                        "strh r4, [lr], #2\n\t"    \
                                                                        "strh r5, [lr], #2\n\t"    \
                                                                        "strh r6, [lr], #2\n\t"    \
                                                                        "strh r7, [lr], #2\n\t"    \
                                                                        "strh r8, [lr], #2\n\t"    \
                                                                        "strh r9, [lr], #2\n\t"    \
                                                                        "strh r10, [lr], #2\n\t"   \
                                                                        "strh r11, [lr], #2\n\t"   \
                                                                        "str lr, [sp, #8]\n\t"     \
                                                                        "ldr r0, [sp, #12]\n\t"    \
                                                                        "cmp lr, r0\n\t"           \
                                                                        "bne 5b\n\t"               \
                                                                        "add sp, sp, #144\n\t"     \
                                                                        "pop {r4-r11, pc}\n\t"

/** fw_mlp_dsp_blocks8_p32 of a hidden layer: ReLU (USAT #15 = max(sat16(v), 0)). */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks8_p32_relu(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job_p32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS8_P32("usat", "15"));
}

/** fw_mlp_dsp_blocks8_p32 of an output layer: SSAT #16. */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks8_p32_lin(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job_p32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS8_P32("ssat", "16"));
}

/* Pair k of fw_mlp_dsp_blocks4_64_p32: x pair k from its stack copy (sp + 16 + 4 k) into r3
 * and the four rows' pairs (r1 + 16 k + 4 i) into lr, r0, r2, r12 in one run of five pipelined
 * loads, then four SMLALD into the 64-bit accumulators r4:r5 .. r10:r11 (low word first):
 * 10 cycles per 8 MACs. */
#define FW_MLP_DSP_STEP64X(k)                                                                      \
    "ldr.w r3, [sp, #16+" #k "*4]\n\t"                                                             \
    "ldr.w lr, [r1, #" #k "*16]\n\t"                                                               \
    "ldr.w r0, [r1, #" #k "*16+4]\n\t"                                                             \
    "ldr.w r2, [r1, #" #k "*16+8]\n\t"                                                             \
    "ldr.w r12, [r1, #" #k "*16+12]\n\t"                                                           \
    "smlald r4, r5, lr, r3\n\t"                                                                    \
    "smlald r6, r7, r0, r3\n\t"                                                                    \
    "smlald r8, r9, r2, r3\n\t"                                                                    \
    "smlald r10, r11, r12, r3\n\t"
#define FW_MLP_DSP_STEPS64X(a, b, c, d)                                                            \
    FW_MLP_DSP_STEP64X(a)                                                                          \
    FW_MLP_DSP_STEP64X(b) FW_MLP_DSP_STEP64X(c) FW_MLP_DSP_STEP64X(d)

/*
 * fw_mlp_dsp_blocks4_64_p32 with the saturation op/bits: for each block of rows r..r+3,
 * acc = b[r+i] + sum over the 32 pairs k of SMLALD(row r+i pair k, x pair k) in int64 (exact:
 * 64 products of int16 and an int32 bias are far inside int64), y[r+i] = sat(acc >> shift[r+i])
 * (the bias holds the rounding term, fw_mlp.h). The four int64 accumulators take r4-r11, the
 * weight pointer r1 and five data registers the rest, so x is copied once to the stack
 * (addressed from sp) and b, shift, y and the end of y live in the frame sp+0 .. sp+12; the 32
 * pairs are fully unrolled (weights by immediate offsets, r1 += 512 per block). AAPCS: job in
 * r0.
 */
#define FW_MLP_DSP_BLOCKS4_64_P32(op, bits)                                                        \
    FW_MLP_DSP_P32_ENTRY                                                                           \
    "ldr r0, [sp, #0]\n\t" /* b (in r0 at 5) */                                                    \
    "5:\n\t"               /* a block: the accumulators = the bias, sign-extended */               \
    "ldr r4, [r0], #4\n\t"                                                                         \
    "ldr r6, [r0], #4\n\t"                                                                         \
    "ldr r8, [r0], #4\n\t"                                                                         \
    "ldr r10, [r0], #4\n\t"                                                                        \
    "str r0, [sp, #0]\n\t"                                                                         \
    "asr r5, r4, #31\n\t"                                                                          \
    "asr r7, r6, #31\n\t"                                                                          \
    "asr r9, r8, #31\n\t"                                                                          \
    "asr r11, r10, #31\n\t" FW_MLP_DSP_STEPS64X(0, 1, 2, 3) FW_MLP_DSP_STEPS64X(4, 5, 6, 7)        \
        FW_MLP_DSP_STEPS64X(8, 9, 10, 11) FW_MLP_DSP_STEPS64X(12, 13, 14, 15) FW_MLP_DSP_STEPS64X( \
            16, 17, 18, 19) FW_MLP_DSP_STEPS64X(20, 21, 22, 23)                                    \
            FW_MLP_DSP_STEPS64X(24, 25, 26, 27) FW_MLP_DSP_STEPS64X(                               \
                28, 29, 30,                                                                        \
                31) "add r1, r1, #512\n\t" /* the next block */                                    \
                    "ldr lr, [sp, #4]\n\t"                                                         \
                    "ldrb r0, [lr, #0]\n\t"                                                        \
                    "ldrb r2, [lr, #1]\n\t"                                                        \
                    "ldrb r3, [lr, #2]\n\t"                                                        \
                    "ldrb r12, [lr, #3]\n\t"                                                       \
                    "add lr, lr, #4\n\t"                                                           \
                    "str lr, [sp, #4]\n\t" FW_MLP_DSP_REQ64(                                       \
                        "r4", "r5", "r0", op, bits, "10",                                          \
                        "20") FW_MLP_DSP_REQ64("r6", "r7", "r2", op, bits, "11", "21")             \
                        FW_MLP_DSP_REQ64("r8", "r9", "r3", op, bits, "12", "22") FW_MLP_DSP_REQ64( \
                            "r10", "r11", "r12", op, bits, "13",                                   \
                            "23") "ldr lr, [sp, #8]\n\t"                                           \
                                  "strh r4, [lr], #2\n\t"                                          \
                                  "strh r6, [lr], #2\n\t"                                          \
                                  "strh r8, [lr], #2\n\t"                                          \
                                  "strh r10, [lr], #2\n\t"                                         \
                                  "str lr, [sp, #8]\n\t"                                           \
                                  "ldr r2, [sp, #12]\n\t"                                          \
                                  "ldr r0, [sp, #0]\n\t" /* b of the next block */                 \
                                  "cmp lr, r2\n\t"                                                 \
                                  "bne 5b\n\t"                                                     \
                                  "add sp, sp, #144\n\t"                                           \
                                  "pop {r4-r11, pc}\n\t" FW_MLP_DSP_REQ64_SLOW(                    \
                                      "r4", "r5", "r0", "10",                                      \
                                      "20") FW_MLP_DSP_REQ64_SLOW("r6", "r7", "r2", "11", "21")    \
                                      FW_MLP_DSP_REQ64_SLOW("r8", "r9", "r3", "12", "22")          \
                                          FW_MLP_DSP_REQ64_SLOW("r10", "r11", "r12", "13", "23")

/** fw_mlp_dsp_blocks4_64_p32 of a hidden layer: ReLU (USAT #15 = max(sat16(v), 0)). */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_64_p32_relu(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job_p32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS4_64_P32("usat", "15"));
}

/** fw_mlp_dsp_blocks4_64_p32 of an output layer: SSAT #16. */
__attribute__((naked, noipa)) static void
fw_mlp_dsp_blocks4_64_p32_lin(FW_MLP_DSP_ASM_ARG const fw_mlp_dsp_job_p32_t *job)
{
    __asm__ volatile(FW_MLP_DSP_BLOCKS4_64_P32("ssat", "16"));
}

/** Work of fw_mlp_dsp_rows3_32: every full block of an int32-proven layer with three pairs. */
typedef struct {
    const int16_t *x;     /* the three activation pairs */
    const int16_t *w;     /* the first block: 12 words, pair k of row i at word 4 k + i */
    const int32_t *b;     /* int32 [4 n_blocks] */
    const uint8_t *shift; /* [4 n_blocks], 0..62 */
    int16_t *y;           /* out: int16 [4 n_blocks] */
    uint32_t n_blocks;    /* >= 1 */
    uint32_t relu;        /* 1: ReLU (USAT #15), 0: SSAT #16 */
} fw_mlp_dsp_job3_t;

/* Row i of a block of fw_mlp_dsp_rows3_32 (its words at r2 + 4 i, + 16, + 32): bias, the
 * three pairs and the shift n in one run of loads, three SMLAD, then sat(acc >> n) as in
 * fw_mlp_dsp_blocks4_32; output at [r0], r0 += 2. */
#define FW_MLP_DSP_ROW3(i, sat)                                                                    \
    "ldr r7, [r1], #4\n\t"                                                                         \
    "ldr r8, [r2, #" #i "*4]\n\t"                                                                  \
    "ldr r9, [r2, #16+" #i "*4]\n\t"                                                               \
    "ldr r10, [r2, #32+" #i "*4]\n\t"                                                              \
    "ldrb r11, [r3], #1\n\t"                                                                       \
    "smlad r7, r8, r4, r7\n\t"                                                                     \
    "smlad r7, r9, r5, r7\n\t"                                                                     \
    "smlad r7, r10, r6, r7\n\t"                                                                    \
    "asr r7, r7, r11\n\t" sat "strh r7, [r0], #2\n\t"

/* A block of four rows of fw_mlp_dsp_rows3_32, then r2 to the next block. */
#define FW_MLP_DSP_BLOCK3(sat)                                                                     \
    FW_MLP_DSP_ROW3(0, sat)                                                                        \
    FW_MLP_DSP_ROW3(1, sat)                                                                        \
    FW_MLP_DSP_ROW3(2, sat) FW_MLP_DSP_ROW3(3, sat) "add r2, r2, #48\n\t"

/**
 * y[r] = sat16((b[r] + sum_k SMLAD(row r pair k, x pair k)) >> shift[r]), ReLU if relu, for
 * the rows of all full blocks of a layer with three pairs (the actor's layer 1: 5 or 6
 * observations): the x pairs stay in r4-r6 and each row is one pass. AAPCS: job in r0.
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
        "add lr, r12, lr, lsl #3\n\t" /* end of y: 8 bytes per block */
        "cmp r11, #0\n\t"
        "bne 2f\n\t"
        "1:\n\t" FW_MLP_DSP_BLOCK3(
            "ssat r7, #16, r7\n\t") "cmp r0, lr\n\t"
                                    "bne 1b\n\t"
                                    "pop {r4-r11, pc}\n\t"
                                    "2:\n\t" FW_MLP_DSP_BLOCK3(
                                        "usat r7, #15, r7\n\t") "cmp r0, lr\n\t"
                                                                "bne 2b\n\t"
                                                                "pop {r4-r11, pc}\n\t");
}

/**
 * int64 accumulator -> int16 output: sat16(acc >> n), ReLU if relu (0 <= n <= 62; the bias
 * holds the rounding term). sat16 of sat32 is sat16, so the shifted value may be saturated to
 * int32 first: the rest is 32-bit.
 */
static inline int16_t fw_mlp_dsp_out64(int64_t acc, uint32_t n, uint8_t relu)
{
    int32_t v = fw_sat32(acc >> n);
    return (int16_t)((relu != 0u) ? __builtin_arm_usat(v, 15) : __builtin_arm_ssat(v, 16));
}

/* Four pairs of fw_mlp_dsp_dot1: x pairs into r4-r7, weight pairs into r8-r11 (one run of
 * eight pipelined loads), four SMLALD into the 64-bit accumulator r3 (low), r12 (high). */
#define FW_MLP_DSP_DOT4                                                                            \
    "ldr r4, [r0], #4\n\t"                                                                         \
    "ldr r5, [r0], #4\n\t"                                                                         \
    "ldr r6, [r0], #4\n\t"                                                                         \
    "ldr r7, [r0], #4\n\t"                                                                         \
    "ldr r8, [r1], #4\n\t"                                                                         \
    "ldr r9, [r1], #4\n\t"                                                                         \
    "ldr r10, [r1], #4\n\t"                                                                        \
    "ldr r11, [r1], #4\n\t"                                                                        \
    "smlald r3, r12, r4, r8\n\t"                                                                   \
    "smlald r3, r12, r5, r9\n\t"                                                                   \
    "smlald r3, r12, r6, r10\n\t"                                                                  \
    "smlald r3, r12, r7, r11\n\t"

/**
 * b + sum over k < pairs of SMLALD(w pair k, x pair k) in int64 (exact for either accumulator
 * width): one row whose pairs are contiguous (a last block of one row: fw_mlp.h). Eight pairs
 * per loop iteration, then the rest one by one. AAPCS: x r0, w r1, pairs r2 (>= 1), b r3;
 * the int64 result in r0 (low), r1 (high).
 */
__attribute__((naked, noipa)) static int64_t fw_mlp_dsp_dot1(FW_MLP_DSP_ASM_ARG const int16_t *x,
                                                             FW_MLP_DSP_ASM_ARG const int16_t *w,
                                                             FW_MLP_DSP_ASM_ARG uint32_t pairs,
                                                             FW_MLP_DSP_ASM_ARG int32_t b)
{
    __asm__ volatile("push {r4-r11, lr}\n\t"
                     "asr r12, r3, #31\n\t"       /* acc = b, sign-extended */
                     "add lr, r0, r2, lsl #2\n\t" /* end of x */
                     "bic r2, r2, #7\n\t"         /* pairs in the groups of eight */
                     "add r2, r0, r2, lsl #2\n\t" /* end of the groups in x */
                     "cmp r0, r2\n\t"
                     "beq 2f\n\t"
                     "1:\n\t" FW_MLP_DSP_DOT4 FW_MLP_DSP_DOT4 "cmp r0, r2\n\t"
                     "bne 1b\n\t"
                     "2:\n\t"
                     "cmp r0, lr\n\t"
                     "beq 4f\n\t"
                     "3:\n\t"
                     "ldr r4, [r0], #4\n\t"
                     "ldr r8, [r1], #4\n\t"
                     "smlald r3, r12, r4, r8\n\t"
                     "cmp r0, lr\n\t"
                     "bne 3b\n\t"
                     "4:\n\t"
                     "mov r0, r3\n\t"
                     "mov r1, r12\n\t"
                     "pop {r4-r11, pc}\n\t");
}

/** Row r of a last block of 2 or 3 rows alone with SMLALD (exact for either accumulator width):
 * its pairs are `rows` words apart. */
static void fw_mlp_dsp_row1(const fw_mlp_layer_t *L, uint32_t r, uint32_t pairs, const int16_t *x,
                            int16_t *y)
{
    const int16_t *w = L->w + fw_mlp_w_index(L, r, 0u);
    uint32_t step = fw_mlp_w_index(L, r, 2u) - fw_mlp_w_index(L, r, 0u);
    int64_t a0 = L->b[r];
    for (uint32_t k = 0; k < 2u * pairs; k += 2u) {
        a0 = __smlald(fw_mlp_dsp_pair(w), fw_mlp_dsp_pair(x + k), a0);
        w += step;
    }
    y[r] = fw_mlp_dsp_out64(a0, L->shift[r], L->relu);
}

void fw_mlp_dsp_layer(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y)
{
    uint32_t n_out = L->n_out;
    uint32_t pairs = (uint32_t)L->stride / 2u;
    uint32_t n_blocks = n_out / FW_MLP_BLOCK_ROWS;
    uint32_t r = n_blocks * FW_MLP_BLOCK_ROWS;
    if (n_blocks == 0u) {
        /* the last block only */
    } else if ((L->acc64 == 0u) && (pairs == 3u)) {
        fw_mlp_dsp_job3_t job = {x, L->w, L->b, L->shift, y, n_blocks, L->relu};
        fw_mlp_dsp_rows3_32(&job);
    } else if (L->acc64 == 0u) {
        /* pairs of blocks of a 64-input layer two at a time, then any block left one by one */
        uint32_t done = ((pairs == FW_MLP_DSP_CHUNK) ? n_blocks & ~1u : 0u) * FW_MLP_BLOCK_ROWS;
        if (done != 0u) {
            fw_mlp_dsp_job_p32_t job8 = {L->w, L->b, L->shift, y, x, y + done};
            if (L->relu != 0u) {
                fw_mlp_dsp_blocks8_p32_relu(&job8);
            } else {
                fw_mlp_dsp_blocks8_p32_lin(&job8);
            }
        }
        if (done < r) {
            uint32_t first = pairs - FW_MLP_DSP_CHUNK * ((pairs - 1u) / FW_MLP_DSP_CHUNK);
            fw_mlp_dsp_job32_t job = {L->w + done * L->stride,
                                      L->b + done,
                                      L->shift + done,
                                      y + done,
                                      (uintptr_t)x - 4u * (FW_MLP_DSP_CHUNK - first),
                                      FW_MLP_DSP_STEP_BYTES * (FW_MLP_DSP_CHUNK - first),
                                      (uintptr_t)x + 4u * (pairs - FW_MLP_DSP_CHUNK),
                                      y + r};
            if (L->relu != 0u) {
                fw_mlp_dsp_blocks4_32_relu(&job);
            } else {
                fw_mlp_dsp_blocks4_32_lin(&job);
            }
        }
    } else if (pairs == FW_MLP_DSP_CHUNK) {
        fw_mlp_dsp_job_p32_t job = {L->w, L->b, L->shift, y, x, y + r};
        if (L->relu != 0u) {
            fw_mlp_dsp_blocks4_64_p32_relu(&job);
        } else {
            fw_mlp_dsp_blocks4_64_p32_lin(&job);
        }
    } else {
        fw_mlp_dsp_job4_t job = {
            x, L->w, L->b, L->shift, y, 4u * (pairs & ~7u), 4u * (pairs & 7u), n_blocks, L->relu};
        fw_mlp_dsp_blocks4_64(&job);
    }
    if (n_out - r == 1u) {
        int64_t acc = fw_mlp_dsp_dot1(x, L->w + r * L->stride, pairs, L->b[r]);
        y[r] = fw_mlp_dsp_out64(acc, L->shift[r], L->relu);
    } else {
        for (; r < n_out; r++) {
            fw_mlp_dsp_row1(L, r, pairs, x, y);
        }
    }
    if ((n_out & 1u) != 0u) {
        y[n_out] = 0;
    }
}

#else
/* Without the DSP extension this file is empty; ISO C wants a declaration in it. */
typedef int fw_mlp_dsp_unused_t;
#endif
