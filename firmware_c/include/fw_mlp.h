/*
 * fw_mlp.h - fixed-point MLP runtime of the embedded actor; Python twin: sim/fw_ref/mlp.py
 * (fw_mlp_<verb> here is mlp.<verb> there; the Python is the specification, bit for bit).
 *
 * Number formats (the generated <prefix>_weights.h states the Q of every layer):
 *   input      int16, entry j in LSBs of the firmware's observation format (Q0 here: the
 *              normalization and the LSBs are folded into layer 1), clamped to [in_lo, in_hi].
 *   weights    int16, row r of a layer in Q(fw_r); bias int32 in the accumulator format
 *              Q(fw_r + fa), fa the Q of the layer input, with the rounding term of the
 *              requantization folded in: b[r] = bias + 2^(shift[r]-1) (0 for shift 0).
 *   activation int16 Q(fa) per layer: y = sat16(acc >> shift[r]) (= the project's
 *              rshift_round of bias + sum, the rounding being in b), ReLU on hidden layers;
 *              the last layer's output is the tanh input (Q12 by default).
 *   tanh       table of Q15 values with linear interpolation over |z|, odd symmetric.
 *   output     int32 dV_h in LSBs of the V_h format: rshift_round(y_Q15 * out_mul, out_shift),
 *              clamped to +-out_max.
 * Overflow: a layer with acc64 == 0 accumulates in int32 because the exporter proved
 * |b| + sum |w| max|x| < 2^31 (b with its rounding term) over the declared input box (the clamp
 * guarantees the box); otherwise int64. Both are exact, so the result does not depend on the width.
 *
 * Weight layout: rows in blocks of FW_MLP_BLOCK_ROWS (4; the last block holds the n_out % 4
 * rest), each row of stride int16 words (n_in rounded up to even, the pad column zero); inside
 * a block of R rows the rows are interleaved by int16 pairs: pair k of row i of the block is at
 * int16 offset r0 * stride + 2 (k R + i) from the block's first row r0 (fw_mlp_w_index). So one
 * run of loads feeds R accumulators with consecutive words, as CMSIS-NN's reordered q15 weights
 * do (export/codegen.py interleave_rows writes it). Weight arrays are 4-byte aligned
 * (FW_MLP_ALIGN4) and activation buffers are even-length with a zero pad, so a packed kernel
 * reads weight and activation pairs as one 32-bit word each (SMLAD / SMLALD on Cortex-M4). The
 * caller's scratch buffer should be 4-byte aligned too (declare it with FW_MLP_ALIGN4).
 */
#ifndef FW_MLP_H
#define FW_MLP_H

#include <stdint.h>

#include "fw_types.h"

#if defined(__GNUC__)
#define FW_MLP_ALIGN4 __attribute__((aligned(4)))
#else
#define FW_MLP_ALIGN4
#endif

/** Rows per interleaved weight block (the layout above; export/codegen.py BLOCK_ROWS). */
#define FW_MLP_BLOCK_ROWS 4u

/** int16 words of scratch fw_mlp_step needs for a widest layer width w (inputs included). */
#define FW_MLP_SCRATCH_LEN(w) (2 * ((w) + ((w)&1)))

/* cffi-begin */
/** One dense layer. */
typedef struct {
    uint16_t n_in;       /* inputs */
    uint16_t n_out;      /* outputs (rows) */
    uint16_t stride;     /* row length in int16 words: n_in rounded up to even */
    uint_least8_t acc64; /* 1: accumulate in int64; 0: int32 proven sufficient */
    uint_least8_t relu;  /* 1: ReLU after requantization (hidden layers) */
    const int16_t *w;    /* n_out rows of stride, block-interleaved (above), Q(fw_r) per row */
    const int32_t *b;    /* [n_out], Q(fw_r + fa), rounding term included */
    const uint_least8_t *shift; /* [n_out], accumulator Q(fw_r + fa) -> output Q(fo) */
} fw_mlp_layer_t;

/** A quantized MLP: layers, input clamp, tanh table, output scaling. */
typedef struct {
    uint16_t n_layers;
    uint16_t n_in;                /* observation entries */
    uint16_t n_out;               /* outputs (1 for the actor) */
    uint16_t widest;              /* max width over the input and every layer */
    const fw_mlp_layer_t *layers; /* [n_layers] */
    const int16_t *in_lo;         /* [n_in] declared input range, input LSBs */
    const int16_t *in_hi;         /* [n_in] */
    const int16_t *tanh_table;    /* [tanh_len] Q15 */
    uint16_t tanh_len;            /* (32767 >> tanh_frac_bits) + 2 */
    uint_least8_t tanh_frac_bits; /* bits of |z| below one table step */
    uint_least8_t out_shift;      /* 1..62 */
    int32_t out_mul;              /* output multiplier, see the header comment */
    int32_t out_max;              /* |output| clamp, output LSBs */
} fw_mlp_model_t;

/* cffi-end */

/* Block start r0 = r - r % FW_MLP_BLOCK_ROWS, R = rows of that block, i = r - r0. */
static inline uint32_t fw_mlp_w_index(const fw_mlp_layer_t *L, uint32_t r, uint32_t j)
{
    uint32_t r0 = r - r % FW_MLP_BLOCK_ROWS;
    uint32_t rows = (uint32_t)L->n_out - r0;
    if (rows > FW_MLP_BLOCK_ROWS) {
        rows = FW_MLP_BLOCK_ROWS;
    }
    return r0 * L->stride + 2u * ((j >> 1) * rows + (r - r0)) + (j & 1u);
}

/* cffi-begin */
/** Offset in L->w of weight (r, j) in the block-interleaved layout (header comment). */
uint32_t fw_mlp_w_index(const fw_mlp_layer_t *L, uint32_t r, uint32_t j);

/**
 * Check a model and a scratch length once, before the first fw_mlp_step: FW_OK, or the first
 * failing check as FW_ERR_MLP_NULL / _SHAPE / _SHIFT / _RANGE / _TANH / _SCRATCH (fw_types.h;
 * the checks and their order are those of the Python twin mlp.validate).
 */
fw_status_t fw_mlp_validate(const fw_mlp_model_t *m, uint32_t scratch_len);

/**
 * Run the MLP: in int16 [n_in] -> out int32 [n_out] (dV_h in V_h LSBs).
 * scratch: caller-owned int16 [FW_MLP_SCRATCH_LEN(widest)]; the model must have passed
 * fw_mlp_validate. No error branches, no heap, no globals.
 */
void fw_mlp_step(const fw_mlp_model_t *m, const int16_t *in, int16_t *scratch, int32_t *out);
/* cffi-end */

#endif /* FW_MLP_H */
