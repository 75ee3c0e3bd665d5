"""Integer reference of the embedded actor, the Python twin of firmware_c/src/fw_mlp.c.

The specification of the C, function by function (C ``fw_mlp_<verb>``, here ``mlp.<verb>``):

1. ``clamp_input``: each int16 observation entry j is clamped to the declared range
   ``[in_lo[j], in_hi[j]]`` (the overflow proof of the quantizer assumes that range) and copied
   into the scratch buffer, zero-padded to an even length.
2. ``layer`` for every layer: ``acc_r = b[r] + sum_j w[r][j] * x[j]`` (int32 weights-times-int16
   products, accumulated in int32 where the proof says it cannot overflow, otherwise in int64;
   both are exact, so the reference computes int64), then
   ``y[r] = sat16(acc_r >> shift[r])`` (arithmetic shift) and ``max(y, 0)`` on hidden layers.
   The bias carries the rounding term: ``b[r] = bias + rounding_bias(shift[r])``, so the
   floor shift is the project's rshift_round of ``bias + Σ``, and a kernel needs one shift.
3. ``tanh`` on every output: input Q(tanh_in_frac) int16, output Q15, a table of
   ``(32767 >> tanh_frac_bits) + 2`` entries (step ``2^-(tanh_in_frac - tanh_frac_bits)``)
   over |z| (clamped to 32767) with linear interpolation, odd symmetry.
4. ``scale_output``: ``out = rshift_round(y * out_mul, out_shift)`` clamped to ``±out_max``:
   ΔV_h as int32 in the firmware's V_h format.

Weights are row-major int16 ``[n_out][stride]`` with ``stride = n_in`` rounded up to even and
zero padding, so a packed-int16 (SMLAD) kernel can read weight and activation pairs as 32-bit
words. ``step`` / ``layer`` / ``tanh`` are numba ``njit`` scalar code on flat arrays, so the
golden controller can call ``step`` every 1 ms per motor; ``step_batch`` runs many inputs.
``validate`` (C ``fw_mlp_validate``) checks a model and a scratch length once, before the first
``step``; ``step`` indexes the arrays without bounds checks and relies on it.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import rshift_round, sat16, sat32
from pirlhfi.sim.fw_ref.status import (
    ERR_MLP_NULL,
    ERR_MLP_RANGE,
    ERR_MLP_SCRATCH,
    ERR_MLP_SHAPE,
    ERR_MLP_SHIFT,
    ERR_MLP_TANH,
    OK,
)

_jit = numba.njit(cache=True, nogil=True)


class MlpModel(NamedTuple):
    """A quantized MLP in flat arrays (the fields of C ``fw_mlp_model_t``, flattened).

    sizes: int32 [n_layers + 1], widths n_in, hidden..., n_out.
    stride: int32 [n_layers], row length of layer l in int16 words (n_in of l rounded to even).
    w: int16, all layers' rows concatenated; layer l starts at ``w_off[l]``.
    b: int32 bias per row (Q of the accumulator) with the rounding term rounding_bias(shift)
        folded in, all layers; layer l starts at ``b_off[l]``.
    shift: int32 per row: accumulator -> output format, right shift >= 0.
    acc64: uint8 [n_layers], 1 if layer l needs 64-bit accumulation (informative here: the
        reference is exact in int64 either way; the C chooses its loop by it).
    in_lo, in_hi: int16 [n_in], the declared input range (integers in input LSBs).
    tanh_table: int16, Q15 values of tanh at |z| = k * 2^-(tanh_in_frac - tanh_frac_bits).
    tanh_frac_bits: int, bits of |z| below one table step.
    out_mul, out_shift: ΔV_h = rshift_round(y_Q15 * out_mul, out_shift) in output LSBs.
    out_max: int, output clamp ``±out_max`` (dv_max in output LSBs).
    """

    sizes: np.ndarray
    stride: np.ndarray
    w: np.ndarray
    w_off: np.ndarray
    b: np.ndarray
    shift: np.ndarray
    b_off: np.ndarray
    acc64: np.ndarray
    in_lo: np.ndarray
    in_hi: np.ndarray
    tanh_table: np.ndarray
    tanh_frac_bits: int
    out_mul: int
    out_shift: int
    out_max: int


def rounding_bias(shift: int) -> int:
    """The rounding term a bias carries for a requantization by ``shift`` bits: 2^(shift-1),
    0 for shift 0, so ``(bias + rounding_bias(n) + acc) >> n == rshift_round(bias + acc, n)``."""
    return (1 << (int(shift) - 1)) if shift > 0 else 0


def scratch_len(sizes: np.ndarray) -> int:
    """int16 words of scratch ``step`` needs: two activation buffers of the widest even width."""
    widest = int(np.max(sizes))
    return 2 * (widest + (widest & 1))


EMPTY = MlpModel(
    sizes=np.zeros(1, dtype=np.int32),
    stride=np.zeros(0, dtype=np.int32),
    w=np.zeros(0, dtype=np.int16),
    w_off=np.zeros(0, dtype=np.int32),
    b=np.zeros(0, dtype=np.int32),
    shift=np.zeros(0, dtype=np.int32),
    b_off=np.zeros(0, dtype=np.int32),
    acc64=np.zeros(0, dtype=np.uint8),
    in_lo=np.zeros(0, dtype=np.int16),
    in_hi=np.zeros(0, dtype=np.int16),
    tanh_table=np.zeros(0, dtype=np.int16),
    tanh_frac_bits=0,
    out_mul=0,
    out_shift=0,
    out_max=0,
)
"""The model of no actor (C: a NULL ``fw_mlp_model_t *``): no layers, n_in 0. The golden
controller takes it when its amplitude policy is not ACTOR; same numba types as a real model."""


@_jit
def half_len(sizes: np.ndarray) -> np.int64:
    """int16 words of one activation buffer: the widest width (input included), rounded up to
    even (C ``m->widest + (m->widest & 1)``); the scratch holds two of them."""
    widest = np.int64(0)
    for k in range(sizes.shape[0]):
        widest = max(widest, np.int64(sizes[k]))
    return widest + (widest & np.int64(1))


# what the failing check of validate_where is about: an MlpModel field, or the scratch length
FIELDS = ("", "sizes", "stride", "w_off", "b_off", "acc64", "in_lo", "in_hi", "tanh_table")
FIELDS += ("w", "b", "shift", "out_max", "out_shift", "tanh_frac_bits", "scratch_len")
_F = {name: k for k, name in enumerate(FIELDS)}
_F_SIZES, _F_STRIDE, _F_W_OFF, _F_B_OFF = _F["sizes"], _F["stride"], _F["w_off"], _F["b_off"]
_F_ACC64, _F_IN_LO, _F_IN_HI, _F_TANH = _F["acc64"], _F["in_lo"], _F["in_hi"], _F["tanh_table"]
_F_W, _F_B, _F_SHIFT, _F_OUT_MAX = _F["w"], _F["b"], _F["shift"], _F["out_max"]
_F_OUT_SHIFT, _F_FRAC, _F_SCRATCH = _F["out_shift"], _F["tanh_frac_bits"], _F["scratch_len"]


@_jit
def validate_where(m: MlpModel, scratch_len: int) -> tuple[np.int64, np.int64]:
    """(status, k): validate's status and ``FIELDS[k]``, the field the failing check is about
    ("" for OK). The checks and their order are those of C ``fw_mlp_validate``; see validate."""
    # m, m->layers, m->in_lo, m->in_hi, m->tanh_table NULL
    if m.stride.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_STRIDE)
    if m.w_off.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_W_OFF)
    if m.b_off.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_B_OFF)
    if m.acc64.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_ACC64)
    if m.in_lo.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_IN_LO)
    if m.in_hi.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_IN_HI)
    if m.tanh_table.shape[0] == 0:
        return np.int64(ERR_MLP_NULL), np.int64(_F_TANH)
    # n_layers == 0, n_in == 0 (widest < n_in cannot happen: widest is max(sizes)); the arrays
    # whose length the C takes from n_layers or n_in
    n_layers = np.int64(m.sizes.shape[0]) - 1
    if n_layers < 1 or m.sizes[0] < 1:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_SIZES)
    if m.stride.shape[0] != n_layers:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_STRIDE)
    if m.w_off.shape[0] != n_layers:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_W_OFF)
    if m.b_off.shape[0] != n_layers:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_B_OFF)
    if m.acc64.shape[0] != n_layers:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_ACC64)
    if m.in_lo.shape[0] != m.sizes[0]:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_IN_LO)
    if m.in_hi.shape[0] != m.sizes[0]:
        return np.int64(ERR_MLP_SHAPE), np.int64(_F_IN_HI)
    for li in range(n_layers):
        # L->w, L->b, L->shift NULL
        if m.w.shape[0] == 0:
            return np.int64(ERR_MLP_NULL), np.int64(_F_W)
        if m.b.shape[0] == 0:
            return np.int64(ERR_MLP_NULL), np.int64(_F_B)
        if m.shift.shape[0] == 0:
            return np.int64(ERR_MLP_NULL), np.int64(_F_SHIFT)
        # L->n_out == 0, odd stride, stride outside n_in..n_in + 1 (L->n_in != n_prev and
        # L->n_out > widest cannot happen: both come from sizes); the layer's slices in bounds
        n_in = np.int64(m.sizes[li])
        n_out = np.int64(m.sizes[li + 1])
        stride = np.int64(m.stride[li])
        if n_out < 1:
            return np.int64(ERR_MLP_SHAPE), np.int64(_F_SIZES)
        if (stride & 1) != 0 or stride < n_in or stride > n_in + 1:
            return np.int64(ERR_MLP_SHAPE), np.int64(_F_STRIDE)
        w0 = np.int64(m.w_off[li])
        if w0 < 0 or w0 + n_out * stride > m.w.shape[0]:
            return np.int64(ERR_MLP_SHAPE), np.int64(_F_W_OFF)
        b0 = np.int64(m.b_off[li])
        if b0 < 0 or b0 + n_out > m.b.shape[0]:
            return np.int64(ERR_MLP_SHAPE), np.int64(_F_B_OFF)
        if m.shift.shape[0] != m.b.shape[0]:
            return np.int64(ERR_MLP_SHAPE), np.int64(_F_SHIFT)
        # L->shift[r] > 62 (uint8 in the C, so a negative shift here is its twin)
        for r in range(n_out):
            if m.shift[b0 + r] < 0 or m.shift[b0 + r] > 62:
                return np.int64(ERR_MLP_SHIFT), np.int64(_F_SHIFT)
    # the last layer's n_out != m->n_out cannot happen: both are sizes[-1]
    for j in range(m.sizes[0]):
        if m.in_lo[j] > m.in_hi[j]:
            return np.int64(ERR_MLP_RANGE), np.int64(_F_IN_LO)
    if m.out_max < 0:
        return np.int64(ERR_MLP_RANGE), np.int64(_F_OUT_MAX)
    if m.out_shift < 1 or m.out_shift > 62:
        return np.int64(ERR_MLP_SHIFT), np.int64(_F_OUT_SHIFT)
    if m.tanh_frac_bits < 1 or m.tanh_frac_bits > 15:
        return np.int64(ERR_MLP_TANH), np.int64(_F_FRAC)
    if m.tanh_table.shape[0] != (np.int64(32767) >> np.int64(m.tanh_frac_bits)) + 2:
        return np.int64(ERR_MLP_TANH), np.int64(_F_TANH)
    if scratch_len < 2 * half_len(m.sizes):
        return np.int64(ERR_MLP_SCRATCH), np.int64(_F_SCRATCH)
    return np.int64(OK), np.int64(0)


@_jit
def validate(m: MlpModel, scratch_len: int) -> np.int64:
    """Check model m and a scratch length (int16 words) once, before the first ``step``; the
    twin of C ``fw_mlp_validate``, check by check in the same order: status.OK or the first
    failing check as status.ERR_MLP_NULL / _SHAPE / _SHIFT / _RANGE / _TANH / _SCRATCH.

    The C model holds pointers and lengths, this one flat arrays with offsets, so:

    - NULL pointer <-> empty array. C ``m`` NULL is mlp.EMPTY (every array empty); ``layers``
      is stride, w_off, b_off and acc64 (the per-layer fields); ``in_lo``, ``in_hi``,
      ``tanh_table``, and each layer's ``w``, ``b``, ``shift`` are the arrays of those names.
      Any of them empty -> ERR_MLP_NULL.
    - C scalar fields are read from the arrays: n_layers = len(sizes) - 1, n_in = sizes[0],
      layer l's n_in/n_out = sizes[l]/sizes[l + 1], n_out = sizes[-1], widest = max(sizes),
      tanh_len = len(tanh_table). The C checks that compare two of those fields (widest < n_in,
      a layer's n_in against the previous n_out, n_out > widest, the last n_out against the
      model's) hold by construction here.
    - A non-empty array of the wrong length is a bad shape (ERR_MLP_SHAPE): in the C its length
      is implied by the scalars. Per model: len(sizes) >= 2, sizes[0] >= 1, the four per-layer
      arrays of n_layers entries, in_lo and in_hi of n_in. Per layer, after its NULL and
      stride checks: w[w_off[l] :][: n_out * stride], b[b_off[l] :][: n_out] inside w and b,
      len(shift) == len(b). Offsets need not be the exporter's dense layout (C layers may
      share tables too). A tanh table of the wrong length is ERR_MLP_TANH, as tanh_len is.
    - shift is int32 here, uint8 in the C: a negative shift is ERR_MLP_SHIFT like one above 62.

    numba-compiled (ctrl.init calls it through ctrl.actor_ok); validate_where also says which
    field failed.
    """
    return validate_where(m, scratch_len)[0]


@_jit
def clamp_input(in_lo: np.ndarray, in_hi: np.ndarray, x: np.ndarray, buf: np.ndarray) -> None:
    """buf[j] = x[j] clamped to [in_lo[j], in_hi[j]]; buf zero-padded to an even length."""
    n = in_lo.shape[0]
    for j in range(n):
        v = np.int64(x[j])
        if v < in_lo[j]:
            v = np.int64(in_lo[j])
        if v > in_hi[j]:
            v = np.int64(in_hi[j])
        buf[j] = v
    if n & 1:
        buf[n] = 0


@_jit
def layer(
    w: np.ndarray,
    b: np.ndarray,
    shift: np.ndarray,
    n_out: int,
    stride: int,
    relu: bool,
    x: np.ndarray,
    y: np.ndarray,
) -> None:
    """One dense layer: y[r] = sat16((b[r] + Σ w[r, j] x[j]) >> shift[r]), ReLU if asked (b holds
    the rounding term, see rounding_bias: the shift rounds half up).

    w: int16 [n_out * stride] row-major; x: int16 activations [stride] (padding zero);
    y: int16 [n_out rounded up to even], the padding entry set to 0.
    """
    for r in range(n_out):
        acc = np.int64(b[r])
        row = r * stride
        for j in range(stride):
            acc += np.int64(w[row + j]) * np.int64(x[j])
        v = sat16(acc >> np.int64(shift[r]))
        if relu and v < 0:
            v = np.int64(0)
        y[r] = v
    if n_out & 1:
        y[n_out] = 0


@_jit
def tanh(table: np.ndarray, frac_bits: int, z: int) -> np.int64:
    """tanh by table + linear interpolation: z int16 in Q(tanh_in_frac) -> Q15, odd symmetric."""
    a = np.int64(z)
    if a < 0:
        a = -a
    if a > 32767:
        a = np.int64(32767)
    i = a >> np.int64(frac_bits)
    f = a & ((np.int64(1) << np.int64(frac_bits)) - np.int64(1))
    t0 = np.int64(table[i])
    t1 = np.int64(table[i + 1])
    y = t0 + rshift_round((t1 - t0) * f, frac_bits)
    if z < 0:
        return -y
    return y


@_jit
def scale_output(out_mul: int, out_shift: int, out_max: int, y: int) -> np.int64:
    """Q15 tanh value -> ΔV_h in output LSBs: rshift_round(y * out_mul, out_shift), ±out_max."""
    v = sat32(rshift_round(np.int64(y) * np.int64(out_mul), out_shift))
    if v > out_max:
        return np.int64(out_max)
    if v < -out_max:
        return np.int64(-out_max)
    return v


@_jit
def step(m: MlpModel, x: np.ndarray, scratch: np.ndarray, out: np.ndarray) -> None:
    """The whole actor: int16 observation x [n_in] -> out int32 [n_out] ΔV_h in output LSBs;
    m must have passed validate with the scratch length.

    scratch: int16, at least scratch_len(m.sizes) words, caller-owned: two ping-pong activation
    buffers of half_len(m.sizes) words each at its start, split as in the C.
    """
    n_layers = m.sizes.shape[0] - 1
    half = half_len(m.sizes)
    a = scratch[:half]
    c = scratch[half : 2 * half]
    clamp_input(m.in_lo, m.in_hi, x, a)
    for li in range(n_layers):
        n_out = m.sizes[li + 1]
        stride = m.stride[li]
        w0 = m.w_off[li]
        b0 = m.b_off[li]
        layer(
            m.w[w0 : w0 + n_out * stride],
            m.b[b0 : b0 + n_out],
            m.shift[b0 : b0 + n_out],
            n_out,
            stride,
            li < n_layers - 1,
            a,
            c,
        )
        a, c = c, a
    for r in range(m.sizes[n_layers]):
        y = tanh(m.tanh_table, m.tanh_frac_bits, a[r])
        out[r] = scale_output(m.out_mul, m.out_shift, m.out_max, y)


@_jit
def step_batch(m: MlpModel, xs: np.ndarray) -> np.ndarray:
    """``step`` on every row of xs (int16 [N, n_in]) -> int32 [N, n_out]."""
    n = xs.shape[0]
    n_out = m.sizes[m.sizes.shape[0] - 1]
    out = np.zeros((n, n_out), dtype=np.int32)
    scratch = np.zeros(2 * half_len(m.sizes), dtype=np.int16)
    for k in range(n):
        step(m, xs[k], scratch, out[k])
    return out


BLOCK_ROWS = 4  # rows per interleaved weight block: FW_MLP_BLOCK_ROWS of fw_mlp.h


def interleave_rows(w: np.ndarray, n_out: int, stride: int) -> np.ndarray:
    """Row-major int16 [n_out][stride] weights -> the C layout of fw_mlp.h: blocks of
    BLOCK_ROWS rows (the last one the n_out % BLOCK_ROWS rest), inside a block of R rows pair k
    of row i at int16 offset 2 (k R + i) from the block start (CMSIS-NN-style reordering: one
    run of loads feeds R accumulators)."""
    rows = np.asarray(w).reshape(n_out, stride // 2, 2)
    blocks = [
        rows[r0 : r0 + BLOCK_ROWS].transpose(1, 0, 2).ravel() for r0 in range(0, n_out, BLOCK_ROWS)
    ]
    return np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.asarray(w).dtype)


def deinterleave_rows(w: np.ndarray, n_out: int, stride: int) -> np.ndarray:
    """The inverse of ``interleave_rows``: row-major [n_out * stride] again."""
    w = np.asarray(w)
    out = np.empty(n_out * stride, dtype=w.dtype)
    for r0 in range(0, n_out, BLOCK_ROWS):
        n = min(BLOCK_ROWS, n_out - r0)
        block = w[r0 * stride : (r0 + n) * stride].reshape(stride // 2, n, 2)
        out[r0 * stride : (r0 + n) * stride] = block.transpose(1, 0, 2).ravel()
    return out
