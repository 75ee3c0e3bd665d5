"""Start-up from any angle, lock-loss recovery and the back-EMF handover in the closed loop
(golden model on the plant), the C twin in lock-step on the new scenarios, and the
evaluation/report of `pirlhfi startup`."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi import config
from pirlhfi.sim import loop, metrics, scenarios
from pirlhfi.sim.ctrl_pars import PAPER_OFF, CtrlPars, paper_setup
from pirlhfi.sim.fw_ref import ctrl, startup
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.train import startup_eval, startup_report

LINEAR = SimPars()
DSAT = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
ANGLES = np.radians([0.0, 75.0, 150.0, 195.0, 260.0, 330.0])


def _err_deg(tr):
    return np.degrees(metrics.position_error(tr["theta_e"], tr["theta_e_hat"]))


@pytest.mark.parametrize("load", [0.0, 5.0])
def test_any_start_angle_locks_with_the_right_polarity(load):
    """Six start angles on Table 1 with d-axis saturation (the start set's speed: rest for
    0.1 s, then forward): the pulses decide the polarity from the saturation, the estimate is
    within 20° e of the rotor 30 ms after the start and stays there; at no load the rotor
    turns back by less than 30° e (the speed loop dithers at rest: the angle itself is not
    controlled; with half load hanging on the shaft from t = 0 it rolls
    back until torque is built: less than 270° e)."""
    tr, r = loop.run(DSAT, CtrlPars(), scenarios.START_SPEED, load, 0.2, n=len(ANGLES),
                     seed=1, theta_e0=ANGLES)  # fmt: skip
    assert np.all(r.controller.states["su"]["result"] == startup.FROM_SATURATION)
    err = _err_deg(tr)
    assert np.all(np.abs(err[300:]) < 20.0)
    back = [metrics.wrong_way_deg(tr["theta_e"][:, k]) for k in range(len(ANGLES))]
    assert max(back) < (30.0 if load == 0 else 270.0)
    assert np.all(r.controller.states["lock"]["events"] == 0)


def test_a_linear_machine_gives_no_polarity_and_the_detector_catches_a_wrong_side():
    """Without d-axis saturation the pulses find the axis but not the side (INCONCLUSIVE, the
    prior's side kept): a rotor at 150° e starts locked at θ + π; asked to turn, the wrong
    torque direction is detected (POLARITY or TORQUE: a FLIP) and the lock recovered."""
    th = math.radians(150.0)
    tr, r = loop.run(LINEAR, CtrlPars(), "ramp:0.02:0.1:0:100", "0", 0.4, theta_e0=th)
    s = r.controller.states[0]
    assert s["su"]["result"] == startup.INCONCLUSIVE
    err = _err_deg(tr)[:, 0]
    k = int(np.argmax(tr["mode"][:, 0] != ctrl.DETECT)) + 1
    assert abs(abs(err[k]) - 180.0) < 30.0  # locked on the wrong side
    assert s["lock"]["events"] >= 1
    assert np.all(np.abs(err[-1000:]) < 20.0)


def test_provoked_lock_loss_is_detected_and_recovered_within_200_ms():
    """The estimate turned by 180° at 50 rpm, half load: an event within 50 ms and the error
    back within 20° e to the end within 200 ms."""
    sc = next(s for s in scenarios.speed_range(DSAT).scenarios if s.upset_s is not None)
    tr, _ = loop.run(DSAT, CtrlPars(), sc.speed, sc.load, sc.upset_s + 0.4, upset=sc.upset)
    one = {k: v[:, 0] for k, v in tr.items() if k != "t"}
    row = startup_eval.range_row(one, sc, DSAT.timing.T_s)
    assert row["detected"] >= 1 and row["undetected"] == 0
    assert row["detect_ms"] < 50.0
    assert row["recovery_ms"] is not None and row["recovery_ms"] < 200.0


def test_handover_takes_the_carrier_off_at_speed_and_back():
    """0 -> 1000 rpm -> 0 at no load: the EMF mode is reached and left, V_h is 0 in it and the
    policy's V_h (2 V) everywhere in the HFI mode, the lock holds throughout."""
    tr, _ = loop.run(DSAT, CtrlPars(), "ramp:0.05:0.35:0:1000,ramp:0.45:0.75:1000:0", "0", 0.9)
    mode, vh = tr["mode"][:, 0], tr["V_h"][:, 0]
    assert np.any(mode == ctrl.EMF) and mode[-1] == ctrl.HFI
    assert np.all(vh[mode == ctrl.EMF] == 0.0)
    assert np.all(vh[mode == ctrl.HFI] == 2.0)
    assert np.all(np.abs(_err_deg(tr)[500:, 0]) < 25.0)
    assert tr["lock_events"][-1, 0] == 0


HUB_STEP = scenarios.Scenario(
    "hub48_loadstep_400rpm_83%Tn", "range", "ramp:0:0.15:0:400", "step:0.3:0:5", event_s=0.3
)  # the issue's case: 400 rpm is inside hub48's handover band, the step drops it below


def _hub_step_trace():
    from pirlhfi.sim import presets
    from pirlhfi.sim.scenario_run import ScenarioRun

    pars = presets.plant("hub48")
    return ScenarioRun(pars, loop.golden(pars, CtrlPars(), 1), [HUB_STEP], 1.0).drive()


def test_hub_motor_load_step_in_the_handover_band_keeps_the_estimate():
    """hub48 (L_q / L_d 2.3, no d-axis saturation) at 400 rpm, 0 -> 5 N·m at 0.3 s: the speed
    falls out of the blend to HFI and comes back into it at 0.95 I_n, where the EMF
    observer's magnitude correction had a loop gain of 2.3 (fw_ref/emf.py): the estimate stays
    within 15° e (RMS <= 5° e from 0.2 s), the drive never turns backwards and the detector
    never acts. Before: RMS 36° e, a RESEED to θ + 161°, −716 rpm."""
    tr = _hub_step_trace()
    t, mode = tr["t"], tr["mode"][:, 0]
    err = _err_deg(tr)[:, 0]
    rpm = tr["w_m"][:, 0] * 60 / (2 * math.pi)
    after = t >= 0.3
    assert np.any(mode[after] == ctrl.HFI) and np.any(mode[after] == ctrl.BLEND)
    assert math.sqrt(np.mean(err[t >= 0.2] ** 2)) <= 5.0
    assert np.max(np.abs(err[t >= 0.2])) <= 15.0
    assert np.min(rpm[t >= 0.15]) > 100.0
    assert tr["lock_events"][-1, 0] == 0


def test_paper_setup_is_the_first_controller():
    """With start-up, lock recovery and handover off the controller starts in HFI at
    theta_hat = 0 and stays there: mode HFI, no blend, the carrier at the policy's V_h."""
    cp = paper_setup(CtrlPars())
    tr, r = loop.run(LINEAR, cp, "ramp:0:0.1:0:500", "2", 0.3, theta_e0=0.3)
    assert np.all(tr["mode"] == ctrl.HFI) and np.all(tr["blend"] == 0.0)
    assert np.all(tr["V_h"] == tr["V_h_policy"])
    assert r.controller.states["lock"]["events"][0] == 0


def test_pipeline_presets_pin_the_paper_setup():
    """Every shipped pipeline preset runs the paper's controller (the pipeline reproduces the
    paper); a plant preset gets the drive defaults (all three on)."""
    for name in config.pipeline_presets():
        cp = config.load(name).ctrl
        assert cp == paper_setup(cp), name
    cp = config.load("table1").ctrl
    assert all(getattr(cp, f) for f in PAPER_OFF)


def test_start_and_range_sets():
    """24 angles × 2 loads; the range set's ramps reach 2000 rpm and the loaded voltage limit
    (≈ 1,100 rpm on Table 1 with R_s 0.4 Ω), the load step sits inside the handover band."""
    st = scenarios.start(LINEAR)
    assert len(st.scenarios) == 48
    assert sorted({s.theta0_deg for s in st.scenarios}) == list(scenarios.START_ANGLES_DEG)
    rg = {s.name: s for s in scenarios.speed_range(LINEAR).scenarios}
    top = scenarios.voltage_limit_rpm(LINEAR, 5.0)
    assert 1000.0 <= top <= 1120.0
    assert f"ramp_0-{top:g}rpm_50%Tn" in rg and "ramp_0-2000rpm" in rg
    cp = CtrlPars()
    x = next(s for s in rg if s.startswith("loadstep_"))
    rpm = float(x.split("_")[1].removesuffix("rpm"))
    band = [v / LINEAR.motor.psi_f / LINEAR.motor.n_p * 60 / (2 * math.pi) for v in
            (cp.emf_v_lo, cp.emf_v_hi)]  # fmt: skip
    assert band[0] < rpm < band[1]
    assert scenarios.select(LINEAR, ["start"]).names == st.names


def test_metrics_of_a_synthetic_trace():
    """time_to_lock, wrong_way_deg, band_rms_deg and the hysteresis lock-loss count on traces
    built by hand."""
    T_s = 1e-4
    err = np.zeros(1000)
    err[100:150] = math.radians(60.0)  # one loss
    err[150:160] = math.radians(30.0)
    err[160:170] = math.radians(50.0)  # swinging around 45°: the same loss
    err[400:420] = math.radians(-90.0)  # a second loss after re-locking
    assert metrics.time_to_lock(err, T_s, 20.0) == pytest.approx(420 * T_s)
    assert metrics.time_to_lock(err, T_s, 100.0) == 0.0
    assert list(startup_eval.lock_loss_entries(err, 0)) == [100, 400]
    th = np.mod(np.concatenate([np.linspace(0, -1.0, 50), np.linspace(-1.0, 3.0, 50)]), 2 * np.pi)
    assert metrics.wrong_way_deg(th, 1.0) == pytest.approx(math.degrees(1.0))
    assert metrics.wrong_way_deg(th, -1.0) == pytest.approx(math.degrees(3.0))
    w = np.array([10.0, 10.0, 100.0, 100.0])
    e = np.radians([1.0, -1.0, 3.0, 4.0])
    out = metrics.band_rms_deg(e, w, [0.0, 50.0, 200.0, 300.0])
    assert out[0] == pytest.approx((1.0, 2)) and out[1][1] == 2
    assert out[1][0] == pytest.approx(math.sqrt(12.5)) and math.isnan(out[2][0])


def test_range_row_scores_up_to_the_fault_trip():
    """After a trip the observers are stopped: an error that grows in the safe state is no lock
    loss, the speeds after the trip are the load's (top_rpm_in_fault), and the row names the
    trip; before the trip a loss still counts."""
    from pirlhfi.sim.fw_ref import fault

    T_s, K, kf = 1e-4, 4000, 2500
    sc = scenarios.speed_range(DSAT).scenarios[0]
    w_m = np.full(K, 2 * math.pi * 500 / 60)
    w_m[kf:] = 2 * math.pi * 3000 / 60  # the load spins the rotor in the safe state
    tr = {"theta_e": np.zeros(K), "theta_e_hat": np.zeros(K), "w_e": w_m * 4, "w_m": w_m}
    tr |= {"mode": np.zeros(K), "lock_events": np.zeros(K), "V_h": np.zeros(K)}
    tr |= {"fault": np.zeros(K), "blend": np.zeros(K)}
    tr["theta_e_hat"][kf + 100 :] = math.radians(170.0)
    tr["fault"][kf:] = fault.OVERSPEED
    row = startup_eval.range_row(tr, sc, T_s)
    assert row["true_lock_losses"] == 0 and row["undetected"] == 0
    assert row["top_rpm"] == pytest.approx(500.0) and row["top_rpm_in_fault"] == pytest.approx(3000)
    assert row["fault_name"] == fault.NAMES[fault.OVERSPEED]
    assert row["t_fault_s"] == pytest.approx(kf * T_s)
    tr["theta_e_hat"][1000:1100] = math.radians(90.0)  # a loss while in control
    assert startup_eval.range_row(tr, sc, T_s)["true_lock_losses"] == 1
    del tr["fault"]  # no fault in the trace: the whole trace is the controller's
    assert startup_eval.range_row(tr, sc, T_s)["true_lock_losses"] == 2


def test_report_files(tmp_path):
    """The report of two plants: the files, a table row per start angle and load, the
    range and band tables."""
    row = {"scenario": "s", "group": "start", "theta0_deg": 0.0, "load": "0", "polarity_ok": True}
    row |= {"detect_ms": 6.6, "err_at_detect_deg": 1.0, "time_to_lock_ms": 6.6}
    row |= {"wrong_way_deg": 2.0, "lock_events": 0, "final_err_deg": 0.5}
    rows = [row | {"theta0_deg": a, "load": ld} for ld in ("0", "5") for a in (0.0, 15.0)]
    rng = {"scenario": "lockloss", "group": "range", "theta0_deg": 0.0, "load": "5"}
    rng |= {"true_lock_losses": 1, "detected": 1, "undetected": 0, "vh_emf_max_v": 0.0}
    rng |= {"emf_share": 0.1, "top_rpm": 500.0, "rms_err_deg": 3.0, "detect_ms": 5.0}
    rng |= {"recovery_ms": 11.0, "peak_err_deg": 170.0, "fault_name": "overspeed"}
    rng |= {"t_fault_s": 0.25, "top_rpm_in_fault": 900.0}
    bands = [{"rpm_lo": 0.0, "rpm_hi": 50.0, "rms_err_deg": 2.5, "samples": 10}]
    res = {"start": rows, "range": [rng], "bands": bands}
    files = startup_report.write(tmp_path, {"a": res, "b": res}, {"seed": 0, "what": "x"})
    assert all((tmp_path / f).is_file() for f in files)
    text = (tmp_path / "startup.md").read_text(encoding="utf-8")
    assert text.count("| 15 |") == 2 and "## a" in text and "| lockloss | 1 | 1 | 0 |" in text
    assert "| overspeed at 0.250 | 900 |" in text
    assert (tmp_path / "start.csv").read_text().count("\n") == 1 + 2 * len(rows)


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    from pirlhfi.verify.c_controller import build_ctrl

    return build_ctrl(cbuild_dir)


SIL_CASES = ["start_195deg_50%Tn", "start_60deg_0%Tn", "lockloss_50rpm_50%Tn"]
SIL_CASES += ["reversal_500rpm_50%Tn"]


@pytest.mark.parametrize("name", SIL_CASES)
def test_new_scenarios_lockstep(mod, name):
    """The C controller and the golden model identical on every tick of new scenarios (the
    range ones cut to 1.3 s: pulses, HFI, blend, EMF, the upset and the re-alignments)."""
    from pirlhfi.verify import sil

    sets = (scenarios.start(DSAT), scenarios.speed_range(DSAT))
    sset, sc = next((s, c) for s in sets for c in s.scenarios if c.name == name)
    res = sil.run_scenario(mod, DSAT, CtrlPars(), sc, min(sset.duration, 1.3), record=True)
    assert res.mismatch is None, str(res.mismatch)
    modes = set(np.unique(res.trace["mode"]).astype(int))
    assert ctrl.DETECT in modes and ctrl.HFI in modes


def test_hub_motor_load_step_lockstep(mod):
    """The C controller in the loop on the hub48 load step, the golden model checked against
    it every tick (through the hand-back to HFI and the return to the blend); the C holds the
    estimate as the golden model does (RMS <= 5° e from 0.2 s, no lock-loss action)."""
    from pirlhfi.sim import presets
    from pirlhfi.verify import sil

    res = sil.run_scenario(mod, presets.plant("hub48"), CtrlPars(), HUB_STEP, 1.0, record=True)
    assert res.mismatch is None, str(res.mismatch)
    tr = res.trace
    assert {ctrl.HFI, ctrl.BLEND} <= set(np.unique(tr["mode"]).astype(int))
    assert math.sqrt(np.mean(_err_deg(tr)[tr["t"] >= 0.2, 0] ** 2)) <= 5.0
    assert tr["lock_events"][-1, 0] == 0


def fuzz_inputs(kind: str, n: int, seed: int, code_max: int = 4095) -> np.ndarray:
    """ADC codes uniform ('random') or with one phase stuck at a rail in turn ('stuck'),
    random speed references and amplitude commands."""
    rng = np.random.default_rng(seed)
    ins = np.zeros(n, dtype=ctrl.ctrl_in_t)
    adc = rng.integers(0, code_max + 1, (n, 3))
    if kind == "stuck":
        for j in range(3):
            adc[j * n // 3 : (j + 1) * n // 3, j] = code_max * (j % 2)
    ins["adc"] = adc
    ins["w_ref"] = rng.integers(-(1 << 20), 1 << 20, n)
    ins["vh_cmd"] = rng.integers(-2000, 2000, n)
    ins["adc_vdc"] = rng.integers(1229, 3277, n)  # the DC link at 0.6..1.6 x nominal (12 bits)
    return ins


TRIPPY = CtrlPars(lock_tl_pu=0.01, lock_err_rad=0.001, lock_ms=1.0, lock_holdoff_ms=2.0,
                  lock_v_pol=0.01, lock_emf_deg=1.0, emf_v_lo=0.1, emf_v_hi=0.2,
                  emf_hyst_v=0.02, emf_fade_ms=1.0, fault=False)  # fmt: skip
# (fault=False: the supervisor would latch the safe state after the first few actions)


# only the tracking condition can trip, and below a high w_slow: the pulses again and again
REACQ = CtrlPars(lock_err_rad=0.001, lock_ms=1.0, lock_holdoff_ms=2.0, handover=False,
                 emf_v_lo=20.0, emf_v_hi=21.0, fault=False)  # fmt: skip


@pytest.mark.parametrize("kind", ["random", "stuck"])
def test_fuzzed_inputs_through_the_state_machine_identical(mod, kind):
    """Fuzzed ADC codes with detectors that trip on almost anything (every action, again and
    again, ROLLBACK and, without it, the pulses restarted, the blend moving): C and golden
    identical every tick."""
    from pirlhfi.sim.ctrl_pars import build_cfg
    from pirlhfi.verify import lockstep

    acts, modes = set(), set()
    for cp, roll in ((TRIPPY, True), (REACQ, True), (REACQ, False)):
        cfg = build_cfg(cp, LINEAR, 1)
        if not roll:
            cfg["lock"]["roll_age"] = 0  # no ROLLBACK: the tracking condition re-acquires
        ins = fuzz_inputs(kind, 4000, seed=21)
        res = lockstep.lockstep_inputs(mod, cfg, ins)
        assert res.status_c == 0 and res.mismatch is None, str(res.mismatch)
        _, _, hist, _ = lockstep.golden_run(cfg, ins)
        assert hist["lock"]["events"][-1] > 10
        acts |= set(np.unique(hist["lock"]["last"]).tolist())
        modes |= set(np.unique(hist["mode"]).tolist())
    assert acts >= {1, 2, 3, 5} and modes == {0, 1, 2, 3}


@pytest.mark.parametrize("kind", ["random", "closed-loop"])
def test_paper_setup_skips_the_emf_observer_and_keeps_every_output(mod, kind):
    """With handover and lock recovery off the EMF observer does not run (ctrl.emf_used). The
    same cfg with the detector enabled but unable to trip takes the drive path (the observer
    runs and is pinned every tick, the detector every slow task) and must give the same
    duties and the same state outside the observer, e_emf, the detector's counters and its
    snapshots; the C
    equals the golden model on both paths; the detector's block sums stay 0 while it is off."""
    from pirlhfi.sim.ctrl_pars import build_cfg
    from pirlhfi.verify import lockstep
    from pirlhfi.verify.pil_isr import episode_inputs

    skip = build_cfg(paper_setup(CtrlPars()), LINEAR, 1)
    run = skip.copy()
    run["lock"] = build_cfg(CtrlPars(), LINEAR, 1)["lock"]
    never = (1 << 31) - 1
    for f in ("tl_trip", "e_trip", "v_pol"):
        run["lock"][f] = never  # no condition can hold; EMF needs a blend (handover is off)
    assert not ctrl.emf_used(skip[0]) and ctrl.emf_used(run[0])
    if kind == "random":
        ins = fuzz_inputs("random", 3000, seed=4)
    else:
        ins = episode_inputs(3000, 0, paper_setup(CtrlPars()))[1]
    hist = {}
    for name, cfg in (("skip", skip), ("run", run)):
        st, _, hist[name], out = lockstep.golden_run(cfg, ins)
        assert st == 0
        hist[name + "_duty"] = out["duty"]
        res = lockstep.lockstep_inputs(mod, cfg, ins)
        assert res.status_c == 0 and res.mismatch is None, str(res.mismatch)
    assert np.array_equal(hist["skip_duty"], hist["run_duty"])
    held = ("emf", "e_emf", "lock", "acc_e", "acc_vq", "snap_new", "snap_ok")
    for f in [f for f in ctrl.ctrl_state_t.names if f not in held]:
        assert np.array_equal(hist["skip"][f], hist["run"][f]), f
    assert np.all(hist["skip"]["emf"]["theta"] == 0) and np.all(hist["skip"]["e_emf"] == 0)
    assert np.all(hist["skip"]["acc_e"] == 0) and np.all(hist["skip"]["acc_vq"] == 0)
    assert np.count_nonzero(hist["run"]["acc_e"]) > 0
    assert np.count_nonzero(hist["run"]["emf"]["theta"]) > len(ins) // 2  # it did run
    assert hist["run"]["lock"]["events"][-1] == 0


def test_state_machine_sanitizer_clean(tmp_path):
    """The ASan + UBSan build of the controller over the same fuzz with the tripping
    detector: no sanitizer report, the same bytes as the golden model."""
    import shutil
    import subprocess

    from pirlhfi.sim.ctrl_pars import build_cfg
    from pirlhfi.verify import lockstep
    from pirlhfi.verify.firmware import firmware_dir

    if shutil.which("make") is None:
        pytest.skip("make not installed")
    subprocess.run(["make", "-s", "-C", str(firmware_dir()), f"BUILD_DIR={tmp_path}",
                    "ctrl-sanitized"], check=True, capture_output=True)  # fmt: skip
    for cp in (TRIPPY, REACQ):
        cfg = build_cfg(cp, LINEAR, 1)
        ins = np.concatenate([fuzz_inputs(k, 1500, 22, 65535) for k in ("random", "stuck")])
        (tmp_path / "in.bin").write_bytes(cfg.tobytes() + ins.tobytes())
        r = subprocess.run([str(tmp_path / "asan" / "ctrl_driver"), str(tmp_path / "in.bin"),
                            str(tmp_path / "out.bin")], capture_output=True, text=True)  # fmt: skip
        assert r.returncode == 0 and "runtime error" not in r.stderr, r.stderr
        assert "Sanitizer" not in r.stderr, r.stderr
        rec_t = np.dtype([("s", ctrl.ctrl_state_t), ("o", ctrl.ctrl_out_t)])
        got = np.frombuffer((tmp_path / "out.bin").read_bytes()[4:], dtype=rec_t)
        _, _, hist, outs = lockstep.golden_run(cfg, ins)
        for k in range(len(ins)):
            d = lockstep.first_difference(hist[k], got["s"][k], "state")
            assert d is None, (k, d)
        assert np.array_equal(got["o"]["duty"], outs["duty"])


def test_new_scenario_on_the_emulated_cortex_m4(tmp_path):
    """The recorded inputs of a start (pulses, polarity, HFI) and of the provoked lock loss
    (1.1 s: the upset, as recorded, and its recovery) through the Cortex-M4 build: every
    state byte and duty equal to the golden model's after every tick."""
    import shutil

    from pirlhfi.sim.scenario_run import upset_tick
    from pirlhfi.verify.pil_isr import lockstep_arm, scenario_inputs

    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed")
    sets = (scenarios.start(DSAT), scenarios.speed_range(DSAT))
    for name, duration in (("start_195deg_50%Tn", 0.1), ("lockloss_50rpm_50%Tn", 1.1)):
        sc = next(c for s in sets for c in s.scenarios if c.name == name)
        cfg, ins = scenario_inputs(DSAT, CtrlPars(), sc, duration)
        up = None if sc.upset is None else (upset_tick(DSAT, sc), sc.upset[1])
        res = lockstep_arm(cfg, ins, tmp_path / "pil", upset=up)
        assert res["status"] == 0 and res["mismatches"] == 0, res
        if up is not None:  # the replay is the recorded run: the same detection happened
            assert res["events"] >= 1


def test_square_wave_injection_tracks_and_is_lockstep(mod):
    """Square-wave injection (±2 V on alternate ticks) at 100 rpm and half load: the RMS
    error within 8° e (the sine carrier's is about 3° e) with the paper's setup, and with the
    drive defaults from 200° e; C and golden identical every tick."""
    from pirlhfi.verify import sil

    for cp, th in ((paper_setup(CtrlPars(injection="square")), 0.3),
                   (CtrlPars(injection="square"), math.radians(200.0))):  # fmt: skip
        res = sil.run(mod, DSAT, cp, "ramp:0.1:0.15:0:100", "ramp:0.1:0.2:0:5", 0.5, theta_e0=th)
        assert res.mismatch is None, str(res.mismatch)
        err = _err_deg(res.trace)[2500:, 0]
        assert np.sqrt(np.mean(err**2)) < 8.0
        assert np.all(res.trace["V_h"][2500:, 0] == 2.0)


def test_range_row_top_speed_on_a_trip_at_the_first_tick():
    """A trip on tick 0: the top speed in control is that tick's, not the whole trace's (the
    load's speeds after it are top_rpm_in_fault)."""
    from pirlhfi.sim.fw_ref import fault

    T_s, K = 1e-4, 4000
    sc = scenarios.speed_range(DSAT).scenarios[0]
    w_m = np.full(K, 2 * math.pi * 3000 / 60)
    w_m[0] = 2 * math.pi * 100 / 60
    tr = {"theta_e": np.zeros(K), "theta_e_hat": np.zeros(K), "w_e": w_m * 4, "w_m": w_m}
    tr |= {"mode": np.zeros(K), "lock_events": np.zeros(K), "V_h": np.zeros(K)}
    tr |= {"fault": np.full(K, fault.OVERSPEED), "blend": np.zeros(K)}
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):  # no scored span: RMS nan
        row = startup_eval.range_row(tr, sc, T_s)
    assert row["top_rpm"] == pytest.approx(100.0)
    assert row["top_rpm_in_fault"] == pytest.approx(3000.0) and row["t_fault_s"] == 0.0
