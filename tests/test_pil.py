"""The PIL harness: cross build, ELF loading, AAPCS calls in Unicorn, bit-exact results."""

from __future__ import annotations

import itertools
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from contracts import contract

from pirlhfi.export import random_actor
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.verify import pil_actor
from pirlhfi.verify.firmware import firmware_dir
from pirlhfi.verify.pil import Pil, PilError, cross_build, read_elf, variant_flags

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None, reason="arm-none-eabi-gcc not installed"
)

HERE = Path(__file__).parent / "pil_c"


@pytest.fixture(scope="module")
def image(tmp_path_factory: pytest.TempPathFactory):
    return cross_build([HERE / "pil_dot.c", HERE / "pil_data.c"], tmp_path_factory.mktemp("pil"))


def test_symbols_agree_with_nm(image) -> None:
    out = subprocess.run(
        ["arm-none-eabi-nm", str(image.elf)], capture_output=True, text=True, check=True
    ).stdout
    nm = {name: int(addr, 16) for addr, _t, name in (ln.split() for ln in out.splitlines())}
    symbols = read_elf(image.elf).symbols
    for name in ("pil_dot_q12", "pil_data_next", "pil_init", "pil_halt", "_estack"):
        assert symbols[name][0] == nm[name]


def test_sizes_cover_the_loaded_segments(image) -> None:
    """flash of the ELF = bytes the harness loads; objects add up to no more than the ELF."""
    elf = read_elf(image.elf)
    loaded = sum(len(data) for _addr, data, _memsz in elf.segments)
    total = image.sizes["pil.elf"]
    assert total["flash"] == loaded
    objects = [v for k, v in image.sizes.items() if k.endswith(".o")]
    assert len(objects) == 3  # two test sources + startup
    assert sum(o["flash"] for o in objects) <= total["flash"]
    assert total["ram"] == sum(o["ram"] for o in objects) == 4 + 16


def test_data_copied_and_bss_zeroed(image) -> None:
    pil = Pil(image.elf)
    assert [pil.call("pil_data_next")[0] for _ in range(3)] == [41, 43, 45]


def test_stack_arguments(image) -> None:
    pil = Pil(image.elf)
    args = (1, -2, 30, 400, -5000, 60000)
    r0, _ = pil.call("pil_data_sum6", *args)
    assert np.uint32(r0).view(np.int32) == sum(k * v for k, v in enumerate(args, start=1))


def test_dot_bit_exact_on_10k_inputs(image) -> None:
    """ARM result = numpy int64 reference (round half up, saturate) on random and edge inputs."""
    pil = Pil(image.elf)
    rng = np.random.default_rng(5)
    n_max = 64
    a_addr, b_addr, out_addr = pil.alloc(2 * n_max), pil.alloc(2 * n_max), pil.alloc(4)
    edges = np.array([-32768, -32767, -1, 0, 1, 32767], dtype=np.int16)
    mismatches = 0
    saturated = 0
    for k in range(10_000):
        n = int(rng.integers(1, n_max + 1))
        pool = edges if k % 4 == 0 else None
        if pool is not None:
            a, b = rng.choice(pool, n), rng.choice(pool, n)
        else:
            a = rng.integers(-32768, 32768, n).astype(np.int16)
            b = rng.integers(-32768, 32768, n).astype(np.int16)
        pil.write(a_addr, a)
        pil.write(b_addr, b)
        r0, _ = pil.call("pil_dot_q12", a_addr, b_addr, n, out_addr)
        acc = int(np.dot(a.astype(np.int64), b.astype(np.int64)))
        ref = min(max((acc + 2048) >> 12, -32768), 32767)
        saturated += abs(ref) == 32768 or ref == 32767
        got = int(pil.read(out_addr, np.int16, 1)[0])
        mismatches += got != ref or np.uint32(r0).view(np.int32) != ref
    assert mismatches == 0
    assert saturated > 100  # the saturation branches were exercised


def test_bad_calls_are_clear_errors(image, tmp_path: Path) -> None:
    pil = Pil(image.elf)
    with pytest.raises(PilError, match="no_such_function"):
        pil.call("no_such_function")
    with pytest.raises(ParameterError, match="at most 12"):
        pil.call("pil_dot_q12", *range(13))
    with pytest.raises(PilError, match="faulted"):
        pil.call("pil_dot_q12", 0x4000_0000, 0x4000_0000, 4, 0x4000_0000)  # unmapped memory
    with pytest.raises(PilError, match="arena full"):
        pil.alloc(1 << 20)
    with pytest.raises(ModelFileError):
        Pil(tmp_path / "missing.elf")
    bad = tmp_path / "bad.elf"
    bad.write_bytes(b"not an elf")
    with pytest.raises(ModelFileError, match="not a little-endian ELF32"):
        read_elf(bad)


def test_compile_error_is_reported(tmp_path: Path) -> None:
    src = tmp_path / "broken.c"
    src.write_text("int broken(void) { return undeclared; }\n")
    with pytest.raises(PilError, match="undeclared"):
        cross_build([src], tmp_path / "build")


def test_build_variants_give_their_flags_and_an_unknown_one_names_the_choices() -> None:
    """One reading of the variant names for the actor bench, the ISR builds and the options."""
    assert variant_flags("O3-unroll") == (("-O3", "-funroll-loops"), False)
    assert variant_flags("dsp-O2") == (("-O2",), True)
    with pytest.raises(ParameterError, match=r"'O4'; choose from \[.*'dsp-O3-unroll'\]"):
        variant_flags("O4")


def _bench_args(tmp_path: Path, **over):
    """LatencyOptions with a build folder under tmp_path, no ISR tick unless asked."""
    from pirlhfi.export.latency import LatencyOptions

    return LatencyOptions(build_dir=tmp_path / "build", **({"tick_ticks": 0} | over))


@pytest.fixture(scope="module")
def actor_run(tmp_path_factory: pytest.TempPathFactory):
    """The paper-size random actor, portable C and DSP kernel at -O2: 10^4 inputs checked
    bit-exact, 32 of them timed."""
    from pirlhfi.export import latency

    tmp = tmp_path_factory.mktemp("lat")
    md = tmp / "latency.md"
    args = _bench_args(tmp, variants=("O2", "dsp-O2"), n_inputs=10_000, n_timed=32)
    result = latency.measure(args)
    md.write_text(latency.markdown(result))
    return tmp, result, md


def test_actor_on_arm_equals_host_and_reference(actor_run) -> None:
    _tmp, result, md = actor_run
    actor = result["measurements"]["actor"]
    assert actor["sizes"] == [5, 64, 64, 1]
    assert actor["inputs_checked"] == 10_000
    for name in ("O2", "dsp-O2"):
        r = actor["variants"][name]
        assert r["mismatches_vs_host"] == 0
        assert r["mismatches_vs_reference"] == 0
        c = r["cycles"]
        assert c["low"] <= c["central"] <= c["high"]
        assert f"| actor 5-64-64-1 | {name} |" in md.read_text()
    assert actor["bit_exact"]
    # Portable C: every multiply-accumulate of the 4,480 executes at least one instruction;
    # the dual-MAC kernel needs at least one per two.
    assert actor["variants"]["O2"]["instructions_min"] >= actor["macs"]
    assert actor["variants"]["dsp-O2"]["instructions_min"] >= actor["macs"] // 2
    assert actor["best_variant"] == "dsp-O2"


@pytest.mark.parametrize(
    ("hidden", "min_weight_bits", "n_inputs"),
    [
        ((64, 64), 10, 10_000),  # every layer int32-proven: the SMLAD 4-row routine
        ((7, 10), 12, 2_000),  # leftover rows, pair counts 3 / 4 / 5, 64-bit layers
        ((7, 10), 8, 2_000),  # the same shapes with int32 layers
    ],
)
def test_dsp_kernel_bit_exact(tmp_path: Path, hidden: tuple, min_weight_bits: int, n_inputs: int):
    from pirlhfi.export import latency

    args = _bench_args(
        tmp_path,
        variants=("dsp-O3-unroll",),
        hidden=hidden,
        min_weight_bits=min_weight_bits,
        n_inputs=n_inputs,
        n_timed=4,
    )
    actor = latency.measure(args)["measurements"]["actor"]
    r = actor["variants"]["dsp-O3-unroll"]
    assert r["mismatches_vs_host"] == 0
    assert r["mismatches_vs_reference"] == 0
    if min_weight_bits <= 10:
        assert actor["acc64"] == [0, 0, 0]


@pytest.mark.parametrize("acc64", [0, 1])
def test_dsp_layer_bit_exact_on_every_shift(tmp_path: Path, acc64: int) -> None:
    """fw_mlp_dsp_layer alone on ARM = mlp.layer, including the requantization branches the
    quantizer rarely produces (shift 0, 16/17, 31-34, up to 62), accumulators beyond int32
    (acc64 = 1: full-range weights and bias, activations scaled down at times so that sums
    inside int32 occur as well: both requantization paths of the 64-bit routines), saturation
    both ways, leftover rows, pair counts with and without a rest after the groups of eight
    (the generic 64-bit routine), exactly 32 (the unrolled 64-bit one) and with one, two and
    three chunks of the unrolled 32-pair body (the 32-bit one)."""
    import struct

    from pirlhfi.sim.fw_ref import mlp
    from pirlhfi.verify.pil import OPT_VARIANTS

    fw = Path(__file__).parents[1] / "firmware_c"
    image = cross_build(
        [fw / "src" / "fw_mlp_dsp.c"],
        tmp_path,
        [fw / "include"],
        OPT_VARIANTS["O3-unroll"],
        ("FW_MLP_DSP",),
    )
    pil = Pil(image.elf)
    rng = np.random.default_rng(11 + acc64)
    shifts = np.array([0, 1, 2, 15, 16, 17, 30, 31, 32, 33, 34, 40, 47, 61, 62])
    seen = {"max": 0, "min": 0, "inside": 0, "acc_int32": 0, "acc_wide": 0}
    # three 4-row blocks + a last block of 3 rows (strided) or of 1 row (contiguous);
    # pairs 3 (rest only), 10 (8 + 2), 32, 5 + 32, 5 + 64
    for n_out, stride in itertools.product((15, 13), (6, 20, 64, 74, 138)):
        w_max, x_max, b_max = (1 << 15, 1 << 15, 1 << 31) if acc64 else (1 << 9, 1 << 15, 1 << 27)
        if not acc64 and stride > 64:
            w_max = 1 << 8  # int32: |b| + stride w_max x_max < 2^31
        w = rng.integers(-w_max, w_max, n_out * stride).astype(np.int16)
        w_addr = pil.put(mlp.interleave_rows(w, n_out, stride))
        y_addr, b_addr, sh_addr = pil.alloc(2 * (n_out + 1)), pil.alloc(4 * n_out), pil.alloc(n_out)
        x_addr, layer = pil.alloc(2 * stride), pil.alloc(20)
        for relu in (0, 1):
            for _ in range(40):
                b = rng.integers(-b_max, b_max, n_out).astype(np.int32)
                sh = rng.permutation(shifts)[:n_out].astype(np.uint8)
                # acc64: x scaled down at times so that sums inside int32 occur too
                x_top = x_max >> int(rng.integers(0, 12)) if acc64 else x_max
                x = rng.integers(-x_top, x_top, stride).astype(np.int16)
                fields = (stride, n_out, stride, acc64, relu, w_addr, b_addr, sh_addr)
                pil.write(layer, np.frombuffer(struct.pack("<HHHBBIII", *fields), np.uint8))
                pil.write(b_addr, b)
                pil.write(sh_addr, sh)
                pil.write(x_addr, x)
                pil.call("fw_mlp_dsp_layer", layer, x_addr, y_addr)
                y = pil.read(y_addr, np.int16, n_out + 1)
                ref = np.full(n_out + 1, -1, dtype=np.int16)
                mlp.layer(w, b, sh, n_out, stride, bool(relu), x, ref)
                np.testing.assert_array_equal(y, ref)
                seen["max"] += int(np.sum(y == 32767))
                seen["min"] += int(np.sum(y == (0 if relu else -32768)))
                seen["inside"] += int(np.sum((y > -32768) & (y < 32767) & (y != 0)))
                acc = b + w.reshape(n_out, stride).astype(np.int64) @ x.astype(np.int64)
                fits = int(np.sum((acc >= -(1 << 31)) & (acc < (1 << 31))))
                seen["acc_int32"] += fits
                seen["acc_wide"] += n_out - fits
    if not acc64:
        del seen["acc_wide"]  # the int32 path has no sums beyond int32 by construction
    assert min(seen.values()) > 20, seen  # both saturations and unsaturated values were hit


def test_outputs_vary_so_the_comparison_can_fail(tmp_path: Path) -> None:
    """The exactness check is not vacuous: outputs differ across inputs, and a model with
    one changed bias gives different reference outputs on some inputs."""
    from pirlhfi.sim.fw_ref import mlp

    q = random_actor.random_actor(0)
    xs = pil_actor.actor_inputs(5, 2000, 0)
    ref = mlp.step_batch(q.model, xs)
    assert len(np.unique(ref)) > 100
    b = q.model.b.copy()
    b[0] += 1 << int(q.model.shift[0])  # one output LSB on one neuron of layer 1
    changed = mlp.step_batch(q.model._replace(b=b), xs)
    assert np.count_nonzero(changed != ref) > 0


def test_budget_check_fails_below_measured_cycles(tmp_path: Path) -> None:
    from pirlhfi.export import latency

    mhz = 150.0
    small = {"variants": ("O2",), "n_inputs": 64, "n_timed": 64, "clock_mhz": mhz}
    first = latency.measure(_bench_args(tmp_path, budget_us=1e6, **small))
    worst = first["measurements"]["actor"]["worst_cycles"]
    assert first["pass"] is True
    tight = latency.measure(_bench_args(tmp_path, budget_us=(worst - 1) / mhz, **small))
    above = latency.measure(_bench_args(tmp_path, budget_us=(worst + 0.5) / mhz, **small))
    assert tight["pass"] is False
    assert not tight["measurements"]["actor"]["fits"]
    assert above["pass"] is True


@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_makefile_image_loads_and_validates(tmp_path: Path) -> None:
    """`make cortex-m4-image` links an image the harness can load; its model validates."""

    q = random_actor.random_actor(0, hidden=(16, 16))
    gen = tmp_path / "gen"
    gen.mkdir()
    random_actor.generated_sources(q, gen)
    fw = firmware_dir()
    build = tmp_path / "build"
    subprocess.run(
        ["make", "-s", "-C", str(fw), "cortex-m4-image", f"BUILD_DIR={build}", f"GEN_DIR={gen}"],
        check=True,
        capture_output=True,
    )
    pil = Pil(build / "m4" / "pil.elf")
    assert pil.call("fw_mlp_validate", pil.symbol("actor_model"), 64)[0] == 0


def test_bench_on_an_export_folder(tmp_path: Path) -> None:
    """`--export DIR`: the exported C runs on ARM identically to its host build."""
    import torch

    from pirlhfi.export import export_run, latency
    from pirlhfi.train.networks import Actor

    torch.manual_seed(3)
    export_run.save_actor(Actor(contract(5, 0.5, (16, 16))), tmp_path / "run")
    export_run.export(tmp_path / "run", tmp_path / "export")
    args = _bench_args(
        tmp_path, export=tmp_path / "export", variants=("O2", "dsp-O2"), n_inputs=1000, n_timed=8
    )
    actor = latency.measure(args)["measurements"]["actor"]
    assert actor["sizes"] == [5, 16, 16, 1]
    assert actor["bit_exact"]
    assert all(r["mismatches_vs_host"] == 0 for r in actor["variants"].values())
    (tmp_path / "export" / "fw_mlp.c").unlink()
    with pytest.raises(ModelFileError, match="not an export folder"):
        latency.measure(args)


def test_wait_state_runs_stay_bit_exact(tmp_path: Path) -> None:
    """Recording const-table reads (MMIO pages) leaves every traced output exact, and W > 0
    adds cycles. (A Unicorn memory-read hook mis-executed these inputs: see Pil.)"""
    from pirlhfi.export import latency

    small = {"variants": ("dsp-O2",), "n_inputs": 64, "n_timed": 64}
    zero = latency.measure(_bench_args(tmp_path, **small))["measurements"]["actor"]
    one = latency.measure(_bench_args(tmp_path, wait_states=1, **small))["measurements"]
    r0, r1 = zero["variants"]["dsp-O2"], one["actor"]["variants"]["dsp-O2"]
    assert r1["mismatches_vs_reference"] == 0 and r1["mismatches_vs_host"] == 0
    assert r0["wait_state_cycles"] == 0 < r1["wait_state_cycles"]
    assert r1["cycles"]["central"] > r0["cycles"]["central"]


def test_field_bytes_skips_padding() -> None:
    from pirlhfi.verify.pil_isr import field_bytes

    inner = np.dtype([("a", np.int16), ("b", np.int32)], align=True)  # 2 B padding after a
    outer = np.dtype([("x", inner, (2,)), ("y", np.int8)], align=True)
    mask = field_bytes(outer)
    assert mask.size == outer.itemsize == 20
    expected = np.zeros(20, dtype=bool)
    for base in (0, 8):
        expected[base : base + 2] = expected[base + 4 : base + 8] = True
    expected[16] = True
    np.testing.assert_array_equal(mask, expected)


def test_isr_tick_on_arm_in_lockstep_with_golden_and_host(tmp_path: Path) -> None:
    """fw_ctrl_step on ARM over a closed-loop episode, in the paper's setup ("tick") and with
    the default controller ("tick_drive": start-up pulses, lock-loss detector, handover):
    every duty and state field equals the golden model's after every tick; in the paper's
    setup the slow-task ticks cost more than the others and the new blocks cost cycles on top
    of it; the worst-case inputs (fuzzed ADC, forced saturation) are exact too and cost at
    least as much as the benign episode's fast ticks."""
    from pirlhfi.export import latency

    args = _bench_args(
        tmp_path, variants=("O2",), n_inputs=8, n_timed=8, tick_ticks=300, worst_ticks=120
    )
    m = latency.measure(args)["measurements"]
    for tick in (m["tick"], m["tick_drive"]):
        r = tick["variants"]["O2"]
        assert tick["host_c_mismatch"] is None
        assert r["mismatches_vs_golden"] == 0 and tick["bit_exact"]
        assert r["cycles_fast_tick"]["central"] > 0
        fz = tick["worst_case_inputs"]["variants"]["O2"]
        assert fz["mismatches_vs_golden"] == 0 and fz["bit_exact"]
        worst = max(r["cycles"]["central"], fz["cycles"]["central"])
        assert tick["worst_cycles"] == worst
        assert tick["share_of_period"] == pytest.approx(worst / tick["budget_cycles"])
    # in the paper's setup (no start-up) the fuzzed ticks cost at least the episode's
    fz = m["tick"]["worst_case_inputs"]["variants"]["O2"]
    assert (
        fz["cycles_fast_tick"]["central"]
        >= m["tick"]["variants"]["O2"]["cycles_fast_tick"]["central"]
    )
    paper, full = m["tick"]["variants"]["O2"], m["tick_drive"]["variants"]["O2"]
    for r in (paper, full):  # the per-function cycles of the worst ticks add up to them
        for g in ("fast", "slow"):
            by = r[f"functions_{g}_tick"]
            assert sum(by.values()) == r[f"cycles_{g}_tick"]["central"] and "fw_ctrl_step" in by
    # the paper's setup does not run the back-EMF observer; the drive's does, every tick
    assert "fw_emf_step" not in paper["functions_fast_tick"]
    assert "fw_emf_step" in full["functions_fast_tick"]
    assert paper["cycles_slow_tick"]["central"] > paper["cycles_fast_tick"]["central"]
    assert paper["cycles"]["central"] == paper["cycles_slow_tick"]["central"]
    assert full["cycles_fast_tick"]["central"] > paper["cycles_fast_tick"]["central"]
