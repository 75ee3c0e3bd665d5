/*
 * fw_mlp_dsp.h - dense-layer kernel for cores with the DSP extension (Cortex-M4/M7:
 * __ARM_FEATURE_DSP), used by fw_mlp.c when built with -DFW_MLP_DSP. The portable layer in
 * fw_mlp.c stays the default and the reference; both are bit-exact with sim/fw_ref/mlp.py.
 */
#ifndef FW_MLP_DSP_H
#define FW_MLP_DSP_H

#include "fw_mlp.h"

/**
 * One dense layer, the contract of fw_mlp_layer (fw_mlp.c) and mlp.layer (Python):
 * y[r] = sat16((b[r] + sum_j w[r][j] x[j]) >> shift[r]), ReLU if L->relu (b[r] holds the
 * rounding term, fw_mlp.h);
 * x: int16 [stride] (pad zero), y: int16 [n_out rounded up to even] (pad set to 0).
 * x and L->w are read as packed int16 pairs (32-bit words, little-endian: low half = even
 * index), which the even stride and the zero pad of the weight layout allow.
 */
void fw_mlp_dsp_layer(const fw_mlp_layer_t *L, const int16_t *x, int16_t *y);

#endif /* FW_MLP_DSP_H */
