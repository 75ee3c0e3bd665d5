"""int16 quantizer of the actor with an overflow proof by interval arithmetic.

Number formats (all power-of-two, "Qf" means real = integer · 2^-f):
- layer-1 input: the firmware's int16 observation, entry j in LSBs of ``in_lsb[j]`` SI units.
  The normalization ``(obs − mean)/scale`` and the LSBs are folded into layer 1:
  ``W1' = W1 · in_lsb/scale`` (per column), ``b1' = b1 − W1 · mean/scale``; its input format is Q0.
- weights: int16, row i of layer l in Q(fw_i) (per output channel) or one Q(fw) for the layer
  (per layer), the larger fw with |w| ≤ 32767; bias int32 in the accumulator format Q(fw_i + fa).
- declared input box: per entry [in_lo, in_hi] in LSBs, given in SI (``in_range``) or, by
  default, the calibration minimum and maximum widened by ``box_margin`` of their span on each
  side; the firmware clamps every entry into it (C ``fw_mlp_clamp_input``) before layer 1.
- activations: int16 Q(fa) per layer, the finest format that holds the layer's float range
  proven over the whole box by interval propagation (export/intervals.py), so no activation of
  any input inside the box saturates; the last layer's output is the tanh input,
  Q(tanh_in_frac) (Q12: |z| < 8; beyond it tanh is 1 within 2.3e-7).
- requantization ``sat16(rshift_round(acc, fw_i + fa − fo))``: the project's one rounding rule,
  with the rounding term folded into the int32 bias (``mlp.rounding_bias``): the model's bias
  is ``round(b · 2^(fw_i + fa)) + 2^(shift − 1)`` and the runtime shifts down (floor).
- tanh: Q12 -> Q15 table with linear interpolation (see ``tanh_table``).
- output: ΔV_h in LSBs of ``out_lsb`` volts, int32: ``rshift_round(y_Q15 · out_mul, out_shift)``,
  clamped to ±floor(dv_max / out_lsb).

Accumulator width: every partial sum of row i is bounded by ``|b_i| + Σ_j |w_ij| max|x_j|`` (b_i
the bias with its rounding term) over
the layer's proven input interval; if that bound is < 2^31 for every row, int32 accumulation is
proven safe; otherwise the layer accumulates in int64 (SMLALD on Cortex-M4). To make int32
provable the quantizer may drop low bits of a layer's weights while max |w| keeps ``min_weight_bits``
bits; the choice is recorded (``dropped_bits``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from pirlhfi.export import affine, intervals
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.sim.fw_ref.formats import ACTOR_OUT_LSB

INT16_MAX = 32767
INT16_MIN = -32768
INT32_MAX = (1 << 31) - 1
BOUND_OVER_FOUND = 4.0  # error_bound stops splitting once this close to the largest error found
WEIGHT_SCALES = ("per_layer", "per_channel", "auto")


@dataclass(frozen=True)
class QuantOptions:
    """Choices of the quantizer (defaults: output LSB formats.ACTOR_OUT_LSB, the controller's
    V_h format; Q12 tanh input)."""

    out_lsb: float = ACTOR_OUT_LSB  # V per LSB of the ΔV_h output integer (int32)
    weight_scale: str = "auto"  # per_layer, per_channel, or auto (the smaller max error)
    box_margin: float = 0.25  # default input box: calibration range ± this fraction of its span
    max_sub_boxes: int = 4096  # interval propagation cuts the box into at most this many parts
    bound_boxes: int = 131072  # sub-boxes the error bound's branch and bound may evaluate
    min_weight_bits: int = 12  # keep at least this many bits of |w| when making int32 provable
    tanh_in_frac: int = 12  # tanh input Q12 int16: |z| < 8
    tanh_step_log2: int = 5  # table step 2^-5 in z: 257 entries


@dataclass
class LayerProof:
    """Interval proof of one layer: input interval, accumulator bounds, the width chosen."""

    in_lo: list[int]
    in_hi: list[int]
    acc_lo: int  # min over rows of the tight lower accumulator bound
    acc_hi: int  # max over rows of the tight upper accumulator bound
    abs_bound: int  # max over rows of |b| + Σ |w| max|x|: bounds every partial sum
    acc_bits: int  # 32 or 64
    headroom_bits: float  # log2((2^31 − 1) / abs_bound) for the int32 accumulator


@dataclass
class Quantized:
    """A quantized actor: the integer model plus everything the manifest records."""

    model: mlp.MlpModel
    weight_scale: str  # per_layer or per_channel
    act_frac: list[int]  # Q of each layer's input: [0 (layer-1 input in LSBs), fa_2, ..., tanh]
    weight_frac: list[list[int]]  # Q of each weight row
    dropped_bits: list[int]  # bits of weight precision given up to prove int32 accumulation
    proof: list[LayerProof]
    act_max: list[float]  # calibration max |activation| per hidden layer (float), then max |z|
    act_bound: list[np.ndarray]  # proven max |activation| per neuron over the box, then |z|
    box_source: str  # how the input box was declared (manifest text)
    in_lsb: list[float]
    dv_max: float
    opts: QuantOptions
    float_layers: list[tuple[np.ndarray, np.ndarray]] = field(repr=False)
    fold_error: np.ndarray = field(repr=False)  # proven |folded − exact| layer-1 pre-activation
    variant_max_error: dict[str, float] = field(default_factory=dict)  # V, on calibration


def float_layers(actor: nn.Module) -> list[tuple[np.ndarray, np.ndarray]]:
    """The actor's Linear layers as float64 (W [out, in], b [out]); checks the layer pattern.

    Supported: ``actor.net`` = Sequential(Linear, ReLU, Linear, ReLU, ..., Linear) with finite
    weights. Anything else raises ModelFileError naming the offending layer.
    """
    net = getattr(actor, "net", None)
    if not isinstance(net, nn.Sequential):
        raise ModelFileError("the actor has no `net` Sequential; expected train.networks.Actor")
    mods = list(net)
    layers: list[tuple[np.ndarray, np.ndarray]] = []
    for k, mod in enumerate(mods):
        want_linear = k % 2 == 0
        ok = isinstance(mod, nn.Linear) if want_linear else isinstance(mod, nn.ReLU)
        if not ok or (k == len(mods) - 1 and not want_linear):
            raise ModelFileError(
                f"unsupported layer net.{k} ({type(mod).__name__}): the exporter supports "
                "Linear, ReLU, Linear, ..., Linear (ReLU hidden layers, tanh output)"
            )
        if want_linear:
            if mod.bias is None:
                raise ModelFileError(f"layer net.{k} (Linear) has no bias; expected bias=True")
            w = mod.weight.detach().to(torch.float64).numpy().copy()
            b = mod.bias.detach().to(torch.float64).numpy().copy()
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ModelFileError(f"layer net.{k} (Linear) has NaN or infinite weights")
            if layers and w.shape[1] != layers[-1][0].shape[0]:
                raise ModelFileError(
                    f"layer net.{k}: {w.shape[1]} inputs after a layer of "
                    f"{layers[-1][0].shape[0]} outputs"
                )
            layers.append((w, b))
    return layers


def fold_normalization(
    layers: list[tuple[np.ndarray, np.ndarray]],
    obs_mean: np.ndarray,
    obs_scale: np.ndarray,
    in_lsb: np.ndarray,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Layer 1 rewritten for integer inputs in LSBs: W1·in_lsb/scale, b1 − W1·mean/scale."""
    w1, b1 = layers[0]
    w = w1 * (in_lsb / obs_scale)[None, :]
    b = b1 - w1 @ (obs_mean / obs_scale)
    return [(w, b), *layers[1:]]


def fold_error(layer, obs_mean, obs_scale, w_folded, lo, hi) -> np.ndarray:
    """Per layer-1 neuron a bound on |folded − exact| pre-activation over the box [lo, hi]
    (LSBs): the float64 rounding of ``fold_normalization`` (a few ulps of the absolute terms,
    bounded by intervals.WIDEN of them)."""
    w1, b1 = layer
    xmax = np.maximum(np.abs(lo), np.abs(hi)).astype(np.float64)
    terms = np.abs(b1) + np.abs(w1) @ np.abs(obs_mean / obs_scale) + np.abs(w_folded) @ xmax
    return intervals.WIDEN * terms


def input_range(in_lsb: np.ndarray, in_range) -> tuple[np.ndarray, np.ndarray]:
    """Declared input range in LSBs (int64 lo, hi): the int16 codes inside in_range (SI units,
    shape [2, n_obs]: lo row, hi row), clipped to int16."""
    n = in_lsb.shape[0]
    r = np.asarray(in_range, dtype=np.float64)
    if r.shape != (2, n) or not np.all(np.isfinite(r)) or np.any(r[0] > r[1]):
        raise ParameterError(f"in_range must be finite [2, {n}] (lo <= hi per entry), got {r!r}")
    lo = np.clip(np.ceil(r[0] / in_lsb), INT16_MIN, INT16_MAX).astype(np.int64)
    hi = np.clip(np.floor(r[1] / in_lsb), INT16_MIN, INT16_MAX).astype(np.int64)
    if np.any(lo > hi):
        raise ParameterError("in_range holds no representable int16 value for some entry")
    return lo, hi


def calibration_box(calib: np.ndarray, in_lsb: np.ndarray, margin: float) -> np.ndarray:
    """The default declared range (SI, [2, n_obs]): per entry the calibration minimum and
    maximum widened by ``margin`` times their span on each side, rounded out to whole LSBs."""
    lo, hi = calib.min(axis=0), calib.max(axis=0)
    pad = margin * (hi - lo)
    return np.stack([np.floor((lo - pad) / in_lsb), np.ceil((hi + pad) / in_lsb)]) * in_lsb


def quantize_inputs(obs: np.ndarray, in_lsb: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Observations in SI units [N, n_obs] -> int16 in LSBs, rounded half up, clamped to range."""
    q = np.floor(np.asarray(obs, dtype=np.float64) / in_lsb + 0.5)
    return np.clip(q, lo, hi).astype(np.int16)


def float_forward(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> list[np.ndarray]:
    """Float64 activations of every layer for inputs x [N, n_in]: hidden (after ReLU), then z."""
    acts = []
    a = x.astype(np.float64)
    for k, (w, b) in enumerate(layers):
        a = a @ w.T + b
        if k < len(layers) - 1:
            a = np.maximum(a, 0.0)
        acts.append(a)
    return acts


def tanh_table(in_frac: int, step_log2: int) -> tuple[np.ndarray, int]:
    """Q15 table of tanh(k · 2^-step_log2), k = 0 … (32767 >> frac_bits) + 1, and frac_bits.

    Values are rounded half up and saturated to 32767; frac_bits = in_frac − step_log2 bits of
    the Q(in_frac) input lie below one table step.
    """
    frac_bits = in_frac - step_log2
    if frac_bits < 1 or step_log2 < 0:
        raise ParameterError(
            f"tanh table needs 0 <= step_log2 < in_frac, got {step_log2}, {in_frac}"
        )
    k = np.arange((INT16_MAX >> frac_bits) + 2, dtype=np.float64)
    t = np.floor(np.tanh(k * 2.0**-step_log2) * 32768.0 + 0.5)
    return np.minimum(t, INT16_MAX).astype(np.int16), frac_bits


def tanh_max_error(table: np.ndarray, frac_bits: int, in_frac: int) -> float:
    """Exact max |table tanh(z) − math.tanh(z)| over every int16 input code (Q15 output)."""
    z = np.arange(INT16_MIN, INT16_MAX + 1, dtype=np.int64)
    a = np.minimum(np.abs(z), INT16_MAX)
    i, f = a >> frac_bits, a & ((1 << frac_bits) - 1)
    t0, t1 = table[i].astype(np.int64), table[i + 1].astype(np.int64)
    y = t0 + (((t1 - t0) * f + (1 << (frac_bits - 1))) >> frac_bits)
    y = np.where(z < 0, -y, y)
    exact = np.array([math.tanh(v) for v in (z * 2.0**-in_frac).tolist()])
    return float(np.max(np.abs(y / 32768.0 - exact)))


def output_scale(dv_max: float, out_lsb: float) -> tuple[int, int, int]:
    """(out_mul, out_shift, out_max): ΔV_h LSBs = rshift_round(y_Q15 · out_mul, out_shift).

    out_mul ∈ [2^29, 2^30) approximates dv_max/out_lsb · 2^(out_shift − 15) (relative error
    ≤ 2^-30); out_max = floor(dv_max / out_lsb) keeps |ΔV_h| ≤ dv_max.
    """
    if not (math.isfinite(out_lsb) and out_lsb > 0):
        raise ParameterError(f"out_lsb must be a finite number > 0 V, got {out_lsb}")
    k = dv_max / out_lsb
    if not 1.0 <= k < INT32_MAX:
        raise ParameterError(
            f"dv_max / out_lsb = {k:g} must lie in [1, 2^31): pick an out_lsb of V_h that "
            f"resolves dv_max = {dv_max} V within int32"
        )
    out_shift = 15 + 29 - math.floor(math.log2(k))
    out_mul = math.floor(k * 2.0 ** (out_shift - 15) + 0.5)
    if out_mul >= 1 << 30:
        out_mul, out_shift = math.floor(k * 2.0 ** (out_shift - 16) + 0.5), out_shift - 1
    if not 1 <= out_shift <= 62:
        raise ParameterError(f"dv_max / out_lsb = {k:g} gives an output shift outside 1..62")
    return int(out_mul), int(out_shift), math.floor(k)


def _acc_bounds(w: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Per row: tight accumulator interval and the partial-sum bound |b| + Σ|w| max|x| (int)."""
    w = w.astype(object)
    b = b.astype(object)
    lo_o, hi_o = lo.astype(object), hi.astype(object)
    acc_lo = b + np.minimum(w * lo_o, w * hi_o).sum(axis=1)
    acc_hi = b + np.maximum(w * lo_o, w * hi_o).sum(axis=1)
    xmax = np.maximum(np.abs(lo_o), np.abs(hi_o))
    abs_bound = np.abs(b) + (np.abs(w) * xmax).sum(axis=1)
    return acc_lo, acc_hi, abs_bound


def _requant(acc, shift: np.ndarray, relu: bool):
    """Integer requantization of python-int accumulators (bias with its rounding term: a floor
    shift; monotone: maps bounds to bounds)."""
    out = []
    for a, s in zip(acc, shift, strict=True):
        v = min(max(int(a) >> int(s), INT16_MIN), INT16_MAX)
        out.append(max(v, 0) if relu else v)
    return np.array(out, dtype=np.int64)


def prove(model: mlp.MlpModel) -> list[LayerProof]:
    """Propagate the declared input box through the integer model; one proof per layer."""
    lo, hi = model.in_lo.astype(np.int64), model.in_hi.astype(np.int64)
    n_layers = len(model.sizes) - 1
    proofs = []
    for li in range(n_layers):
        w, b, shift = _layer_arrays(model, li)
        acc_lo, acc_hi, abs_bound = _acc_bounds(w, b, lo, hi)
        bound = int(max(abs_bound))
        proofs.append(
            LayerProof(
                in_lo=[int(v) for v in lo],
                in_hi=[int(v) for v in hi],
                acc_lo=int(min(acc_lo)),
                acc_hi=int(max(acc_hi)),
                abs_bound=bound,
                acc_bits=32 if bound <= INT32_MAX else 64,
                headroom_bits=round(math.log2(INT32_MAX / max(bound, 1)), 3),
            )
        )
        relu = li < n_layers - 1
        lo, hi = _requant(acc_lo, shift, relu), _requant(acc_hi, shift, relu)
    return proofs


def _layer_arrays(model: mlp.MlpModel, li: int):
    """Layer li of the flat model: w int64 [n_out, n_in] (padding dropped), b (with its
    rounding term), shift."""
    n_in, n_out = int(model.sizes[li]), int(model.sizes[li + 1])
    stride, w0, b0 = int(model.stride[li]), int(model.w_off[li]), int(model.b_off[li])
    w = model.w[w0 : w0 + n_out * stride].astype(np.int64).reshape(n_out, stride)[:, :n_in]
    b = model.b[b0 : b0 + n_out].astype(np.int64)
    return w, b, model.shift[b0 : b0 + n_out].astype(np.int64)


def _weight_frac(w: np.ndarray, per_channel: bool) -> np.ndarray:
    """Largest Q per row (or one per layer) with round-half-up |w| ≤ 32767; 0-rows get 0."""
    amax = np.max(np.abs(w), axis=1)
    if not per_channel:
        amax = np.full_like(amax, np.max(amax))
    safe = np.where(amax > 0, amax, 1.0)
    f = np.floor(np.log2((INT16_MAX - 0.5) / safe)).astype(np.int64)
    return np.where(amax > 0, f, 0)


def _quantize_layer(w, b, fw, fa, fo):
    """Integers of one layer for weight formats fw (per row), input fa, output fo; the bias
    with its rounding term (mlp.rounding_bias of the row's shift)."""
    fw = np.minimum(fw, 62 + fo - fa)  # shift <= 62
    fw = np.maximum(fw, fo - fa)  # shift >= 0
    shift = (fw + fa - fo).astype(np.int64)
    wq = np.floor(w * np.exp2(fw)[:, None] + 0.5)
    bq = np.floor(b * np.exp2(fw + fa) + 0.5)
    if np.any(np.abs(wq) > INT16_MAX):
        return None
    bq = [int(v) + mlp.rounding_bias(n) for v, n in zip(bq, shift.tolist(), strict=True)]
    if any(abs(v) > INT32_MAX for v in bq):
        return None
    return wq.astype(np.int64), np.array(bq, dtype=np.int64), shift, fw


def _build(
    layers, lo, hi, act_frac, per_channel: bool, opts: QuantOptions, tanh_tab, frac_bits, outs
) -> tuple[mlp.MlpModel, list[int], list[list[int]], list[int], list[LayerProof]]:
    """Integer model for the calibrated activation formats (lowered where a layer's output
    would be finer than its accumulator); drops weight bits only to prove int32."""
    ws, bs, shifts, fws, dropped = [], [], [], [], []
    act_frac = list(act_frac)
    in_lo, in_hi = lo, hi
    for li, (w, b) in enumerate(layers):
        hidden = li < len(layers) - 1
        fw_full = _weight_frac(w, per_channel)
        fa = act_frac[li]
        chosen = None
        for drop in range(32):
            fw = fw_full - drop
            # an output format finer than the accumulator would need a left shift (a dead or
            # tiny layer): lower it; the last layer's output, the tanh input, stays fixed
            fo = min(act_frac[li + 1], int(np.min(fw)) + fa) if hidden else act_frac[li + 1]
            q = _quantize_layer(w, b, fw, fa, fo)
            if q is None:
                continue  # the bias does not fit int32 yet: fewer fraction bits
            if chosen is None:
                chosen = (q, drop, fo)
            elif np.max(np.abs(q[0])) < 1 << (opts.min_weight_bits - 1):
                break  # int32 not provable without giving up too much weight precision
            _, _, abs_bound = _acc_bounds(q[0], q[1], in_lo, in_hi)
            if max(abs_bound) <= INT32_MAX:
                chosen = (q, drop, fo)
                break
        if chosen is None:
            raise ModelFileError(f"layer {li + 1}: weights or bias do not fit int16/int32 formats")
        (wq, bq, sh, fw), drop, act_frac[li + 1] = chosen
        acc_lo, acc_hi, _ = _acc_bounds(wq, bq, in_lo, in_hi)
        in_lo, in_hi = _requant(acc_lo, sh, hidden), _requant(acc_hi, sh, hidden)
        ws.append(wq)
        bs.append(bq)
        shifts.append(sh)
        fws.append([int(v) for v in fw])
        dropped.append(drop)
    model = _pack(ws, bs, shifts, lo, hi, tanh_tab, frac_bits, outs)
    proofs = prove(model)
    model = model._replace(acc64=np.array([p.acc_bits == 64 for p in proofs], dtype=np.uint8))
    return model, act_frac, fws, dropped, proofs


def _pack(ws, bs, shifts, lo, hi, tanh_tab, frac_bits, outs) -> mlp.MlpModel:
    """Flat arrays of ``mlp.MlpModel``; rows zero-padded to an even stride."""
    sizes = [ws[0].shape[1]] + [w.shape[0] for w in ws]
    strides, w_off, b_off, wflat = [], [], [], []
    nw = nb = 0
    for w in ws:
        n_out, n_in = w.shape
        stride = n_in + (n_in & 1)
        padded = np.zeros((n_out, stride), dtype=np.int64)
        padded[:, :n_in] = w
        strides.append(stride)
        w_off.append(nw)
        b_off.append(nb)
        wflat.append(padded.ravel())
        nw += n_out * stride
        nb += n_out
    out_mul, out_shift, out_max = outs
    return mlp.MlpModel(
        sizes=np.array(sizes, dtype=np.int32),
        stride=np.array(strides, dtype=np.int32),
        w=np.concatenate(wflat).astype(np.int16),
        w_off=np.array(w_off, dtype=np.int32),
        b=np.concatenate(bs).astype(np.int32),
        shift=np.concatenate(shifts).astype(np.int32),
        b_off=np.array(b_off, dtype=np.int32),
        acc64=np.zeros(len(ws), dtype=np.uint8),
        in_lo=lo.astype(np.int16),
        in_hi=hi.astype(np.int16),
        tanh_table=tanh_tab,
        tanh_frac_bits=int(frac_bits),
        out_mul=out_mul,
        out_shift=out_shift,
        out_max=out_max,
    )


def _check_vector(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise ParameterError(f"{name} needs {n} entries (one per observation), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"{name} entries must be finite and > 0, got {a.tolist()}")
    return a


def quantize(
    actor: nn.Module,
    in_lsb,
    calib_obs: np.ndarray,
    in_range: np.ndarray | None = None,
    opts: QuantOptions | None = None,
) -> Quantized:
    """Quantize ``actor`` for int16 inputs with LSBs ``in_lsb`` (SI) calibrated on calib_obs.

    calib_obs: observations in SI units [N, n_obs] (recorded states), N >= 1, finite.
    in_range: optional declared input range in SI units [2, n_obs]; default the calibration
    range widened by ``opts.box_margin`` (``calibration_box``). The activation formats and
    ``error_bound`` hold for every int16 input inside it.
    weight_scale "auto" builds both variants and keeps the one with the smaller max error on
    the calibration set (ties: per layer).
    """
    opts = opts or QuantOptions()
    if opts.weight_scale not in WEIGHT_SCALES:
        raise ParameterError(
            f"weight_scale must be one of {WEIGHT_SCALES}, got {opts.weight_scale!r}"
        )
    if not (math.isfinite(opts.box_margin) and opts.box_margin >= 0.0):
        raise ParameterError(f"box_margin must be a finite number >= 0, got {opts.box_margin}")
    if not opts.max_sub_boxes >= 1:
        raise ParameterError(f"max_sub_boxes must be >= 1, got {opts.max_sub_boxes}")
    if not opts.bound_boxes >= 1:
        raise ParameterError(f"bound_boxes must be >= 1, got {opts.bound_boxes}")
    layers = float_layers(actor)
    n_obs = layers[0][0].shape[1]
    mean = actor.obs_mean.detach().to(torch.float64).numpy()
    scale = actor.obs_scale.detach().to(torch.float64).numpy()
    dv_max = float(actor.dv_max)
    if mean.shape != (n_obs,):
        raise ModelFileError(f"obs_mean has {mean.shape[0]} entries but layer 1 has {n_obs} inputs")
    lsb = _check_vector("in_lsb", in_lsb, n_obs)
    calib = np.asarray(calib_obs, dtype=np.float64)
    if calib.ndim != 2 or calib.shape[1] != n_obs or calib.shape[0] < 1:
        raise ParameterError(f"calibration data must be [N, {n_obs}], got shape {calib.shape}")
    if not np.all(np.isfinite(calib)):
        raise ParameterError("calibration data contains NaN or infinite values")
    folded = fold_normalization(layers, mean, scale, lsb)
    if in_range is None:
        in_range = calibration_box(calib, lsb, opts.box_margin)
        box_source = f"calibration min/max ± {opts.box_margin:g} × span per entry"
    else:
        box_source = "declared (in_range)"
    lo, hi = input_range(lsb, in_range)
    x_cal = quantize_inputs(calib, lsb, lo, hi)
    act_max = [float(np.max(np.abs(a))) for a in float_forward(folded, x_cal)]
    splits = intervals.splits_for(n_obs, opts.max_sub_boxes)
    ranges = intervals.layer_ranges(folded, lo, hi, splits)
    act_bound = [np.maximum(np.abs(r_lo), np.abs(r_hi)) for r_lo, r_hi in ranges]
    act_frac = [0]
    for bound in act_bound[:-1]:
        amax = max(float(np.max(bound)), 2.0**-15)
        act_frac.append(int(np.floor(np.log2(INT16_MAX / amax))))
    act_frac.append(opts.tanh_in_frac)
    tab, frac_bits = tanh_table(opts.tanh_in_frac, opts.tanh_step_log2)
    outs = output_scale(dv_max, opts.out_lsb)
    variants = ["per_layer", "per_channel"] if opts.weight_scale == "auto" else [opts.weight_scale]
    best = None
    errors = {}
    for v in variants:
        model, fracs, fws, dropped, proofs = _build(
            folded, lo, hi, act_frac, v == "per_channel", opts, tab, frac_bits, outs
        )
        q = Quantized(
            model=model,
            weight_scale=v,
            act_frac=fracs,
            weight_frac=fws,
            dropped_bits=dropped,
            proof=proofs,
            act_max=act_max,
            act_bound=act_bound,
            box_source=box_source,
            in_lsb=[float(x) for x in lsb],
            dv_max=dv_max,
            opts=opts,
            float_layers=folded,
            fold_error=fold_error(layers[0], mean, scale, folded[0][0], lo, hi),
        )
        err = float(np.max(np.abs(fixed_minus_float(q, x_cal))))
        errors[v] = err
        if best is None or err < best[0]:
            best = (err, q)
    best[1].variant_max_error = errors
    return best[1]


def float_action(q: Quantized, x_int: np.ndarray) -> np.ndarray:
    """The float actor on int16 inputs (the same numbers the firmware sees): ΔV_h in volts."""
    return q.dv_max * np.tanh(float_forward(q.float_layers, x_int)[-1])


def fixed_action(q: Quantized, x_int: np.ndarray) -> np.ndarray:
    """The integer reference on int16 inputs [N, n_in]: ΔV_h in volts."""
    out = mlp.step_batch(q.model, np.ascontiguousarray(x_int, dtype=np.int16))
    return out.astype(np.float64) * q.opts.out_lsb


def fixed_minus_float(q: Quantized, x_int: np.ndarray) -> np.ndarray:
    """Fixed minus float ΔV_h (V) per input and output."""
    return fixed_action(q, x_int) - float_action(q, x_int)


def bound_layers(q: Quantized) -> list[affine.Layer]:
    """The float and integer layers of q in real units, as export/affine.py takes them (the
    layer-1 input in LSBs)."""
    out = []
    n_layers = len(q.float_layers)
    for li, (w, b) in enumerate(q.float_layers):
        wq, bq, shift = _layer_arrays(q.model, li)
        bq = bq - np.array([mlp.rounding_bias(n) for n in shift.tolist()], dtype=np.int64)
        fw = np.array(q.weight_frac[li], dtype=np.float64)
        fa, fo = q.act_frac[li], q.act_frac[li + 1]
        hidden = li < n_layers - 1
        out.append(
            affine.Layer(
                w=w,
                b=b,
                wq=wq / np.exp2(fw)[:, None],
                bq=bq / np.exp2(fw + fa),
                half_ulp=np.where(shift > 0, 2.0 ** -(fo + 1), 0.0),
                out_max=INT16_MAX * 2.0**-fo,
                relu=hidden,
                slack=q.fold_error if li == 0 else np.zeros_like(b),
            )
        )
    return out


def error_bound(q: Quantized, found_V: float = 0.0) -> float:
    """A proven bound (V) on |fixed − float| for every int16 input inside the declared box, the
    float actor evaluated in exact arithmetic on the same int16 input:

    dv_max · (G + T) + out_lsb · (S + C), with G the proven max of |tanh(ẑ) − tanh(z)| over the
    box (export/affine.py: weight and bias quantization, every requantization rounding and
    saturation, the normalization folding), T the tanh table's max error over all int16 codes
    (``tanh_max_error``) plus 1 − tanh(32767 · 2^-tanh_in_frac) for a float z beyond the Q12
    range, S the output scaling's error in LSBs (out_mul · 2^-out_shift vs dv_max/out_lsb/2^15
    over |y| ≤ 32767, plus 0.5 for its rounding) and C = dv_max/out_lsb − out_max (the clamp
    to ±out_max moves a value by at most its distance from the float action, which lies in
    ±dv_max).

    The branch and bound on G stops at ``q.opts.bound_boxes`` sub-boxes, or once the bound is
    within 1.5 output LSBs or within BOUND_OVER_FOUND × ``found_V`` (the largest error a search
    found, V: export/worst_case.py; 0 when none was run).
    """
    m = q.model
    fi = q.opts.tanh_in_frac
    lim = (INT16_MIN * 2.0**-fi, INT16_MAX * 2.0**-fi)
    tanh_err = tanh_max_error(m.tanh_table, m.tanh_frac_bits, fi)
    tanh_err += 1.0 - math.tanh(INT16_MAX * 2.0**-fi)  # z beyond the tanh input format
    k = q.dv_max / q.opts.out_lsb
    scale_err = INT16_MAX * abs(m.out_mul * 2.0**-m.out_shift - k / 32768.0) + 0.5
    clamp = k - m.out_max
    rest_V = q.opts.out_lsb * (scale_err + clamp)
    target = max(
        1.5 * q.opts.out_lsb / q.dv_max,  # 1.5 output LSBs: splitting further buys little
        (BOUND_OVER_FOUND * found_V - rest_V) / q.dv_max - tanh_err,
    )
    gap = affine.tanh_gap_bound(bound_layers(q), m.in_lo, m.in_hi, lim, q.opts.bound_boxes, target)
    return float(q.dv_max * (gap + tanh_err) + rest_V)
