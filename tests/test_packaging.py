"""The wheel holds one import package, pirlhfi, with the C sources as package data."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_wheel_has_only_the_pirlhfi_package_and_ships_the_c_sources(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    subprocess.run([*cmd, "-w", str(tmp_path), str(REPO)], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("pirlhfi-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"pirlhfi"}, f"unexpected top-level entries in the wheel: {sorted(top)}"
    assert "pirlhfi/firmware_c/include/fw_qmath.h" in names
    assert "pirlhfi/sim/presets/table1.toml" in names
    for sub in (
        "commands",
        "sweep",
        "sim",
        "sim/fw_ref",
        "train",
        "verify",
        "export",
        "firmware_c",
    ):
        assert f"pirlhfi/{sub}/__init__.py" in names


def test_bare_folder_imports_are_not_installed(tmp_path: Path) -> None:
    code = "import importlib.util as u; print(u.find_spec('sim') is None, u.find_spec('train') is None)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, check=True, capture_output=True, text=True
    )
    assert out.stdout.split() == ["True", "True"]


def test_presets_load_and_validate() -> None:
    from pirlhfi.sim import presets
    from pirlhfi.sim.params import SimPars

    assert {"table1", "lowR", "saturated"} <= set(presets.names())
    low_r = SimPars.from_dict(presets.load("lowR"))
    assert low_r.motor.R_s == 0.04
    assert SimPars.from_dict(presets.load("saturated")).motor.saturation is not None
