"""The firmware bundle (verify/bundle.py, `pirlhfi firmware bundle`): byte-identical for the same
model and config, builds as a static library with arm-none-eabi-gcc -Werror (Makefile and CMake)
and with the host gcc, its README's sizes are the toolchain's, and its own sources run one SIL
scenario on the host in lock-step with the golden model."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pirlhfi.cli import main
from pirlhfi.export import export_run
from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.params import SimPars
from pirlhfi.verify import avr, bundle, sil
from pirlhfi.verify.c_controller import build_ctrl, load_export
from pirlhfi.verify.lockstep import first_difference
from pirlhfi.verify.pil import object_sizes

PARS = SimPars()
NO_ARM = shutil.which("arm-none-eabi-gcc") is None
needs_arm = pytest.mark.skipif(NO_ARM, reason="arm-none-eabi-gcc not installed (.ci/install)")
needs_make = pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")


@pytest.fixture(scope="module")
def export_dir(make_actor, tmp_path_factory) -> Path:
    """An export with the firmware's observation LSBs of a small 6-input actor."""
    tmp = tmp_path_factory.mktemp("bundle_export")
    export_run.save_actor(make_actor(6, (16, 16), seed=5), tmp / "run")
    export_run.export(tmp / "run", tmp / "exp")
    return tmp / "exp"


@pytest.fixture(scope="module")
def latency_json(tmp_path_factory) -> Path:
    """A latency bench result in the bench's schema (numbers chosen here, not measured)."""
    one = {"cycles": {"low": 900, "central": 1234, "high": 1500}, "cflags": "-O2"}
    result = {
        "clock_mhz": 150.0,
        "band": "central",
        "wait_states": 0,
        "measurements": {
            "actor": {"label": "actor 6-16-16-1", "budget_us": 18.0,
                      "variants": {"O2": {**one, "bit_exact": True}}},
        },
    }  # fmt: skip
    path = tmp_path_factory.mktemp("lat") / "latency.json"
    path.write_text(json.dumps(result))
    return path


@pytest.fixture(scope="module")
def bundles(export_dir, latency_json, tmp_path_factory) -> tuple[Path, Path]:
    """The same export bundled twice through the command line, into different folders."""
    base = tmp_path_factory.mktemp("bundles")
    outs = (base / "a", base / "b" / "nested")
    for out in outs:
        argv = ["firmware", "bundle", str(export_dir), "--out", str(out)]
        assert main([*argv, "--latency", str(latency_json)]) == 0
    return outs


def test_two_bundles_of_the_same_model_and_config_are_byte_identical(bundles) -> None:
    a, b = bundles
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    meta = json.loads((a / "bundle.json").read_text())
    assert set(meta["files_sha256"]) == {str(f) for f in files} - {"bundle.json"}
    assert str(a) not in (a / "README.md").read_text()


def test_the_bundle_holds_the_controller_cfg_actor_and_port(bundles, export_dir) -> None:
    a = bundles[0]
    for rel in ("src/fw_ctrl.c", "src/fw_mlp_dsp.c", "include/fw_ctrl.h", "generated/ctrl_cfg.c",
                "generated/ctrl_cfg.h", "generated/actor_weights.c", "generated/manifest.json",
                "port/cortex_m_isr_example.c", "Makefile", "pirlhfi_fw.cmake"):  # fmt: skip
        assert (a / rel).is_file(), rel
    man = json.loads((export_dir / "manifest.json").read_text())
    assert (a / "generated" / "actor_weights.c").read_bytes() == (
        export_dir / "actor_weights.c"
    ).read_bytes()
    readme = (a / "README.md").read_text()
    assert man["model_sha256"] in readme and "## Call order" in readme
    assert "1,234 (900-1,500)" in readme and "8.2" in readme  # the latency JSON's cycles, µs


@needs_arm
@needs_make
def test_the_bundle_builds_for_cortex_m4_with_werror_and_its_readme_sizes_are_the_toolchains(
    bundles, tmp_path
) -> None:
    a = bundles[0]
    r = subprocess.run(["make", "-C", str(a), f"BUILD={tmp_path}", "all", "port"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "-Werror" in r.stdout and "-mcpu=cortex-m4" in r.stdout and "warning" not in r.stderr
    assert (tmp_path / f"lib{bundle.LIB}.a").is_file()
    sizes = object_sizes(sorted(tmp_path.glob("*.o")))
    assert sizes == json.loads((a / "bundle.json").read_text())["object_sizes"]
    readme = (a / "README.md").read_text()
    for name, s in sizes.items():
        assert f"| {name} | {s['text']:,} | {s['data']:,} | {s['bss']:,} |" in readme, name


@needs_make
def test_the_bundle_builds_with_the_host_gcc(bundles, tmp_path) -> None:
    r = subprocess.run(
        [
            "make",
            "-C",
            str(bundles[0]),
            f"BUILD={tmp_path}",
            "CROSS_COMPILE=",
            "CPU=",
            "all",
            "port",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / f"lib{bundle.LIB}.a").is_file()


@needs_make
@pytest.mark.skipif(not avr.have_tools(), reason="avr-gcc not installed (.ci/install)")
def test_the_bundle_builds_warning_free_with_a_16_bit_int(bundles, tmp_path) -> None:
    """Its Makefile with avr-gcc (int and pointers 16 bits), -Wpedantic -Wconversion -Werror."""
    cmd = ["make", "-C", str(bundles[0]), f"BUILD={tmp_path}", "-j2", "all", *bundle.AVR_MAKE_ARGS]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    objs = {p.name for p in tmp_path.glob("*.o")}
    assert {"actor_weights.o", "ctrl_cfg.o", "fw_ctrl.o", "fw_mlp.o"} <= objs
    assert len(objs) == len(bundle._library_sources(True))
    assert "warning" not in r.stderr
    assert "avr-gcc" in r.stdout  # the compiler that ran
    assert "16-bit int" in (bundles[0] / "README.md").read_text()


@needs_arm
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed (.ci/install)")
def test_the_cmake_fragment_builds_the_static_library(bundles, tmp_path) -> None:
    src = tmp_path / "proj"
    src.mkdir()
    (src / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\n"
        f'include("{bundles[0] / (bundle.LIB + ".cmake")}")\n'
        f"target_compile_options({bundle.LIB} PRIVATE -Werror -mcpu=cortex-m4 -mthumb)\n"
    )
    cfg = ["cmake", "-S", str(src), "-B", str(tmp_path / "b"), "-DCMAKE_SYSTEM_NAME=Generic",
           "-DCMAKE_C_COMPILER=arm-none-eabi-gcc",
           "-DCMAKE_TRY_COMPILE_TARGET_TYPE=STATIC_LIBRARY"]  # fmt: skip
    r = subprocess.run(cfg, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(["cmake", "--build", str(tmp_path / "b")], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "b" / f"lib{bundle.LIB}.a").is_file()


def test_one_sil_scenario_from_the_bundles_own_sources_is_lock_step_with_golden(
    bundles, cbuild_dir
) -> None:
    """build_ctrl on the bundle folder (its include/, src/, generated/ctrl_cfg.c and actor):
    the compiled cfg holds build_cfg's bytes, and a quick scenario runs identical to the golden
    model on every tick and state field."""
    a = bundles[0]
    actor = load_export(a / "generated")
    cp = actor.ctrl(CtrlPars())
    mod = build_ctrl(cbuild_dir, actor=actor, root=a, cfg_c=a / "generated" / "ctrl_cfg.c")
    ffi, lib = mod.ffi, mod.lib
    raw = bytes(ffi.buffer(ffi.new("fw_ctrl_cfg_t *", lib.ctrl_cfg)))  # a copy of the const
    got = np.frombuffer(raw, dtype=ctrl.ctrl_cfg_t)[0]
    assert first_difference(build_cfg(cp, PARS, 1)[0], got, "cfg") is None
    sc = scenarios.quick(PARS).scenarios[0]
    res = sil.run_scenario(mod, PARS, cp, sc, 0.3, seed=1, actor=actor, record=False)
    assert res.mismatch is None and res.n_ticks == 3000
    assert res.latency_slow["n"] == 300  # the actor ran in every slow task


def test_a_bundle_without_an_actor_and_bad_folders(tmp_path) -> None:
    out = tmp_path / "fixed"
    assert main(["firmware", "bundle", "--policy", "vesc", "--out", str(out)]) == 0
    assert not (out / "generated" / "actor_weights.c").exists()
    assert "vesc" in (out / "generated" / "ctrl_cfg.c").read_text()
    assert "Not measured for this bundle" in (out / "README.md").read_text()
    blocker = tmp_path / "other"
    blocker.mkdir()
    (blocker / "x.txt").write_text("mine")
    with pytest.raises(ParameterError, match="not a bundle folder"):
        bundle.write(blocker, PARS, CtrlPars(), "table1")
    assert (blocker / "x.txt").read_text() == "mine"
    bad = tmp_path / "latency.json"
    bad.write_text('{"measurements": {}}')
    with pytest.raises(ParameterError, match="not a `pirlhfi bench latency` result"):
        bundle.write(tmp_path / "new", PARS, CtrlPars(), "table1", latency=bad)
    assert not (tmp_path / "new").exists()
