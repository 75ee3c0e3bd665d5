"""The export's stated C-vs-float bound holds on the whole declared input box: 10^5 uniform
int16 inputs of the box (a seed neither the calibration nor the export's own check uses),
integer reference (bit-exact with the C: tests/test_mlp_c.py, and checked here on a subset)
against onnxruntime on the exported actor.onnx, for the paper's 64-64 actor and a budget-sized
24-24 actor distilled from it (export/sizing.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from c_actor import c_actor_outputs

from pirlhfi.export import export_run, sizing
from pirlhfi.export.onnx_export import run_onnx
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.train.actor_io import load_model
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
    monkeypatch.setattr(quantize, "error_bound", lambda q: 1e-6)
    assert main(["export", str(tmp_path / "run"), "--out", str(tmp_path / "exp")]) == 1
    assert "error: check failed: C vs float" in capsys.readouterr().err
    man = json.loads((tmp_path / "exp" / "manifest.json").read_text())
    assert man["fixed_vs_float"]["box_samples"]["pass"] is False
    assert export_run.bound_failure(man) is not None
