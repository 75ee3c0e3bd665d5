"""The export's stated C-vs-float bound holds on the whole declared input box: 10^5 uniform
int16 inputs of the box (a seed neither the calibration nor the export's own check uses),
integer reference (bit-exact with the C: tests/test_mlp_c.py, and checked here on a subset)
against onnxruntime on the exported actor.onnx, for the paper's 64-64 actor and a budget-sized
24-24 actor distilled from it (export/sizing.py).

The proven bound (quantize.error_bound, export/affine.py) on actors that stress each of its
terms: never below the worst error found by box corners, uniform samples, gradient ascent on
the smooth part of the error and an integer hill climb from the worst points (sound); within
5 × the sampled maximum on a trained-like 6-64-64-1 actor and a small one (useful)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from c_actor import c_actor_outputs

from pirlhfi.export import affine, export_run, sizing, worst_case
from pirlhfi.export import quantize as Q
from pirlhfi.export.onnx_export import run_onnx
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.train.actor_io import load_actor, load_model
from pirlhfi.verify import cbuild

SEED = 27_182  # box samples of this test: not the calibration's, not the export's (seed + 1)
N = 100_000


@pytest.fixture(scope="module", params=[(64, 64), (24, 24)], ids=["64-64", "24-24 budget"])
def export_dir(request, make_actor, rollouts, tmp_path_factory) -> Path:
    """An export (firmware LSBs, calibration on rollout states) of the 64-64 actor or of the
    24-24 student distilled from it."""
    tmp = tmp_path_factory.mktemp("box")
    teacher = make_actor(6, (64, 64), seed=11)
    states = rollouts(4000, 6, seed=12)
    actor = teacher
    if request.param != (64, 64):
        actor, _ = sizing.distil(teacher, request.param, states, steps=300, seed=0)
    export_run.save_actor(actor, tmp / "run")
    np.save(tmp / "states.npy", states)
    export_run.export(tmp / "run", tmp / "exp", calib=tmp / "states.npy")
    return tmp / "exp"


def _box(man: dict, n: int, seed: int) -> np.ndarray:
    lo, hi = (np.array(v, dtype=np.int64) for v in man["input"]["range_lsb"])
    return np.random.default_rng(seed).integers(lo, hi + 1, size=(n, len(lo))).astype(np.int16)


def test_uniform_box_samples_stay_within_the_stated_bound(export_dir: Path) -> None:
    man = json.loads((export_dir / "manifest.json").read_text())
    model, out_lsb, _ = load_model(export_dir)
    x = _box(man, N, SEED)
    fixed = mlp.step_batch(model, x).astype(np.float64) * out_lsb
    ort = run_onnx(
        export_dir / "actor.onnx", x.astype(np.float64) * np.array(man["input"]["lsb_SI"])
    )
    err = np.abs(fixed - ort)
    bound = man["fixed_vs_float"]["bound_V"]
    assert err.max() <= bound
    assert err.max() >= 0.5 * out_lsb  # the comparison sees the quantization at all
    assert "every int16 input inside input.range_lsb" in man["fixed_vs_float"]["bound_covers"]


def test_the_exported_c_is_the_integer_reference_on_box_samples(export_dir, cbuild_dir) -> None:
    """Ties the C itself in: the export folder's own sources on 2,000 of the box samples."""
    man = json.loads((export_dir / "manifest.json").read_text())
    mod = cbuild.build(
        f"box_{man['model_sha256'][:8]}",
        [export_dir / "fw_mlp.c", export_dir / "actor_weights.c"],
        [export_dir],
        [export_dir / n for n in ("fw_types.h", "fw_mlp.h", "actor_weights.h")],
        build_dir=cbuild_dir,
    )
    x = np.ascontiguousarray(_box(man, 2000, SEED + 1))
    got = c_actor_outputs(mod, x)
    model, _, _ = load_model(export_dir)
    np.testing.assert_array_equal(got, mlp.step_batch(model, x))


def test_an_export_whose_samples_exceed_its_bound_exits_1(
    make_actor, tmp_path, capsys, monkeypatch
):
    """The check can fail: with the bound replaced by one below a single output LSB, the box
    samples exceed it; `pirlhfi export` still writes the files, says so and exits 1."""
    from pirlhfi.cli import main
    from pirlhfi.export import quantize

    export_run.save_actor(make_actor(6, (16, 16), seed=2), tmp_path / "run")
    monkeypatch.setattr(quantize, "error_bound", lambda q, found_V: 1e-6)
    assert main(["export", str(tmp_path / "run"), "--out", str(tmp_path / "exp")]) == 1
    assert "error: check failed: C vs float" in capsys.readouterr().err
    man = json.loads((tmp_path / "exp" / "manifest.json").read_text())
    assert man["fixed_vs_float"]["box_samples"]["pass"] is False
    assert export_run.bound_failure(man) is not None


# the committed quick-pipeline float actor (6-64-64-1, trained), exported with its defaults
TRAINED = Path(__file__).resolve().parents[1] / "docs" / "results" / "pil" / "quick_pirl_s0"
# weight spread of a trained actor over torch's default initialization's (std 0.24, 0.072,
# 0.072 per layer): a random actor that acts with a trained one's gains. The gains are the
# older delta-mode actor's (std 0.27, 0.10, 0.19); the current one's (0.26, 0.095, 0.18) are
# within 8 % of them
TRAINED_GAIN = (1.15, 1.4, 2.65)
INT16_BOX = "int16"
DYADIC = "dyadic"  # every weight and bias a multiple of 2^-4: layers 2.. quantize exactly
# name: (n_obs, hidden, weight gains or DYADIC, options, declared box); each stresses one term
CASES = {
    "16-16": (5, (16, 16), None, {}, None),
    "coarse tanh table": (5, (8,), None, {"tanh_step_log2": 1, "out_lsb": 2.0**-14}, None),
    "coarse output LSB": (5, (24, 24), None, {"out_lsb": 2.0**-5}, None),
    "fine output, int16 box": (5, (32, 32), None, {"out_lsb": 2.0**-16}, INT16_BOX),
    "rounding only, int16 box": (5, (8, 8), DYADIC, {"out_lsb": 2.0**-16}, INT16_BOX),
    "per-layer weights": (6, (32, 32), None, {"weight_scale": "per_layer"}, None),
    "root zonotope only": (6, (64, 64), TRAINED_GAIN, {"bound_boxes": 1}, None),
    "trained gains 64-64": (6, (64, 64), TRAINED_GAIN, {"bound_boxes": 1024}, None),
    "realistic 64-64": (6, (64, 64), None, {}, None),
}


@pytest.fixture(scope="module")
def case(request, make_actor, in_lsb, rollouts):
    """(Quantized, its proven bound in V, the largest error the export's search finds in V) for
    CASES[request.param] (calibration: rollouts), or for the committed trained actor as
    `pirlhfi export` quantizes it ("trained"); the bound as the export computes it, stopped
    within quantize.BOUND_OVER_FOUND of the search's maximum."""
    if request.param == "trained":
        actor, _ = load_actor(TRAINED)
        states = export_run.synthetic_states(actor, export_run.N_SYNTHETIC, 0)
        q = Q.quantize(actor, export_run.default_in_lsb(actor), states)
        return _bound_as_exported(q)
    n_obs, hidden, gains, opts, box = CASES[request.param]
    actor = make_actor(n_obs, hidden, seed=n_obs + len(hidden))
    with torch.no_grad():
        for k, lin in enumerate(actor.net[::2]):
            if gains == DYADIC:
                for t in (lin.weight, lin.bias):
                    t.copy_(torch.round(t * 16.0) / 16.0)
            elif gains is not None:
                lin.weight.mul_(gains[k])
    lsb = in_lsb(n_obs)
    full = np.stack([np.full(n_obs, -32768.0), np.full(n_obs, 32767.0)]) * lsb
    in_range = full if box == INT16_BOX else None
    q = Q.quantize(actor, lsb, rollouts(4000, n_obs, seed=5), in_range, Q.QuantOptions(**opts))
    return _bound_as_exported(q)


def _bound_as_exported(q):
    """(q, its proven bound, the search's maximum) as export_run._write_export computes them."""
    _, found = worst_case.worst_inputs(q, _uniform(q, export_run.N_BOX, seed=SEED + 1), SEED)
    found_v = float(found.max())
    return q, Q.error_bound(q, found_v), found_v


def _uniform(q, n: int, seed: int) -> np.ndarray:
    lo, hi = q.model.in_lo.astype(np.int64), q.model.in_hi.astype(np.int64)
    return np.random.default_rng(seed).integers(lo, hi + 1, size=(n, len(lo)))


def _error(q, x: np.ndarray) -> np.ndarray:
    """|C − float| (V) per input (the integer reference is bit-exact with the C)."""
    return np.abs(Q.fixed_minus_float(q, np.asarray(x, dtype=np.int16))).max(axis=1)


def _gradient_ascent(q, x0: np.ndarray, steps: int = 40) -> np.ndarray:
    """Every iterate of signed-gradient ascent on |tanh(ẑ) − tanh(z)| with ẑ the network of
    the quantized weights without activation rounding (the smooth part of the error), from
    the integer inputs x0, step from 1/8 of the box down to 1 LSB, rounded into the box."""
    lo, hi = q.model.in_lo.astype(np.float64), q.model.in_hi.astype(np.float64)
    nets = [[(torch.from_numpy(w), torch.from_numpy(b)) for w, b in pairs] for pairs in (
        q.float_layers,
        [(lay.wq, lay.bq) for lay in Q.bound_layers(q)],
    )]  # fmt: skip

    def z(net, x):
        for k, (w, b) in enumerate(net):
            x = x @ w.T + b
            x = torch.relu(x) if k < len(net) - 1 else x
        return x

    x = torch.tensor(x0, dtype=torch.float64)
    seen = []
    for step in np.geomspace((hi - lo).max() / 8, 1.0, steps):
        x.requires_grad_(True)
        gap = (torch.tanh(z(nets[1], x)) - torch.tanh(z(nets[0], x))).abs().sum()
        (grad,) = torch.autograd.grad(gap, x)
        with torch.no_grad():
            x = x + torch.from_numpy(np.minimum(step, hi - lo)) * torch.sign(grad)
            x = torch.round(torch.clamp(x, torch.from_numpy(lo), torch.from_numpy(hi)))
        seen.append(x.numpy().astype(np.int64))
    return np.concatenate(seen)


def _hill_climb(q, x: np.ndarray, rounds: int = 30, seed: int = 0) -> np.ndarray:
    """The inputs x after an integer hill climb on the true |C − float|: random moves of
    64, 16, 4 and 1 LSB per entry, kept where the error grows."""
    lo, hi = q.model.in_lo.astype(np.int64), q.model.in_hi.astype(np.int64)
    rng = np.random.default_rng(seed)
    err = _error(q, x)
    for r in range(rounds):
        size = (64, 16, 4, 1)[4 * r // rounds]
        y = np.clip(x + rng.integers(-size, size + 1, size=x.shape), lo, hi)
        e = _error(q, y)
        better = e > err
        x, err = np.where(better[:, None], y, x), np.where(better, e, err)
    return x


def _worst_error(q) -> float:
    """The largest |C − float| (V) found: box corners, 50,000 uniform samples, gradient ascent
    from the 64 worst of them and 64 others, then a hill climb from the 256 worst points."""
    lo, hi = q.model.in_lo.astype(np.int64), q.model.in_hi.astype(np.int64)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.int64)
    x = np.concatenate([corners, _uniform(q, 50_000, seed=SEED + 2)])
    err = _error(q, x)
    starts = np.concatenate([x[np.argsort(-err)[:64]], x[-64:]])
    x = np.concatenate([x, _gradient_ascent(q, starts)])
    err = _error(q, x)
    worst = x[np.argsort(-err)[:256]]
    return float(max(err.max(), _error(q, _hill_climb(q, worst)).max()))


@pytest.mark.parametrize("case", [*CASES, "trained"], indirect=True)
def test_no_input_found_exceeds_the_proven_bound(case):
    q, bound, found = case
    assert max(_worst_error(q), found) <= bound


@pytest.mark.parametrize("case", ["trained", "realistic 64-64", "16-16"], indirect=True)
def test_the_proven_bound_is_within_5x_of_the_measured_maximum(case):
    """Against what the export measures: the larger of 10^5 uniform inputs of the box and the
    worst-case search (export/worst_case.py); the committed trained actor (6-64-64-1, target
    mode, 1.75 V: 8.2 x the uniform maximum at the former 8,192 sub-boxes without the search), a
    random one of its size and a small one."""
    q, bound, found = case
    uniform = float(_error(q, _uniform(q, N, seed=SEED + 3)).max())
    assert bound <= 5.0 * max(uniform, found)


@pytest.mark.parametrize("case", ["trained"], indirect=True)
def test_the_search_finds_more_than_uniform_samples_on_the_trained_actor(case):
    """The search is what makes the 5 x hold: on the trained actor its maximum exceeds that of
    10^5 uniform samples (6.15 vs 3.75 mV when written; the bound is 24.6 mV, 4.0 x)."""
    q, _, found = case
    assert found > 1.3 * float(_error(q, _uniform(q, N, seed=SEED + 3)).max())


def _tiny_twin(seed: int, frac_w: int, frac_a: int):
    """A random 2-6-6-1 network (weights of order 1) and its twin with weights and biases
    rounded to Q(frac_w) and every activation requantized to Q(frac_a), as affine.Layer."""
    rng = np.random.default_rng(seed)
    layers = []
    for k, (n_in, n_out) in enumerate([(2, 6), (6, 6), (6, 1)]):
        w, b = rng.normal(0, 1 / n_in**0.5, (n_out, n_in)), rng.normal(0, 0.3, n_out)
        if k == 0:
            w = w / 16.0  # inputs up to ±40 LSB
        fw = frac_w + (4 if k == 0 else 0)
        wq, bq = np.round(w * 2.0**fw) / 2.0**fw, np.round(b * 2.0**fw) / 2.0**fw
        half = np.full(n_out, 2.0 ** -(frac_a + 1))
        layers.append(affine.Layer(w, b, wq, bq, half, 32767 * 2.0**-frac_a, k < 2, 0 * b))
    return layers


def _tiny_gap(layers, frac_a: int, x: np.ndarray) -> np.ndarray:
    """|tanh(ẑ) − tanh(z)| of the twin (round half up, sat16, ReLU) and the float network."""
    a, ah = x, x
    for lay in layers:
        p, ph = a @ lay.w.T + lay.b, ah @ lay.wq.T + lay.bq
        ph = np.clip(np.floor(ph * 2.0**frac_a + 0.5), -32768, 32767) * 2.0**-frac_a
        a, ah = (np.maximum(p, 0), np.maximum(ph, 0)) if lay.relu else (p, ph)
    return np.abs(np.tanh(np.clip(ah, -8.0, 32767 / 4096)) - np.tanh(a))[:, 0]


@pytest.mark.parametrize(("frac_w", "frac_a"), [(6, 12), (12, 6), (8, 8)])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_affine_bound_holds_on_every_point_of_a_small_box(seed, frac_w, frac_a):
    """export/affine.py against exhaustive evaluation: every integer input of [−40, 40]² of a
    tiny network whose error is dominated by weight rounding (Q6), by activation rounding
    (Q6) or by both; the bound holds at every budget and is within 2 × the true maximum at
    the default one."""
    layers = _tiny_twin(seed, frac_w, frac_a)
    x = np.array(list(itertools.product(range(-40, 41), repeat=2)), dtype=np.float64)
    worst = float(_tiny_gap(layers, frac_a, x).max())
    lim = (-8.0, 32767 / 4096)
    bounds = [
        affine.tanh_gap_bound(layers, [-40, -40], [40, 40], lim, n, 0.0) for n in (1, 64, 8192)
    ]
    assert all(b >= worst for b in bounds)
    assert bounds[-1] <= 2.0 * worst
