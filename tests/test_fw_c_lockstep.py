"""The C controller (firmware_c) equals the golden model bit for bit on fuzzed ADC input, for
every amplitude policy; cfg validation gives the same statuses; a perturbed C build is caught;
the ASan + UBSan build runs the same fuzz clean and gives the same bytes."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.fw_ref import ctrl, fault
from pirlhfi.sim.params import SimPars
from pirlhfi.verify import lockstep
from pirlhfi.verify.c_controller import build_ctrl
from pirlhfi.verify.firmware import firmware_dir

POLICIES = ("fixed", "heuristic", "vesc", "external")
N_TICKS = 4000


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return build_ctrl(cbuild_dir)


def _cfg(policy: str) -> np.ndarray:
    return build_cfg(CtrlPars(policy=policy), SimPars(), 1)


def fuzz_inputs(kind: str, n: int, seed: int, code_max: int = 4095) -> np.ndarray:
    """ADC inputs of one kind: 'random' (every code uniform in 0..code_max), 'stuck' (each
    phase in turn stuck at 0, code_max or mid-scale, the others random), 'slew' (every phase
    jumping 0 <-> code_max each tick, phases staggered); w_ref and vh_cmd random; the DC-link
    code uniform in 0.3..0.8 code_max (0.6..1.6 x nominal at 12 bits: the clamp above, never
    the VDC_LOW trip, test_vdc_low_trip_identical) or, for 'slew', jumping between the two
    ends each tick."""
    rng = np.random.default_rng(seed)
    ins = np.zeros(n, dtype=ctrl.ctrl_in_t)
    adc = rng.integers(0, code_max + 1, (n, 3))
    if kind == "stuck":
        seg = n // 9
        for j, (ph, val) in enumerate((p, v) for p in range(3) for v in (0, code_max, 2048)):
            adc[j * seg : (j + 1) * seg, ph] = val
    elif kind == "slew":
        k = np.arange(n)[:, None] + np.arange(3)[None, :]
        adc = np.where(k % 2 == 0, 0, code_max)
    ins["adc"] = adc
    ins["w_ref"] = rng.integers(-(1 << 20), 1 << 20, n)
    ins["vh_cmd"] = rng.integers(-2000, 2000, n)
    lo, hi = code_max * 3 // 10, code_max * 8 // 10
    ins["adc_vdc"] = rng.integers(lo, hi + 1, n)
    if kind == "slew":
        ins["adc_vdc"] = np.where(np.arange(n) % 2 == 0, lo, hi)
    return ins


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("kind", ("random", "stuck", "slew"))
def test_fuzzed_adc_identical(mod, policy, kind):
    res = lockstep.lockstep_inputs(mod, _cfg(policy), fuzz_inputs(kind, N_TICKS, seed=len(kind)))
    assert res.status_golden == 0 and res.status_c == 0
    assert res.n_ticks == N_TICKS
    assert res.mismatch is None, str(res.mismatch)


def test_target_command_identical(mod):
    """Policy external with target commands (random offsets) through fuzzed ADC codes."""
    cfg = build_cfg(CtrlPars(policy="external", vh_command="target"), SimPars(), 1)
    res = lockstep.lockstep_inputs(mod, cfg, fuzz_inputs("random", N_TICKS, seed=9))
    assert res.status_c == 0 and res.mismatch is None, str(res.mismatch)


def test_sixteen_bit_codes_identical(mod):
    """The whole documented input range (codes 0..65535) stays exact on both sides."""
    res = lockstep.lockstep_inputs(mod, _cfg("heuristic"), fuzz_inputs("random", 2000, 7, 65535))
    assert res.mismatch is None, str(res.mismatch)


BAD_CFG = {  # field path, bad value, the status both inits must return
    "id_pi.kp_shift": (40, 1),
    "w_pi.out_min": (1 << 30, 1),
    "bpf.a2": (1 << 28, 2),
    "bpf_h.a1": (-(1 << 30), 2),
    "carrier.inc": (0, 3),
    "demod.lpf_shift": (0, 4),
    "obs.w_max": (0, 5),
    "obs.k_w": (-1, 5),
    "vh.policy": (9, 6),
    "vh.vh_min": (0, 6),
    "n_slow": (0, 7),
    "svpwm.k_duty": (0, 7),
    "tl_ff_shift": (16, 7),
    "k_w_emf": (255, 7),
    "k_w_db": (-1, 7),
    "k_vpred": (-1, 7),
    "ho.fade_hfi": (2, 17),
    "su.aq_ref": (-1, 15),
    "emf.psi_shift": (16, 16),
    "emf.psi_lo": (0, 16),
    "emf.psi_hi": (1 << 27, 16),  # above 2 psi_f (Table 1: psi_f 2^30 0.03 Wb)
    "emf.i_psi": (-1, 16),
    "vdc_on": (2, 7),
    "vdc_gain": (0, 7),
    "vdc_shift": (0, 7),
    "vdc_min": (12287, 7),  # below svpwm.v_dc / 4 (48 V: 49152 / 4 in Q10)
    "vdc_max": (98305, 7),  # above 2 svpwm.v_dc
}


@pytest.mark.parametrize("path", sorted(BAD_CFG))
def test_invalid_cfg_same_status(mod, path):
    value, status = BAD_CFG[path]
    cfg = _cfg("fixed")
    rec = cfg[0]
    *parents, leaf = path.split(".")
    for p in parents:
        rec = rec[p]
    rec[leaf] = value
    res = lockstep.lockstep_inputs(mod, cfg, fuzz_inputs("random", 10, 0))
    assert (res.status_golden, res.status_c) == (status, status)
    assert res.mismatch is None


def test_vdc_low_trip_identical(mod):
    """A DC-link code that falls to zero (a broken sensor) halfway: both controllers trip
    VDC_LOW (the supervisor on) at the same tick and hold the zero vector, bit for bit."""
    ins = fuzz_inputs("random", 2000, 5)
    ins["adc"] = 2048 + (ins["adc"] - 2048) // 16  # moderate currents: no other trip first
    ins["w_ref"] = 0
    ins["adc_vdc"][:1000] = 2048  # nominal (48 V at 12 bits over 0..96 V)
    ins["adc_vdc"][1000:] = 0
    res = lockstep.lockstep_inputs(mod, _cfg("fixed"), ins)
    assert res.mismatch is None, str(res.mismatch)
    _, _, _, outs = lockstep.golden_run(_cfg("fixed"), ins)
    code = outs["fault"]
    assert np.all(code[:1000] == fault.NONE) and code[-1] == fault.VDC_LOW
    first = int(np.argmax(code == fault.VDC_LOW))
    assert 1000 < first <= 1000 + 2 * 10  # within two slow tasks of the 1 ms low-pass
    assert np.all(outs["duty"][first:] == 16384)  # the zero vector: every duty 50 %


def test_perturbed_constant_is_caught(cbuild_dir):
    """A C build with k_adv off by one LSB must fail lock-step at a named state field."""
    bad = build_ctrl(cbuild_dir, ("FW_PERTURB_K_ADV=1",))
    ins = fuzz_inputs("random", 500, 3)
    ins["adc"] = 2048 + (ins["adc"] - 2048) // 16  # moderate currents: nothing saturates
    res = lockstep.lockstep_inputs(bad, _cfg("fixed"), ins)
    assert res.mismatch is not None
    assert res.mismatch.field in {"state.v_alpha", "state.v_beta"}
    assert res.mismatch.golden != res.mismatch.c


@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_sanitized_driver_clean_and_identical(tmp_path):
    """The ASan + UBSan build (make ctrl-sanitized) over every fuzz kind: exit 0, no
    sanitizer report, the same states and outputs as the golden model."""
    fw = firmware_dir()
    subprocess.run(
        ["make", "-s", "-C", str(fw), f"BUILD_DIR={tmp_path}", "ctrl-sanitized"],
        check=True,
        capture_output=True,
    )
    driver = tmp_path / "asan" / "ctrl_driver"
    rec_t = np.dtype([("s", ctrl.ctrl_state_t), ("o", ctrl.ctrl_out_t)])  # packed, as written
    for policy, kind, code_max in [
        ("heuristic", "random", 4095),
        ("vesc", "stuck", 4095),
        ("external", "slew", 4095),
        ("fixed", "random", 65535),
    ]:
        cfg = _cfg(policy)
        ins = fuzz_inputs(kind, 2000, 11, code_max)
        (tmp_path / "in.bin").write_bytes(cfg.tobytes() + ins.tobytes())
        r = subprocess.run(
            [str(driver), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr
        assert "runtime error" not in r.stderr and "Sanitizer" not in r.stderr, r.stderr
        raw = (tmp_path / "out.bin").read_bytes()
        status = int(np.frombuffer(raw[:4], dtype=np.int32)[0])
        got = np.frombuffer(raw[4:], dtype=rec_t)
        st, _, hist, outs = lockstep.golden_run(cfg, ins)
        assert status == st == 0
        assert got.shape == (len(ins),)
        for k in range(len(ins)):
            if got["s"][k].tobytes() != hist[k].tobytes():
                d = lockstep.first_difference(hist[k], got["s"][k], "state")
                assert d is None, (policy, kind, k, d)
        assert np.array_equal(got["o"]["duty"], outs["duty"])


def test_actor_policy_without_a_model_same_status(mod):
    """Policy actor with no model (C NULL, golden mlp.EMPTY): both inits return 8."""
    cfg = _cfg("fixed")
    cfg[0]["vh"]["policy"] = 4
    res = lockstep.lockstep_inputs(mod, cfg, fuzz_inputs("random", 10, 0))
    assert (res.status_golden, res.status_c) == (8, 8)
