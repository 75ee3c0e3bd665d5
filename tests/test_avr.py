"""The firmware on a 16-bit-int target (verify/avr.py): every portable source builds
warning-free with avr-gcc (int 16 bits; the bundle: tests/test_bundle.py), and the controller and the actor run on the
emulated AVR (simavr) bit-exact with the host C and the golden model; a planted int16 x int16
product that is exact with a 32-bit int but overflows with a 16-bit one compiles without a
warning and is caught by the emulated run."""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import numpy as np
import pytest
from contracts import contract

from pirlhfi.export.quantize import ACTOR_OUT_LSB
from pirlhfi.export.random_actor import generated_sources, random_actor
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ToolMissingError
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.params import SimPars
from pirlhfi.verify import avr
from pirlhfi.verify.c_controller import ExportedActor
from pirlhfi.verify.firmware import firmware_dir, target_sources

PARS = SimPars()
needs_avr = pytest.mark.skipif(
    not avr.have_tools(),
    reason="avr-gcc or simavr not installed (.ci/install installs gcc-avr avr-libc simavr)",
)
N_TICKS = 200  # per controller window: 1,000 AVR ticks in all, about 4 s of emulation
N_ACTOR = 10_000
# the planted bug: the int32 accumulation's products left to int width (exact for a 32-bit
# int, int16 x int16 -> int16 for a 16-bit one), legal C without a warning
PRODUCTS = ("(int32_t)w[0] * (int32_t)x[j]", "(int32_t)w[1] * (int32_t)x[j + 1u]")
PLANTED = ("w[0] * x[j]", "w[1] * x[j + 1u]")


def planted_mlp(folder: Path) -> Path:
    """A copy of fw_mlp.c with the planted int-width products, in folder."""
    text = (firmware_dir() / "src" / "fw_mlp.c").read_text(encoding="utf-8")
    for good, bad in zip(PRODUCTS, PLANTED, strict=True):
        assert text.count(good) == 2, good  # the int32 and the int64 accumulation
        text = text.replace(good, bad)
    out = folder / "fw_mlp.c"
    out.write_text(text, encoding="utf-8")
    return out


@pytest.fixture(scope="module")
def build_dir(cbuild_dir) -> Path:
    """AVR images and cffi modules, cached across runs (keyed on a hash of their inputs)."""
    return cbuild_dir / "avr"


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> ExportedActor:
    """A seeded random 6-input 16-16 actor as the controller's actor (a generated
    actor_weights.{h,c}; bit-exactness does not depend on what its inputs mean)."""
    out = tmp_path_factory.mktemp("avr_ctrl_actor")
    generated_sources(random_actor(5, (16, 16), 6), out)
    return ExportedActor(out, "actor", ACTOR_OUT_LSB, contract(6, 0.5, (16, 16)))


@pytest.fixture(scope="module")
def runs(export):
    return avr.scenario_runs(PARS, CtrlPars(), N_TICKS, export.ctrl(CtrlPars()))


@pytest.fixture(scope="module")
def small_actor(tmp_path_factory):
    """A seeded random 6-8-6-1 actor (a full and a 2-row block in layer 2, 1 row in layer 3),
    its layer 2 switched to int64 accumulation (always exact, so both paths of fw_mlp_row run;
    the quantizer proved int32 for all three)."""
    out = tmp_path_factory.mktemp("avr_actor")
    src = generated_sources(random_actor(3, (8, 6), 6), out)
    weights = out / "actor_weights.c"
    text = weights.read_text(encoding="utf-8")
    parts = text.split(".acc64 = 0u")
    assert len(parts) == 4  # one flag per layer
    flags = (".acc64 = 0u", ".acc64 = 1u", ".acc64 = 0u")
    weights.write_text(parts[0] + "".join(f + t for f, t in zip(flags, parts[1:], strict=True)))
    return src


@needs_avr
def test_the_compiler_has_a_16_bit_int() -> None:
    r = subprocess.run(
        [avr.AVR_CC, f"-mmcu={avr.MCU}", "-dM", "-E", "-x", "c", "/dev/null"],
        capture_output=True,
        text=True,
        check=True,
    )
    macros = dict(ln.split(" ", 2)[1:] for ln in r.stdout.splitlines() if ln.count(" ") >= 2)
    assert macros["__SIZEOF_INT__"] == "2" and macros["__SIZEOF_POINTER__"] == "2"


@needs_avr
def test_every_portable_source_builds_warning_free_with_16_bit_int() -> None:
    sources = target_sources()  # the controller, its blocks, the MLP runtime, the M4 kernel
    msgs = avr.check_sources(sources, [firmware_dir() / "include"])
    assert len(msgs) == len(sources) >= 18
    assert {k: v for k, v in msgs.items() if v} == {}


@needs_avr
def test_the_controller_on_the_avr_is_bit_exact_with_host_c_and_golden(
    runs, export, build_dir
) -> None:
    res = avr.lockstep_ctrl(runs, build_dir, export)
    per = res["runs"]
    # the windows run what they are named for (golden model's modes and lock-loss events)
    assert {ctrl.DETECT, ctrl.HFI} <= set(per["startup"]["golden_modes"])
    assert ctrl.BLEND in per["handover"]["golden_modes"]
    assert per["lockloss"]["golden_lock_events"] >= 1
    assert per["actor-startup"]["actor"] and per["actor-handover"]["actor"]
    assert res["ticks"] == 5 * N_TICKS
    assert res["mismatches_host_vs_golden"] == 0, per
    assert res["mismatches_avr_vs_golden"] == 0, per


@needs_avr
def test_the_actor_on_the_avr_is_bit_exact_on_10k_inputs(small_actor, build_dir) -> None:
    res = avr.lockstep_actor(small_actor, N_ACTOR, build_dir)
    assert res["inputs"] == N_ACTOR
    assert res["golden_distinct_outputs"] > 100  # outputs vary: the comparison can fail
    assert res["mismatches_host_vs_golden"] == 0
    assert res["mismatches_avr_vs_host"] == 0
    assert res["mismatches_avr_vs_golden"] == 0, res["first_mismatch"]


@needs_avr
def test_a_planted_16_bit_overflow_compiles_silently_and_is_caught(
    small_actor, build_dir, tmp_path
) -> None:
    bad = planted_mlp(tmp_path)
    # legal C, no warning even with -Wconversion -Werror: compiling is not enough
    assert avr.check_sources([bad], [firmware_dir() / "include"]) == {"fw_mlp.c": ""}
    planted = dataclasses.replace(small_actor, sources=(bad, *small_actor.sources[1:]))
    res = avr.lockstep_actor(planted, 500, build_dir)
    assert res["mismatches_host_vs_golden"] == 0  # invisible with a 32-bit int
    assert res["mismatches_avr_vs_golden"] > 100


def test_mlp_inputs_are_the_corners_then_the_range_and_the_box() -> None:
    lo = np.array([-100, 0, 5, -32768], dtype=np.int16)
    hi = np.array([100, 0, 9000, 32767], dtype=np.int16)
    xs = avr.mlp_inputs(4000, lo, hi, seed=12345)
    corners = {tuple(r) for r in xs[:16].tolist()}
    assert corners == {(a, b, c, d) for a in (-32768, 32767) for b in (-32768, 32767)
                       for c in (-32768, 32767) for d in (-32768, 32767)}  # fmt: skip
    odd, even = xs[17::2], xs[16::2]
    assert np.all(odd >= lo) and np.all(odd <= hi)
    assert even.min() < -30000 and even.max() > 30000  # the whole int16 range
    assert len(np.unique(odd[:, 2])) > 1000  # spread over the box, not a constant


def test_packed_layout_has_no_padding() -> None:
    def leaf_bytes(dt: np.dtype) -> int:
        if dt.names is None:
            return dt.itemsize
        n = 0
        for name in dt.names:
            sub = dt.fields[name][0]
            n += leaf_bytes(sub.base) * int(np.prod(sub.shape, dtype=np.int64))
        return n

    for dt in (ctrl.ctrl_state_t, ctrl.ctrl_cfg_t, ctrl.ctrl_in_t, ctrl.ctrl_out_t):
        p = avr.packed(dt)
        assert p.itemsize == leaf_bytes(dt) <= dt.itemsize
        a = np.zeros(3, dt)
        a.view(np.uint8)[:] = np.arange(a.nbytes) % 251
        back = a.astype(p).astype(dt)  # the values survive the round trip field by field
        assert p.names == dt.names
        for name in dt.names:
            assert np.array_equal(back[name], a[name])


def test_missing_tools_are_a_clear_error(monkeypatch) -> None:
    monkeypatch.setenv("PATH", "")
    with pytest.raises(ToolMissingError, match="avr-gcc") as e:
        avr.check_sources([firmware_dir() / "src" / "fw_pi.c"], [])
    assert "simavr" in str(e.value.hint)
