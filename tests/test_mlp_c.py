"""C MLP runtime vs the integer reference: bit-exact, sanitizer-clean, warning-free builds."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pirlhfi.export import cbuild, codegen
from pirlhfi.export import quantize as Q
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.sim.fw_ref import qmath as qmath_mod

REPO = Path(__file__).resolve().parents[1]
OUT_LSB = 2.0**-12  # V per output LSB of the test models (finer than the export's 2^-10)
FW = REPO / "firmware_c"
SIZES = [(5, (16, 16)), (6, (32, 32)), (5, (64, 64)), (5, (128, 128))]
# cffi compiles its own wrapper with the same flags and that wrapper is not -Wpedantic clean;
# the warning-free checks of the firmware C use the Makefile builds below.
CFFI_FLAGS = ["-std=c99", "-O2", "-Wall", "-Werror=incompatible-pointer-types"]


@pytest.fixture(scope="module")
def built(make_actor, in_lsb, rollouts, cbuild_dir, tmp_path_factory):
    """(n_obs, hidden, narrowed) -> (Quantized, C module, generated dir, test inputs int16).

    narrowed: the declared input range is mean ± 3 scales instead of the full int16 range and
    weights may keep only 10 bits, which makes every layer int32-provable for these actors (the
    test inputs still cover the full int16 range: the clamp must keep the proof valid)."""
    cache = {}

    def get(n_obs, hidden, narrowed=False):
        key = (n_obs, hidden, narrowed)
        if key in cache:
            return cache[key]
        actor = make_actor(n_obs, hidden, seed=7)
        calib = rollouts(3000, n_obs, seed=2)
        lsb = in_lsb(n_obs)
        box, opts = None, Q.QuantOptions(out_lsb=OUT_LSB)
        if narrowed:
            m, s = actor.obs_mean.double().numpy(), actor.obs_scale.double().numpy()
            box = np.stack([m - 3 * s, m + 3 * s])
            opts = Q.QuantOptions(out_lsb=OUT_LSB, min_weight_bits=10)
        q = Q.quantize(actor, lsb, calib, in_range=box, opts=opts)
        gen = tmp_path_factory.mktemp(f"gen_{n_obs}_{hidden[0]}_{int(narrowed)}")
        for name, text in codegen.generate(q, "actor", "0" * 64, "test").items():
            (gen / name).write_text(text)
        mod = cbuild.build(
            f"mlp_{n_obs}_{hidden[0]}_{int(narrowed)}",
            [FW / "src" / "fw_mlp.c", gen / "actor_weights.c"],
            [FW / "include", gen],
            [FW / "include" / "fw_mlp.h", gen / "actor_weights.h"],
            cflags=CFFI_FLAGS,
            build_dir=cbuild_dir,
        )
        cache[key] = (q, mod, gen, make_inputs(q, rollouts, n_obs))
        return cache[key]

    return get


def make_inputs(q, rollouts, n_obs: int, n: int = 100_000) -> np.ndarray:
    """n int16 inputs: 40 % full-range random, 20 % edges, 40 % rollout states."""
    rng = np.random.default_rng(11)
    n_rand, n_edge = 2 * n // 5, n // 5
    rand = rng.integers(-32768, 32768, size=(n_rand, n_obs))
    lo, hi = q.model.in_lo.astype(np.int64), q.model.in_hi.astype(np.int64)
    edge_vals = np.array([-32768, -32767, -1, 0, 1, 32766, 32767])
    edge = rng.choice(edge_vals, size=(n_edge, n_obs))
    pick = rng.random((n_edge, n_obs))
    edge = np.where(pick < 0.25, lo, np.where(pick < 0.5, hi, edge))
    states = rollouts(n - n_rand - n_edge, n_obs, seed=5)
    roll = Q.quantize_inputs(states, np.array(q.in_lsb), lo, hi)
    return np.concatenate([rand, edge, roll]).astype(np.int16)


def run_c(mod, x: np.ndarray) -> np.ndarray:
    """fw_mlp_step on every row of x through cffi."""
    ffi, lib = mod.ffi, mod.lib
    m = ffi.addressof(lib.actor_model)
    scratch = ffi.new("int16_t[]", lib.ACTOR_SCRATCH_LEN)
    out = np.zeros((len(x), lib.ACTOR_N_OUT), dtype=np.int32)
    x = np.ascontiguousarray(x)
    step = lib.fw_mlp_step
    for k in range(len(x)):
        step(m, ffi.from_buffer("int16_t[]", x[k]), scratch, ffi.from_buffer("int32_t[]", out[k]))
    return out


@pytest.mark.parametrize(
    ("n_obs", "hidden", "narrowed"), [*((n, h, False) for n, h in SIZES), (6, (32, 32), True)]
)
def test_c_equals_the_integer_reference_on_every_input(built, n_obs, hidden, narrowed):
    q, mod, _, x = built(n_obs, hidden, narrowed)
    n = len(x) if hidden == (64, 64) else 20_000  # 1e5 for the paper's size
    x = x[np.random.default_rng(0).permutation(len(x))[:n]]
    got, want = run_c(mod, x), mlp.step_batch(q.model, x)
    assert np.unique(want).size > 100  # the inputs exercise the output range
    np.testing.assert_array_equal(got, want)


def test_validate_accepts_the_model_and_rejects_short_scratch(built):
    _, mod, _, _ = built(5, (64, 64))
    ffi, lib = mod.ffi, mod.lib
    m = ffi.addressof(lib.actor_model)
    assert lib.fw_mlp_validate(m, lib.ACTOR_SCRATCH_LEN) == lib.FW_MLP_OK
    assert lib.fw_mlp_validate(m, lib.ACTOR_SCRATCH_LEN - 1) == lib.FW_MLP_ERR_SCRATCH
    assert lib.fw_mlp_validate(ffi.NULL, 1000) == lib.FW_MLP_ERR_NULL
    assert lib.ACTOR_SCRATCH_LEN == mlp.scratch_len(np.array([5, 64, 64, 1]))


def _floor_shift(x, n):
    """The wrong rounding: plain floor shift."""
    x = np.int64(x)
    return x if n <= 0 else x >> np.int64(n)


def test_a_wrong_rounding_in_the_reference_is_caught(built, monkeypatch):
    q, mod, _, x = built(5, (16, 16))
    x = x[::100][:600]
    monkeypatch.setattr(mlp, "rshift_round", _floor_shift)
    monkeypatch.setattr(mlp, "layer", mlp.layer.py_func)
    monkeypatch.setattr(mlp, "tanh", mlp.tanh.py_func)
    monkeypatch.setattr(mlp, "scale_output", mlp.scale_output.py_func)
    monkeypatch.setattr(mlp, "clamp_input", mlp.clamp_input.py_func)
    scratch = np.zeros(mlp.scratch_len(q.model.sizes), dtype=np.int16)
    wrong = np.zeros((len(x), 1), dtype=np.int32)
    for k in range(len(x)):
        mlp.step.py_func(q.model, x[k], scratch, wrong[k])
    assert np.mean(wrong != run_c(mod, x)) > 0.2
    assert qmath_mod.rshift_round(-3, 1) == -1  # the real rule, untouched: round half up


@pytest.mark.parametrize("narrowed", [False, True])
def test_sanitized_build_runs_clean(built, tmp_path, narrowed):
    """ASan + UBSan on 1e5 inputs; narrowed: every layer accumulates in int32, so a signed
    overflow (an input beyond the declared range getting past the clamp) would be reported."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    q, _, gen, x = built(5, (64, 64), narrowed)
    assert not narrowed or not any(q.model.acc64)
    build = tmp_path / "build"
    cmd = ["make", "-s", "-C", str(FW), "host-sanitized", f"GEN_DIR={gen}", f"BUILD_DIR={build}"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    (tmp_path / "in.bin").write_bytes(x.astype("=i2").tobytes())
    res = subprocess.run(
        [str(build / "asan" / "mlp_driver"), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
        capture_output=True,
        text=True,
        env={
            "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
            "UBSAN_OPTIONS": "print_stacktrace=1",
        },
    )
    assert res.returncode == 0 and res.stderr == "", res.stderr
    out = np.frombuffer((tmp_path / "out.bin").read_bytes(), dtype="=i4").reshape(-1, 1)
    np.testing.assert_array_equal(out, mlp.step_batch(q.model, x))


@pytest.mark.parametrize("target", ["host", "cortex-m4"])
def test_builds_are_warning_free(built, tmp_path, target):
    compiler = "arm-none-eabi-gcc" if target == "cortex-m4" else "gcc"
    if shutil.which(compiler) is None or shutil.which("make") is None:
        pytest.skip(f"{compiler} or make is not installed (.ci/run installs gcc-arm-none-eabi)")
    _, _, gen, _ = built(6, (32, 32))  # odd and even strides
    build = tmp_path / "build"
    cmd = ["make", "-C", str(FW), target, f"GEN_DIR={gen}", f"BUILD_DIR={build}"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "warning" not in res.stderr.lower(), res.stderr
    sub = "m4" if target == "cortex-m4" else "host"
    isr = ("qmath", "pi", "bpf", "carrier", "demod", "observer", "transforms", "svpwm", "vh_law")
    isr_objs = {f"fw_{m}.o" for m in (*isr, "ctrl")}  # the controller ISR (helper H7)
    assert {p.name for p in (build / sub).glob("*.o")} == {"fw_mlp.o", "actor_weights.o"} | isr_objs
    assert "-Wconversion" in res.stdout and "-Werror" in res.stdout


def test_ubsan_reports_the_overflow_the_proof_excludes_once_the_clamp_is_removed(built, tmp_path):
    """The sanitizer test can fail: the same all-int32 model without its input clamp overflows."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    q, _, _, x = built(5, (64, 64), True)
    full = np.full(len(q.model.in_lo), 32767, dtype=np.int16)
    unclamped = dataclasses.replace(q, model=q.model._replace(in_lo=-full - 1, in_hi=full))
    gen = tmp_path / "gen"
    gen.mkdir()
    for name, text in codegen.generate(unclamped, "actor", "0" * 64, "no clamp").items():
        (gen / name).write_text(text)
    build = tmp_path / "build"
    cmd = ["make", "-s", "-C", str(FW), "host-sanitized", f"GEN_DIR={gen}", f"BUILD_DIR={build}"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    (tmp_path / "in.bin").write_bytes(x[:40_000].astype("=i2").tobytes())
    res = subprocess.run(
        [str(build / "asan" / "mlp_driver"), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
        capture_output=True,
        text=True,
    )
    assert res.returncode != 0 and "signed integer overflow" in res.stderr
