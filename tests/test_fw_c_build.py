"""The firmware C builds warning-free (gcc host, ASan+UBSan, arm-none-eabi-gcc Cortex-M4),
the port example compiles for the M4, and the generated cfg file holds exactly the cfg
integers of build_cfg."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from pirlhfi.cli import main
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.sim.params import SimPars
from pirlhfi.verify.firmware import firmware_dir
from pirlhfi.verify.lockstep import first_difference

WARN = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Werror"]
M4 = ["-mcpu=cortex-m4", "-mthumb", "-O2"]
needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no ARM gcc")


@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_make_targets_warning_free(tmp_path):
    fw = firmware_dir()
    targets = ["host", "ctrl-sanitized"]
    if shutil.which("arm-none-eabi-gcc"):
        targets.append("cortex-m4")
    cmd = ["make", "-s", "-C", str(fw), f"BUILD_DIR={tmp_path}", f"GEN_DIR={tmp_path}/none"]
    r = subprocess.run([*cmd, *targets], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    assert (tmp_path / "host" / "fw_ctrl.o").is_file()


@needs_arm
def test_port_example_and_generated_cfg_compile_for_m4(tmp_path):
    fw = firmware_dir()
    cfg_c = tmp_path / "ctrl_cfg.c"
    assert main(["firmware", "cfg", "--policy", "vesc", "--out", str(cfg_c)]) == 0
    for src in (fw / "port" / "cortex_m_isr_example.c", cfg_c):
        cmd = ["arm-none-eabi-gcc", *WARN, *M4, f"-I{fw / 'include'}", "-c", str(src)]
        r = subprocess.run([*cmd, "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("policy", ("fixed", "heuristic", "actor"))
def test_generated_cfg_has_the_build_cfg_bytes(tmp_path, policy):
    fw = firmware_dir()
    cfg = build_cfg(CtrlPars(policy=policy), SimPars(), 1)
    cfg_c = tmp_path / "ctrl_cfg.c"
    assert main(["firmware", "cfg", "--policy", policy, "--out", str(cfg_c)]) == 0
    main_c = tmp_path / "dump.c"
    main_c.write_text(
        '#include <stdio.h>\n#include "fw_ctrl.h"\nextern const fw_ctrl_cfg_t ctrl_cfg;\n'
        'int main(int argc, char **argv) { FILE *f = fopen(argv[argc - 1], "wb");\n'
        "  return (f == NULL) || fwrite(&ctrl_cfg, sizeof ctrl_cfg, 1, f) != 1 || fclose(f); }\n"
    )
    exe = tmp_path / "dump"
    cmd = ["gcc", *WARN, f"-I{fw / 'include'}", str(main_c), str(cfg_c), "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True)
    subprocess.run([str(exe), str(tmp_path / "cfg.bin")], check=True)
    got = np.frombuffer((tmp_path / "cfg.bin").read_bytes(), dtype=ctrl.ctrl_cfg_t)
    assert got.shape == (1,)
    assert first_difference(cfg[0], got[0], "cfg") is None
    cfg[0]["k_adv"] += 1  # the comparison sees a one-LSB change
    assert first_difference(cfg[0], got[0], "cfg")[0] == "cfg.k_adv"
