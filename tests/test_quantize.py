"""Quantizer: overflow proof at the declared extremes, tanh table, output scale, error bounds,
activation formats that hold the whole declared input box."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from torch import nn

from pirlhfi.export import quantize as Q
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import mlp

SIZES = [(5, (16, 16)), (6, (32, 32)), (5, (64, 64)), (5, (128, 128))]
INT32_MAX = (1 << 31) - 1
# a small branch-and-bound budget for the error bound: it is sound for any budget (its
# tightness is tests/test_box_bound.py's), and the 128-128 actor stays fast
OPTS = Q.QuantOptions(bound_boxes=256)


BOXES = ("calibration", "int16", "narrow")


@pytest.fixture(scope="module")
def quantized(make_actor, in_lsb, rollouts):
    """(n_obs, hidden, box) -> (Quantized, calibration inputs as int16); box "calibration"
    (the default: calibration range ± 25 %), "int16" (declared: the full int16 range) or
    "narrow" (declared: mean ± 3 scales)."""
    cache = {}

    def get(n_obs, hidden, box="calibration"):
        key = (n_obs, hidden, box)
        if key not in cache:
            # the same actor for every declared box, whatever the test order
            actor = make_actor(n_obs, hidden, seed=n_obs + sum(hidden))
            calib = rollouts(4000, n_obs, seed=1)
            lsb = in_lsb(n_obs)
            rng = None
            if box == "narrow":
                m, s = actor.obs_mean.double().numpy(), actor.obs_scale.double().numpy()
                rng = np.stack([m - 3 * s, m + 3 * s])
            elif box == "int16":
                rng = np.stack([np.full(n_obs, -32768.0), np.full(n_obs, 32767.0)]) * lsb
            q = Q.quantize(actor, lsb, calib, in_range=rng, opts=OPTS)
            cache[key] = (q, Q.quantize_inputs(calib, lsb, q.model.in_lo, q.model.in_hi))
        return cache[key]

    return get


def emulate(model: mlp.MlpModel, x: np.ndarray):
    """Independent vectorized integer evaluation (inputs clamped to the declared box first):
    per layer (input, int64 accumulators as the C sums them: the bias with its rounding term),
    requantized by the project's rule round half up on the bias without that term."""
    a = np.clip(x.astype(np.int64), model.in_lo, model.in_hi)
    trace = []
    n_layers = len(model.sizes) - 1
    for li in range(n_layers):
        w, b, s = Q._layer_arrays(model, li)
        acc = a @ w.T + b
        trace.append((a, acc))
        half = np.where(s > 0, np.int64(1) << np.maximum(s - 1, 0), 0)
        plain = acc - half  # the accumulator of the bias alone
        y = np.where(s > 0, (plain + half) // (np.int64(1) << s), plain)
        y = np.clip(y, -32768, 32767)
        a = np.maximum(y, 0) if li < n_layers - 1 else y
    return trace, a


def adversarial(w: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per row the two inputs of the box that maximize and minimize the accumulator."""
    up = np.where(w > 0, hi, lo)
    down = np.where(w > 0, lo, hi)
    return np.concatenate([up, down])


@pytest.mark.parametrize("box", BOXES)
@pytest.mark.parametrize(("n_obs", "hidden"), SIZES)
def test_accumulators_stay_inside_the_proof_at_the_declared_extremes(quantized, n_obs, hidden, box):
    q, x_cal = quantized(n_obs, hidden, box)
    m = q.model
    lo, hi = m.in_lo.astype(np.int64), m.in_hi.astype(np.int64)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.int64)
    w1, _, _ = Q._layer_arrays(m, 0)
    x = np.concatenate([corners, adversarial(w1, lo, hi), x_cal])
    trace, _ = emulate(m, x)
    for li, (p, (a, acc)) in enumerate(zip(q.proof, trace, strict=True)):
        assert np.all(a >= np.array(p.in_lo)) and np.all(a <= np.array(p.in_hi)), li
        assert acc.min() >= p.acc_lo and acc.max() <= p.acc_hi, li
        # drive this layer's own input box directly: the sign patterns that maximize each row
        w, b, _ = Q._layer_arrays(m, li)
        lo_l, hi_l = np.array(p.in_lo), np.array(p.in_hi)
        up, down = np.where(w > 0, hi_l, lo_l), np.where(w > 0, lo_l, hi_l)
        partial = np.concatenate(  # every partial sum in the C summation order, int64
            [b[:, None] + np.cumsum(up * w, axis=1), b[:, None] + np.cumsum(down * w, axis=1)]
        )
        assert np.max(np.abs(partial)) <= p.abs_bound
        # the interval bound is tight: reached by the sign patterns
        assert partial[:, -1].max() == p.acc_hi and partial[:, -1].min() == p.acc_lo
        if p.acc_bits == 32:
            assert np.max(np.abs(partial)) <= INT32_MAX
        else:
            assert p.abs_bound > INT32_MAX
    assert bool(m.acc64[0]) == (q.proof[0].acc_bits == 64)


@pytest.mark.parametrize(("n_obs", "hidden"), SIZES)
def test_every_bias_carries_its_rounding_term(quantized, n_obs, hidden):
    """The model's bias is the float bias in the accumulator format, rounded, plus 2^(s-1) (0
    for s = 0): the runtime's floor shift then rounds half up (fw_mlp.h)."""
    q, _ = quantized(n_obs, hidden)
    for li, (_, b_float) in enumerate(q.float_layers):
        _, b, s = Q._layer_arrays(q.model, li)
        fw = np.array(q.weight_frac[li], dtype=np.float64)
        exact = b_float * np.exp2(fw + q.act_frac[li])
        half = np.array([0 if n == 0 else 1 << (int(n) - 1) for n in s], dtype=np.float64)
        assert np.all(np.abs(b - half - exact) <= 0.5 + 1e-9 * np.abs(exact)), li


def test_a_tight_input_range_buys_resolution(quantized):
    """A narrower declared box has smaller proven activation ranges: finer formats (or equal)
    and a smaller error bound than the full int16 box."""
    full, _ = quantized(5, (64, 64), "int16")
    tight, _ = quantized(5, (64, 64), "narrow")
    assert all(t >= f for t, f in zip(tight.act_frac, full.act_frac, strict=True))
    assert tight.act_frac != full.act_frac
    assert Q.error_bound(tight) < Q.error_bound(full)


@pytest.mark.parametrize(("n_obs", "hidden"), SIZES)
def test_reference_matches_an_independent_integer_evaluation(quantized, n_obs, hidden):
    q, x_cal = quantized(n_obs, hidden)
    m = q.model
    rng = np.random.default_rng(3)
    x = np.concatenate([x_cal, rng.integers(-32768, 32768, size=(2000, n_obs))]).astype(np.int16)
    _, z = emulate(m, x)
    a = np.minimum(np.abs(z), 32767)
    fb = m.tanh_frac_bits
    t0 = m.tanh_table[a >> fb].astype(np.int64)
    t1 = m.tanh_table[(a >> fb) + 1].astype(np.int64)
    y = t0 + (((t1 - t0) * (a & ((1 << fb) - 1)) + (1 << (fb - 1))) >> fb)
    y = np.where(z < 0, -y, y)
    out = (y * m.out_mul + (1 << (m.out_shift - 1))) >> m.out_shift
    out = np.clip(out, -m.out_max, m.out_max)
    np.testing.assert_array_equal(mlp.step_batch(m, x), out)


def _box_inputs(q, n: int, seed: int) -> np.ndarray:
    """The box corners and n uniform int16 inputs of q's declared box."""
    lo, hi = q.model.in_lo.astype(np.int64), q.model.in_hi.astype(np.int64)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.int64)
    rand = np.random.default_rng(seed).integers(lo, hi + 1, size=(n, len(lo)))
    return np.concatenate([corners, rand]).astype(np.int16)


@pytest.mark.parametrize(("n_obs", "hidden"), SIZES)
def test_fixed_vs_float_error_is_below_the_stated_bound_on_the_whole_box(quantized, n_obs, hidden):
    """Bound (quantize.error_bound): affine arithmetic of weight, bias and activation rounding
    per sub-box (export/affine.py), plus the tanh table error and output rounding, for every input of the declared box: checked on the calibration set and on the box's
    corners plus uniform samples (a seed the calibration does not use). For these sizes it
    must also be useful: < 5 % of the action range 2·dv_max."""
    q, x_cal = quantized(n_obs, hidden)
    bound = Q.error_bound(q)
    for x in (x_cal, _box_inputs(q, 20_000, seed=911)):
        err = np.abs(Q.fixed_minus_float(q, x))
        assert err.max() <= bound
    assert bound < 0.05 * 2 * q.dv_max
    # the output LSB alone forces an error of up to half an LSB: the bound cannot be below it
    assert bound >= 0.5 * q.opts.out_lsb


@pytest.mark.parametrize("box", BOXES)
def test_no_activation_of_the_box_leaves_its_format(quantized, box):
    """The formats hold every float activation of every input in the box (the premise of the
    bound): the proven ranges contain the sampled ones and fit the formats."""
    q, _ = quantized(5, (64, 64), box)
    acts = Q.float_forward(q.float_layers, _box_inputs(q, 20_000, seed=912).astype(np.float64))
    for li, a in enumerate(acts):
        seen = np.max(np.abs(a), axis=0)
        assert np.all(seen <= q.act_bound[li]), li
        if li < len(acts) - 1:
            assert np.max(q.act_bound[li]) <= 32767 * 2.0 ** -q.act_frac[li + 1], li


def test_the_calibration_maximum_alone_would_saturate(make_actor, in_lsb, rollouts):
    """Why the formats come from the box, not from the calibration set: with inputs narrowly
    calibrated inside a wide declared box, the box holds activations far beyond what was seen
    in calibration, and the error bound still holds there."""
    actor = make_actor(5, (64, 64), seed=3)
    calib = rollouts(4000, 5, seed=5)
    m, s = actor.obs_mean.double().numpy(), actor.obs_scale.double().numpy()
    q = Q.quantize(actor, in_lsb(5), calib, np.stack([m - 6 * s, m + 6 * s]), OPTS)
    x = _box_inputs(q, 20_000, seed=913)
    seen = [float(np.max(np.abs(a))) for a in Q.float_forward(q.float_layers, x)]
    assert seen[1] > 2 * q.act_max[1]  # the calibration maximum would have saturated
    assert np.max(np.abs(Q.fixed_minus_float(q, x))) <= Q.error_bound(q)


def test_sub_boxes_tighten_the_bound_and_stay_sound(make_actor, in_lsb, rollouts):
    """One box (plain interval propagation) and 4^5 sub-boxes both bound the sampled error;
    the sub-boxes never give a wider activation range."""
    actor = make_actor(5, (64, 64), seed=4)
    calib = rollouts(3000, 5, seed=6)
    one = Q.quantize(actor, in_lsb(5), calib, opts=Q.QuantOptions(max_sub_boxes=1))
    many = Q.quantize(actor, in_lsb(5), calib, opts=Q.QuantOptions(max_sub_boxes=1024))
    for a, b in zip(many.act_bound, one.act_bound, strict=True):
        assert np.all(a <= b * (1 + 1e-12))
    x = _box_inputs(one, 10_000, seed=914)
    for q in (one, many):
        assert np.max(np.abs(Q.fixed_minus_float(q, x))) <= Q.error_bound(q)


def test_auto_weight_scale_keeps_the_variant_with_the_smaller_error(quantized):
    q, _ = quantized(5, (64, 64))
    errs = q.variant_max_error
    assert set(errs) == {"per_layer", "per_channel"}
    assert errs[q.weight_scale] == min(errs.values())


@pytest.mark.parametrize(("n_obs", "hidden"), SIZES)
def test_weights_are_rounded_float_weights_in_an_even_padded_layout(quantized, n_obs, hidden):
    q, _ = quantized(n_obs, hidden)
    m = q.model
    for li, (w, _) in enumerate(q.float_layers):
        stride, n_out, n_in = int(m.stride[li]), int(m.sizes[li + 1]), int(m.sizes[li])
        assert stride % 2 == 0 and stride - n_in in (0, 1)
        rows = m.w[m.w_off[li] : m.w_off[li] + n_out * stride].reshape(n_out, stride)
        assert np.all(rows[:, n_in:] == 0)
        fw = np.array(q.weight_frac[li], dtype=np.float64)[:, None]
        assert np.all(np.abs(rows[:, :n_in] / np.exp2(fw) - w) <= np.exp2(-fw) / 2)


def test_tanh_table_error_and_symmetry():
    """Linear interpolation with step h errs by ≤ h²/8 · max|tanh''| (= 0.770); entries and the
    interpolation product round by ≤ 2^-16 each."""
    tab, fb = Q.tanh_table(12, 5)
    assert len(tab) == (32767 >> fb) + 2 == 257
    err = Q.tanh_max_error(tab, fb, 12)
    h = 2.0**-5
    assert err <= h * h / 8 * 0.7699 + 2 * 2.0**-16 + 1e-9
    codes = np.arange(-32768, 32768, 997)
    ys = np.array([mlp.tanh(tab, fb, int(z)) for z in codes])
    assert np.all(np.diff(ys) >= 0)  # monotone
    mirrored = np.array([mlp.tanh(tab, fb, int(-z)) for z in codes[1:]])
    np.testing.assert_array_equal(mirrored, -ys[1:])
    exact = np.tanh(codes * 2.0**-12) * 32768
    assert np.max(np.abs(ys - exact)) <= err * 32768 + 1e-6


@pytest.mark.parametrize(("dv_max", "out_lsb"), [(0.5, 2.0**-12), (1.0, 1e-3), (3.3, 2.0**-16)])
def test_output_scale_maps_full_tanh_to_dv_max(dv_max, out_lsb):
    mul, shift, out_max = Q.output_scale(dv_max, out_lsb)
    k = dv_max / out_lsb
    assert abs(mul * 2.0**-shift / (k / 32768) - 1) <= 2.0**-29
    assert out_max == math.floor(k)
    top = mlp.scale_output(mul, shift, out_max, 32767)
    assert abs(top - 32767 / 32768 * k) <= 1 and abs(top) <= out_max
    assert mlp.scale_output(mul, shift, out_max, -32768) == -out_max
    with pytest.raises(ParameterError, match="out_lsb"):
        Q.output_scale(dv_max, float("nan"))


def test_unsupported_layers_nan_weights_and_bad_shapes_are_named(make_actor, in_lsb, rollouts):
    calib = rollouts(100, 5, 0)
    actor = make_actor(5, (16, 16))
    actor.net[1] = nn.Sigmoid()
    with pytest.raises(ModelFileError, match=r"net\.1 \(Sigmoid\)"):
        Q.quantize(actor, in_lsb(5), calib)
    actor = make_actor(5, (16, 16))
    with torch.no_grad():
        actor.net[2].weight[3, 4] = float("nan")
    with pytest.raises(ModelFileError, match=r"net\.2 .*NaN"):
        Q.quantize(actor, in_lsb(5), calib)
    actor = make_actor(5, (16, 16))
    with pytest.raises(ParameterError, match="in_lsb needs 5 entries"):
        Q.quantize(actor, in_lsb(6), calib)
    with pytest.raises(ParameterError, match=r"calibration data must be \[N, 5\]"):
        Q.quantize(actor, in_lsb(5), calib[:, :4])
    bad = calib.copy()
    bad[7, 2] = np.inf
    with pytest.raises(ParameterError, match="NaN or infinite"):
        Q.quantize(actor, in_lsb(5), bad)
    with pytest.raises(ParameterError, match="in_range"):
        Q.quantize(actor, in_lsb(5), calib, in_range=np.zeros((2, 4)))


@pytest.mark.parametrize("bias", [-100.0, 100.0])
def test_dead_and_saturated_layers_still_quantize_within_the_bound(
    make_actor, in_lsb, rollouts, bias
):
    """A hidden layer that is all zero (or huge) on the calibration set: its bias must still fit
    int32 and its output format may not be finer than its accumulator."""
    actor = make_actor(5, (16, 16), seed=7)
    with torch.no_grad():
        actor.net[2].bias[:] = bias
    calib = rollouts(2000, 5, 2)
    q = Q.quantize(actor, in_lsb(5), calib)
    x = Q.quantize_inputs(calib, in_lsb(5), q.model.in_lo, q.model.in_hi)
    assert np.all(q.model.shift >= 0)
    assert np.max(np.abs(Q.fixed_minus_float(q, x))) <= Q.error_bound(q)
