"""C MLP runtime vs the integer reference: bit-exact, sanitizer-clean, warning-free builds."""

from __future__ import annotations

import dataclasses
import itertools
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pirlhfi.export import codegen
from pirlhfi.export import quantize as Q
from pirlhfi.sim.fw_ref import mlp, status
from pirlhfi.sim.fw_ref import qmath as qmath_mod
from pirlhfi.verify import cbuild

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
            [FW / "include" / "fw_types.h", FW / "include" / "fw_mlp.h", gen / "actor_weights.h"],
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
    assert lib.fw_mlp_validate(m, lib.ACTOR_SCRATCH_LEN) == lib.FW_OK
    assert lib.fw_mlp_validate(m, lib.ACTOR_SCRATCH_LEN - 1) == lib.FW_ERR_MLP_SCRATCH
    assert lib.fw_mlp_validate(ffi.NULL, 1000) == lib.FW_ERR_MLP_NULL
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
    isr += ("cordic", "startup", "emf", "handover", "lockloss", "sqdemod", "fault")
    isr_objs = {f"fw_{m}.o" for m in (*isr, "ctrl")}  # the controller ISR (helper H7)
    assert {p.name for p in (build / sub).glob("*.o")} == {"fw_mlp.o", "actor_weights.o"} | isr_objs
    assert "-Wconversion" in res.stdout and "-Werror" in res.stdout


def test_ubsan_reports_the_overflow_the_proof_excludes_once_the_clamp_is_removed(
    make_actor, in_lsb, rollouts, tmp_path
):
    """The sanitizer test can fail: a model whose layer 1 is proven int32 over its declared
    box (mean ± 1 scale) overflows int32 once the input clamp is widened to the int16 range
    (precondition: the int64 emulation of those inputs exceeds int32 in layer 1)."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    actor = make_actor(5, (64, 64), seed=7)
    m, s = actor.obs_mean.double().numpy(), actor.obs_scale.double().numpy()
    box = np.stack([m - s, m + s])
    opts = Q.QuantOptions(weight_scale="per_channel")  # every row keeps 15 weight bits
    q = Q.quantize(actor, in_lsb(5), rollouts(3000, 5, seed=2), in_range=box, opts=opts)
    assert q.proof[0].acc_bits == 32
    full = np.full(len(q.model.in_lo), 32767, dtype=np.int16)
    unclamped = dataclasses.replace(q, model=q.model._replace(in_lo=-full - 1, in_hi=full))
    corners = np.array(list(itertools.product((-32768, 32767), repeat=5)))
    rand = np.random.default_rng(0).integers(-32768, 32768, size=(40_000, 5))
    x = np.concatenate([corners, rand]).astype(np.int16)
    w1, b1, _ = Q._layer_arrays(q.model, 0)
    assert np.max(np.abs(x.astype(np.int64) @ w1.T + b1)) > (1 << 31) - 1
    gen = tmp_path / "gen"
    gen.mkdir()
    for name, text in codegen.generate(unclamped, "actor", "0" * 64, "no clamp").items():
        (gen / name).write_text(text)
    build = tmp_path / "build"
    cmd = ["make", "-s", "-C", str(FW), "host-sanitized", f"GEN_DIR={gen}", f"BUILD_DIR={build}"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    (tmp_path / "in.bin").write_bytes(x.astype("=i2").tobytes())
    res = subprocess.run(
        [str(build / "asan" / "mlp_driver"), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
        capture_output=True,
        text=True,
    )
    assert res.returncode != 0 and "signed integer overflow" in res.stderr


# ---- fw_mlp_validate == mlp.validate, and fw_ctrl_init == ctrl.init with the actor -------------


def c_model(ffi, m: mlp.MlpModel):
    """A C fw_mlp_model_t of the Python model m by the twin mapping of mlp.validate's docstring
    (the weights of well-formed layers in the C's block-interleaved layout): an empty array is
    a NULL pointer (the four per-layer arrays are ``layers``), the C scalars
    come from the arrays (n_in sizes[0], n_out sizes[-1], widest max(sizes), layer l's
    n_in/n_out sizes[l]/sizes[l + 1], tanh_len len(tanh_table), relu on all but the last layer).
    Returns (pointer, the cffi buffers it points into: keep them alive while it is used)."""
    keep = []

    def buf(ctype, a):
        if len(a) == 0:
            return ffi.NULL
        keep.append(ffi.new(f"{ctype}[]", [int(v) for v in a]))
        return keep[-1]

    sizes = [int(v) for v in m.sizes]
    n_layers = max(len(sizes) - 1, 0)
    w = m.w
    if len(m.stride) == n_layers and len(m.w_off) == n_layers and n_layers > 0:
        spans = [(int(m.w_off[k]), sizes[k + 1], int(m.stride[k])) for k in range(n_layers)]
        if all(o + n * s <= len(w) and s % 2 == 0 for o, n, s in spans):
            w = w.copy()  # the C layout: rows block-interleaved (mlp.interleave_rows)
            for o, n, s in spans:
                w[o : o + n * s] = mlp.interleave_rows(m.w[o : o + n * s], n, s)
    w, b, shift = buf("int16_t", w), buf("int32_t", m.b), buf("uint_least8_t", m.shift)
    layers = ffi.NULL
    if all(len(a) for a in (m.stride, m.w_off, m.b_off, m.acc64)):
        layers = ffi.new("fw_mlp_layer_t[]", max(n_layers, 1))
        keep.append(layers)
        for k in range(n_layers):
            L = layers[k]
            L.n_in, L.n_out, L.stride = sizes[k], sizes[k + 1], int(m.stride[k])
            L.acc64, L.relu = int(m.acc64[k]), int(k < n_layers - 1)
            L.w = w if w == ffi.NULL else w + int(m.w_off[k])
            L.b = b if b == ffi.NULL else b + int(m.b_off[k])
            L.shift = shift if shift == ffi.NULL else shift + int(m.b_off[k])
    p = ffi.new("fw_mlp_model_t *")
    p.n_layers, p.layers = n_layers, layers
    p.n_in, p.n_out, p.widest = sizes[0], sizes[-1], max(sizes)
    p.in_lo, p.in_hi = buf("int16_t", m.in_lo), buf("int16_t", m.in_hi)
    p.tanh_table, p.tanh_len = buf("int16_t", m.tanh_table), len(m.tanh_table)
    p.tanh_frac_bits, p.out_shift = m.tanh_frac_bits, m.out_shift
    p.out_mul, p.out_max = m.out_mul, m.out_max
    return p, keep


def _with(m: mlp.MlpModel, **arrays) -> mlp.MlpModel:
    """m with some arrays replaced by a modified copy: name=function(copy of the array)."""
    out = {}
    for name, f in arrays.items():
        a = getattr(m, name).copy()
        out[name] = f(a)
    return m._replace(**out)


def _set(k, v):
    def f(a):
        a[k] = v
        return a

    return f


def broken_models(m: mlp.MlpModel) -> list[tuple[str, mlp.MlpModel]]:
    """Deliberately broken copies of a valid quantized model, each breaking one rule of
    fw_mlp_validate in a way both sides can represent (see c_model)."""
    empty = {k: a[:0] for k, a in m._asdict().items() if isinstance(a, np.ndarray)}
    lo, hi = int(m.in_lo[2]), int(m.in_hi[2])
    assert lo < hi
    return [
        ("no model", mlp.EMPTY),
        ("no layers", m._replace(stride=empty["stride"])),
        ("no in_lo", m._replace(in_lo=empty["in_lo"])),
        ("no in_hi", m._replace(in_hi=empty["in_hi"])),
        ("no tanh table", m._replace(tanh_table=empty["tanh_table"])),
        ("no weights", m._replace(w=empty["w"])),
        ("no biases", m._replace(b=empty["b"])),
        ("no shifts", m._replace(shift=empty["shift"])),
        ("no inputs", _with(m, sizes=_set(0, 0))),
        ("a zero-width layer", _with(m, sizes=_set(1, 0))),
        ("a layer wider than the next stride", _with(m, sizes=_set(1, int(m.sizes[1]) + 1))),
        ("odd stride", _with(m, stride=_set(1, int(m.stride[1]) + 1))),
        ("stride below n_in", _with(m, stride=_set(1, int(m.stride[1]) - 2))),
        ("a row shift of 63", _with(m, shift=_set(3, 63))),
        ("an input range lo > hi", _with(m, in_lo=_set(2, hi), in_hi=_set(2, lo))),
        ("out_max < 0", m._replace(out_max=-1)),
        ("out_shift 0", m._replace(out_shift=0)),
        ("out_shift 63", m._replace(out_shift=63)),
        ("tanh_frac_bits 0", m._replace(tanh_frac_bits=0)),
        ("tanh_frac_bits 16", m._replace(tanh_frac_bits=16)),
        ("tanh table one short", _with(m, tanh_table=lambda a: a[:-1])),
        ("tanh table for other frac bits", m._replace(tanh_frac_bits=m.tanh_frac_bits + 1)),
    ]


@pytest.fixture(scope="module")
def ctrl_mod(cbuild_dir):
    from pirlhfi.verify.c_controller import build_ctrl

    return build_ctrl(cbuild_dir)


@pytest.fixture(scope="module")
def valid_models(built):
    """Quantized models of three sizes (odd and even strides, up to the controller's width)."""
    return [built(n, h)[0].model for n, h in ((5, (16, 16)), (6, (32, 32)), (5, (64, 64)))]


def test_c_model_of_the_twin_mapping_is_the_generated_one(built, ctrl_mod):
    """c_model (the test's Python -> C mapping) gives the struct the exporter generates, and
    mlp_model_from_c reads it back into the same Python model."""
    from pirlhfi.verify.c_controller import mlp_model_from_c

    q, mod, _, _ = built(6, (32, 32))
    gen = mod.lib.actor_model
    p, _keep = c_model(mod.ffi, q.model)
    for f in ("n_layers", "n_in", "n_out", "widest", "tanh_len", "tanh_frac_bits"):
        assert getattr(p[0], f) == getattr(gen, f), f
    for f in ("out_shift", "out_mul", "out_max"):
        assert getattr(p[0], f) == getattr(gen, f), f
    for k in range(gen.n_layers):
        for f in ("n_in", "n_out", "stride", "acc64", "relu"):
            assert getattr(p[0].layers[k], f) == getattr(gen.layers[k], f), (k, f)
    p, _keep = c_model(ctrl_mod.ffi, q.model)
    back = mlp_model_from_c(ctrl_mod, p)
    for name, v in q.model._asdict().items():
        np.testing.assert_array_equal(getattr(back, name), v, err_msg=name)


def test_c_and_python_validate_agree_on_valid_and_broken_models(ctrl_mod, valid_models):
    """fw_mlp_validate and mlp.validate return the same status on valid models (with the exact
    and a short scratch) and on broken copies covering every FW_ERR_MLP_* code."""
    ffi, lib = ctrl_mod.ffi, ctrl_mod.lib
    assert lib.fw_mlp_validate(ffi.NULL, 1000) == mlp.validate(mlp.EMPTY, 1000)
    seen = set()
    for m in valid_models:
        need = mlp.scratch_len(m.sizes)
        p, _keep = c_model(ffi, m)
        for scratch in (need, need + 7, need - 1, 0):
            st = mlp.validate(m, scratch)
            assert lib.fw_mlp_validate(p, scratch) == st, scratch
            assert (st == status.OK) == (scratch >= need)
            seen.add(int(st))
        for what, bad in broken_models(m):
            p, _keep = c_model(ffi, bad)
            st = mlp.validate(bad, need)
            assert lib.fw_mlp_validate(p, need) == st, what
            assert st != status.OK, what
            seen.add(int(st))
    mlp_codes = {v for k, v in vars(status).items() if k.startswith("ERR_MLP_")}
    assert seen == {status.OK} | mlp_codes  # the set reaches every code


def test_python_validate_rejects_every_truncated_array(valid_models):
    """The Python-only checks (array lengths the C takes from its scalars): no array of a valid
    model can lose its last entry and still pass (mlp.step does not check bounds)."""
    m = valid_models[1]
    need = mlp.scratch_len(m.sizes)
    for name in m._fields:
        if isinstance(getattr(m, name), np.ndarray):
            short = m._replace(**{name: getattr(m, name)[:-1]})
            assert mlp.validate(short, need) != status.OK, name
    shifted = m._replace(w_off=m.w_off + 1)  # the last layer's rows end past w
    assert mlp.validate_where(shifted, need) == (status.ERR_MLP_SHAPE, mlp.FIELDS.index("w_off"))


def test_ctrl_init_with_the_actor_agrees_and_rejects_invalid_models(ctrl_mod, valid_models, built):
    """fw_ctrl_init and ctrl.init (policy actor) give the same status and state for valid and
    broken models; a model that fails validate with the state's scratch never passes init."""
    from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
    from pirlhfi.sim.fw_ref import ctrl
    from pirlhfi.sim.params import SimPars

    ffi, lib = ctrl_mod.ffi, ctrl_mod.lib
    cfg = build_cfg(CtrlPars(policy="actor"), SimPars(), 1)
    pc = ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
    wide = built(5, (128, 128))[0].model  # valid, but wider than the state's scratch
    cases = [(f"valid {m.sizes.tolist()}", m) for m in [*valid_models, wide]]
    cases += [(w, b) for m in valid_models[:1] for w, b in broken_models(m)]
    codes = set()
    for what, m in cases:
        sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
        sc = np.zeros(1, dtype=ctrl.ctrl_state_t)
        p, _keep = c_model(ffi, m)
        st_c = lib.fw_ctrl_init(ffi.from_buffer("fw_ctrl_state_t *", sc, True), pc, p)
        assert st_c == ctrl.init(sg[0], cfg[0], m), what
        assert sg.tobytes() == sc.tobytes(), what
        valid = mlp.validate(m, 2 * ctrl.MLP_MAX_WIDTH) == status.OK
        assert valid or st_c == status.ERR_ACTOR, what
        assert lib.fw_ctrl_actor_ok(p) == int(ctrl.actor_ok(m)), what
        codes.add(int(st_c))
    assert codes == {status.OK, status.ERR_ACTOR}


def test_weight_layout_of_codegen_is_the_c_index(built) -> None:
    """mlp.interleave_rows puts w[r][j] where the C's fw_mlp_w_index says it is (every
    row of full and short last blocks, both strides), and deinterleave_rows undoes it."""
    _, mod, _, _ = built(5, (16, 16))
    ffi, lib = mod.ffi, mod.lib
    L = ffi.new("fw_mlp_layer_t *")
    for n_out, stride in ((1, 6), (3, 2), (4, 6), (9, 64), (15, 20)):
        w = np.arange(n_out * stride, dtype=np.int16)
        packed = mlp.interleave_rows(w, n_out, stride)
        assert sorted(packed.tolist()) == w.tolist()  # a permutation
        L.n_out, L.stride = n_out, stride
        for r in range(n_out):
            for j in range(stride):
                assert packed[lib.fw_mlp_w_index(L, r, j)] == w[r * stride + j], (n_out, r, j)
        np.testing.assert_array_equal(mlp.deinterleave_rows(packed, n_out, stride), w)
