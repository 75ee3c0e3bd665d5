/*
 * fw_mlp.c - fixed-point MLP runtime; the specification is sim/fw_ref/mlp.py (same names
 * without fw_). Formats and the weight layout are described in fw_mlp.h.
 */
#include "fw_mlp.h"

#include "fw_qmath.h"

/** buf[j] = in[j] clamped to [in_lo[j], in_hi[j]]; buf zero-padded to an even length. */
static void fw_mlp_clamp_input(const int16_t *in_lo, const int16_t *in_hi, uint16_t n,
                               const int16_t *in, int16_t *buf)
{
    for (uint16_t j = 0; j < n; j++) {
        int16_t v = in[j];
        if (v < in_lo[j]) {
            v = in_lo[j];
        }
        if (v > in_hi[j]) {
            v = in_hi[j];
        }
        buf[j] = v;
    }
    if ((n & 1u) != 0u) {
        buf[n] = 0;
    }
}

#if defined(FW_MLP_DSP) && defined(__ARM_FEATURE_DSP)
#include "fw_mlp_dsp.h"
#define fw_mlp_layer fw_mlp_dsp_layer /* src/fw_mlp_dsp.c: SMLAD/SMLALD kernel */
#else
/**
 * b + sum_j w[j] x[j] over a row whose pair k starts at w + k step (int16 words); acc64 == 0:
 * int32 accumulation, overflow excluded by the exporter's interval proof. Inlined with a
 * constant step for the rows of full blocks.
 */
static inline int64_t fw_mlp_row(const int16_t *w, uint32_t step, const int16_t *x, uint16_t stride,
                                 int32_t b, uint_least8_t acc64)
{
    if (acc64 != 0u) {
        int64_t a = b;
        for (uint16_t j = 0; j < stride; j += 2u) {
            a += (int32_t)w[0] * (int32_t)x[j];
            a += (int32_t)w[1] * (int32_t)x[j + 1u];
            w += step;
        }
        return a;
    }
    int32_t a = b;
    for (uint16_t j = 0; j < stride; j += 2u) {
        a += (int32_t)w[0] * (int32_t)x[j];
        a += (int32_t)w[1] * (int32_t)x[j + 1u];
        w += step;
    }
    return a;
}

/**
 * One dense layer: y[r] = sat16((b[r] + sum_j w[r][j] x[j]) >> shift[r]), ReLU if L->relu
 * (b[r] carries the rounding term 2^(shift-1), fw_mlp.h: the shift rounds half up). x: int16
 * [stride] (pad zero); y: int16 [n_out rounded up to even], pad set to 0. w[r][j] is
 * L->w[fw_mlp_w_index(L, r, j)]: row r's pairs are 2 R words apart in its block.
 */
static void fw_mlp_layer(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y)
{
    uint16_t full = (uint16_t)(L->n_out - L->n_out % FW_MLP_BLOCK_ROWS);
    for (uint16_t r = 0; r < L->n_out; r++) {
        const int16_t *w = L->w + fw_mlp_w_index(L, r, 0u);
        int64_t acc;
        if (r < full) {
            acc = fw_mlp_row(w, 2u * FW_MLP_BLOCK_ROWS, x, L->stride, L->b[r], L->acc64);
        } else {
            acc = fw_mlp_row(w, 2u * (uint32_t)(L->n_out - full), x, L->stride, L->b[r], L->acc64);
        }
        int16_t v = fw_sat16(acc >> L->shift[r]);
        if ((L->relu != 0u) && (v < 0)) {
            v = 0;
        }
        y[r] = v;
    }
    if ((L->n_out & 1u) != 0u) {
        y[L->n_out] = 0;
    }
}
#endif

/**
 * tanh by table + linear interpolation: z Q(tanh input) -> Q15, odd symmetric. The
 * interpolation term is int32 exact: |t1 - t0| <= 65535 and f < 2^frac_bits <= 2^15, so
 * |(t1 - t0) f| + 2^(frac_bits - 1) < 2^31 (frac_bits 1..15 by fw_mlp_validate).
 */
static int32_t fw_mlp_tanh(const int16_t *table, uint_least8_t frac_bits, int16_t z)
{
    int32_t a = (z < 0) ? -(int32_t)z : (int32_t)z;
    if (a > 32767) {
        a = 32767;
    }
    int32_t i = a >> frac_bits;
    int32_t f = a & ((INT32_C(1) << frac_bits) - 1);
    int32_t t0 = table[i];
    int32_t t1 = table[i + 1];
    int32_t y = t0 + (((t1 - t0) * f + (INT32_C(1) << (frac_bits - 1u))) >> frac_bits);
    return (z < 0) ? -y : y;
}

/** Q15 tanh value -> dV_h in output LSBs: rshift_round(y * out_mul, out_shift), +-out_max. */
static int32_t fw_mlp_scale_output(int32_t out_mul, uint_least8_t out_shift, int32_t out_max,
                                   int32_t y)
{
    int32_t v = fw_sat32(fw_rshift_round((int64_t)y * out_mul, (int32_t)out_shift));
    if (v > out_max) {
        return out_max;
    }
    if (v < -out_max) {
        return -out_max;
    }
    return v;
}

fw_status_t fw_mlp_validate(const fw_mlp_model_t *m, uint32_t scratch_len)
{
    if ((m == 0) || (m->layers == 0) || (m->in_lo == 0) || (m->in_hi == 0) ||
        (m->tanh_table == 0)) {
        return FW_ERR_MLP_NULL;
    }
    if ((m->n_layers == 0u) || (m->n_in == 0u) || (m->widest < m->n_in)) {
        return FW_ERR_MLP_SHAPE;
    }
    uint16_t n_prev = m->n_in;
    for (uint16_t l = 0; l < m->n_layers; l++) {
        const fw_mlp_layer_t *L = &m->layers[l];
        if ((L->w == 0) || (L->b == 0) || (L->shift == 0)) {
            return FW_ERR_MLP_NULL;
        }
        if ((L->n_in != n_prev) || (L->n_out == 0u) || (L->n_out > m->widest) ||
            ((L->stride & 1u) != 0u) || (L->stride < L->n_in) ||
            (L->stride > (uint16_t)(L->n_in + 1u))) {
            return FW_ERR_MLP_SHAPE;
        }
        for (uint16_t r = 0; r < L->n_out; r++) {
            if (L->shift[r] > 62u) {
                return FW_ERR_MLP_SHIFT;
            }
        }
        n_prev = L->n_out;
    }
    if (n_prev != m->n_out) {
        return FW_ERR_MLP_SHAPE;
    }
    for (uint16_t j = 0; j < m->n_in; j++) {
        if (m->in_lo[j] > m->in_hi[j]) {
            return FW_ERR_MLP_RANGE;
        }
    }
    if (m->out_max < 0) {
        return FW_ERR_MLP_RANGE;
    }
    if ((m->out_shift < 1u) || (m->out_shift > 62u)) {
        return FW_ERR_MLP_SHIFT;
    }
    if ((m->tanh_frac_bits < 1u) || (m->tanh_frac_bits > 15u) ||
        (m->tanh_len != (uint16_t)((32767u >> m->tanh_frac_bits) + 2u))) {
        return FW_ERR_MLP_TANH;
    }
    if (scratch_len < (uint32_t)FW_MLP_SCRATCH_LEN((uint32_t)m->widest)) {
        return FW_ERR_MLP_SCRATCH;
    }
    return FW_OK;
}

void fw_mlp_step(const fw_mlp_model_t *m, const int16_t *in, int16_t *scratch, int32_t *out)
{
    uint16_t half = (uint16_t)(m->widest + (m->widest & 1u));
    int16_t *a = scratch;
    int16_t *c = scratch + half;
    fw_mlp_clamp_input(m->in_lo, m->in_hi, m->n_in, in, a);
    for (uint16_t l = 0; l < m->n_layers; l++) {
        fw_mlp_layer(&m->layers[l], a, c);
        int16_t *t = a;
        a = c;
        c = t;
    }
    for (uint16_t r = 0; r < m->n_out; r++) {
        int32_t y = fw_mlp_tanh(m->tanh_table, m->tanh_frac_bits, a[r]);
        out[r] = fw_mlp_scale_output(m->out_mul, m->out_shift, m->out_max, y);
    }
}
