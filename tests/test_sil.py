"""SIL: the Python plant with the C controller. Lock-step identical to the golden model over
every evaluation scenario (short runs), for fixed V_h, the other policies and an exported
actor; the closed-loop trace (and so the metrics) identical to the golden run; the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from contracts import contract

from pirlhfi.export import export_run
from pirlhfi.sim import loop, metrics, scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.sim.params import SimPars
from pirlhfi.train.networks import Actor
from pirlhfi.verify import c_controller as cc
from pirlhfi.verify import lockstep, sil
from pirlhfi.verify.firmware import firmware_dir

PARS = SimPars()
SHORT = 0.3  # s per scenario in the full-suite lock-step (dynamic ones: their full duration)


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return cc.build_ctrl(cbuild_dir)


@pytest.fixture(scope="module")
def actor_export(tmp_path_factory):
    """A small random actor exported with the firmware's observation LSBs."""
    torch.manual_seed(0)
    mean = [0.0, 10.0, 100.0, 2.0, 2.0, 2.0]
    scale = [5.0, 20.0, 200.0, 5.0, 5.0, 1.0]
    actor = Actor(contract(6, 0.3, (16, 16), mean, scale))
    run_dir = tmp_path_factory.mktemp("run")
    export_run.save_actor(actor, run_dir)
    out = tmp_path_factory.mktemp("exp") / "export"
    from pirlhfi.export.quantize import QuantOptions

    export_run.export(run_dir, out, in_lsb=list(OBS_LSB), opts=QuantOptions(out_lsb=2.0**-12))
    return cc.load_export(out)


@pytest.fixture(scope="module")
def actor_mod(cbuild_dir, actor_export):
    return cc.build_ctrl(cbuild_dir, actor=actor_export)


@pytest.mark.parametrize("sc", scenarios.full(PARS).scenarios, ids=lambda s: s.name)
def test_every_scenario_lockstep_fixed_vh(mod, sc):
    duration = scenarios.FULL_TIMING[0] if sc.group == "dynamic" else SHORT
    res = sil.run_scenario(mod, PARS, CtrlPars(policy="fixed", vh_fixed=2.0), sc, duration)
    assert res.n_ticks == round(duration / PARS.timing.T_s)
    assert res.mismatch is None, str(res.mismatch)


@pytest.mark.parametrize("policy", ("heuristic", "vesc"))
def test_other_policies_lockstep(mod, policy):
    for sc in scenarios.quick(PARS).scenarios[:3]:
        res = sil.run_scenario(mod, PARS, CtrlPars(policy=policy), sc, SHORT)
        assert res.mismatch is None, (sc.name, str(res.mismatch))


def test_actor_lockstep_every_scenario(actor_mod, actor_export):
    """The embedded actor inside the C ISR equals the golden one on every scenario, and its
    dV_h (read as a delta) really moves V_h (the comparison is not vacuous)."""
    cp = CtrlPars(policy="actor", actor_out_lsb=actor_export.out_lsb, vh_command="delta")
    vh_span = 0.0
    for sc in scenarios.full(PARS).scenarios:
        res = sil.run_scenario(actor_mod, PARS, cp, sc, 0.2, actor=actor_export)
        assert res.mismatch is None, (sc.name, str(res.mismatch))
        assert res.latency_actor["n"] == 200
        vh_span = max(vh_span, float(np.ptp(res.trace["V_h"])))
    assert vh_span > 0.1


def test_actor_target_command_lockstep(actor_mod, actor_export):
    """The embedded actor's output read as a target (the default vh_command): C == golden too."""
    cp = CtrlPars(policy="actor", actor_out_lsb=actor_export.out_lsb)
    for sc in scenarios.quick(PARS).scenarios[:3]:
        res = sil.run_scenario(actor_mod, PARS, cp, sc, 0.2, actor=actor_export)
        assert res.mismatch is None, (sc.name, str(res.mismatch))


def test_closed_loop_trace_and_metrics_identical_to_golden(mod, actor_mod, actor_export):
    sc = scenarios.quick(PARS).scenarios[1]
    over, plant_pars = scenarios.plant_overrides(PARS, [sc]), scenarios.plant_pars(PARS, sc)
    cases = [(mod, CtrlPars(policy="fixed"), None)]
    cases.append((actor_mod, CtrlPars(policy="actor", actor_out_lsb=actor_export.out_lsb),
                  actor_export))  # fmt: skip
    for m, cp, ea in cases:
        res = sil.run_scenario(m, PARS, cp, sc, 0.3, seed=3, actor=ea)
        model = None if ea is None else cc.mlp_model_from_c(m, cc.actor_pointer(m, ea))
        gold, _ = loop.run(PARS, loop.golden(PARS, cp, 1, model), sc.speed, sc.load, 0.3,
                           seed=3, plant_overrides=over)  # fmt: skip
        assert res.mismatch is None
        assert set(res.trace) == set(gold)
        for key in gold:
            assert np.array_equal(res.trace[key], gold[key]), key
        one = {k: (v if k == "t" else v[:, 0]) for k, v in res.trace.items()}
        g1 = {k: (v if k == "t" else v[:, 0]) for k, v in gold.items()}
        assert metrics.summarize(one, plant_pars, 0.1) == metrics.summarize(g1, plant_pars, 0.1)


def test_perturbed_build_fails_in_closed_loop(cbuild_dir):
    bad = cc.build_ctrl(cbuild_dir, ("FW_PERTURB_K_ADV=1",))
    res = sil.run(bad, PARS, None, 100.0, 1.0, 0.05)
    assert res.mismatch is not None and res.mismatch.tick >= 0
    assert res.mismatch.field.startswith("state.")


def test_latency_is_measured_in_c(mod):
    res = sil.run(mod, PARS, None, 50.0, 0.0, 0.05, lockstep=False, record=False)
    lat = res.latency_tick
    assert lat["n"] == 500
    assert 0.0 < lat["median_us"] <= lat["p99_us"] <= lat["max_us"]
    assert res.latency_slow["n"] == 50
    assert res.trace is None


def test_export_with_other_lsb_is_refused(actor_export, tmp_path):
    man = json.loads((actor_export.folder / "manifest.json").read_text())
    man["input"]["lsb_SI"][2] *= 2
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in actor_export.folder.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    (bad / "manifest.json").write_text(json.dumps(man))
    from pirlhfi.sim.errors import ModelFileError

    with pytest.raises(ModelFileError, match="observation formats"):
        cc.load_export(bad)


def test_cli_writes_simulate_files(tmp_path, cbuild_dir, actor_export):
    from pirlhfi.cli import main

    out = tmp_path / "sil"
    name = scenarios.quick(PARS).scenarios[0].name
    argv = ["sil", str(actor_export.folder), "--scenario", name, "--duration", "0.1"]
    argv += ["--build-dir", str(cbuild_dir), "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "sil.json").read_text())
    row = summary["scenarios"][name]
    assert summary["policy"] == "actor" and row["mismatch"] is None
    assert row["latency_actor_call"]["n"] == 100
    for f in ("trace.npz", "trace.json", "ctrl_trace.npz", "metrics.json"):
        assert (out / name / f).is_file()
    assert main(["sil", "--scenario", "nope", "--out", str(out)]) == 2


def test_several_motors_match_the_golden_runner(mod):
    """The loop with the C controller of 3 motors (different start angles, V_h, speeds,
    loads) records what the loop with the golden controller records, and observes what it
    observes."""
    kw = {"theta_e": [0.0, 0.3, -0.5], "vh0": [1.0, 2.0, 3.0]}
    c = loop.Runner(PARS, sil.sil_controller(mod, PARS, None, 3), 1)
    g = loop.Runner(PARS, loop.golden(PARS, None, 3), 1)
    c.reset(**kw)
    g.reset(**kw)
    rc = c.advance(1500, [50.0, 100.0, 200.0], [0.0, 1.0, 2.0])
    rg = g.advance(1500, [50.0, 100.0, 200.0], [0.0, 1.0, 2.0])
    assert c.controller.mismatch is None
    for key in rg:
        assert np.array_equal(rc[key], rg[key]), key
    assert np.array_equal(c.observation(), g.observation())
    c_part = c.controller.primary
    assert c_part.tick_ns.shape == (4500,) and c_part.slow_ns.shape == (450,)


def test_masked_restart_and_state_snapshot_stay_in_lockstep(mod):
    """Restarting some motors (reset(mask=...)) and restoring a snapshot (set_state) keep the C
    and the golden model identical, and the C loop identical to the golden loop."""
    c = loop.Runner(PARS, sil.sil_controller(mod, PARS, CtrlPars(policy="external"), 2), 4)
    g = loop.Runner(PARS, loop.golden(PARS, CtrlPars(policy="external"), 2), 4)
    for r in (c, g):
        r.reset(vh0=[1.5, 3.0])
        r.advance(300, 100.0, 2.0, vh_cmd=[0.05, -0.05])
        r.reset(theta_e=[0.0, 0.2], vh0=[1.0, 2.5], mask=[False, True])
        snap = r.get_state()
        r.advance(200, 50.0, 1.0)
        r.set_state(snap)
    rc, rg = c.advance(400, 80.0, 1.0), g.advance(400, 80.0, 1.0)
    assert c.controller.mismatch is None
    for key in rg:
        assert np.array_equal(rc[key], rg[key]), key


def _random_inputs(n: int, seed: int) -> np.ndarray:
    """Full-range random 12-bit ADC codes with a stretch of maximum slew, random references."""
    from pirlhfi.sim.fw_ref import ctrl

    rng = np.random.default_rng(seed)
    ins = np.zeros(n, dtype=ctrl.ctrl_in_t)
    ins["adc"] = rng.integers(0, 4096, (n, 3))
    ins["adc"][n // 2 :] = np.where((np.arange(n - n // 2) % 2 == 0)[:, None], 0, 4095)
    ins["w_ref"] = rng.integers(-(1 << 20), 1 << 20, n)
    ins["adc_vdc"] = rng.integers(1229, 3277, n)  # the DC link at 0.6..1.6 x nominal (12 bits)
    return ins


def test_actor_fuzzed_adc_identical_and_sanitizer_clean(actor_mod, actor_export, tmp_path):
    """Fuzzed ADC input with the embedded actor: C == golden through cffi, and the ASan +
    UBSan driver linked with the export's weights runs clean with the same bytes."""
    import shutil
    import subprocess

    from pirlhfi.sim.ctrl_pars import build_cfg
    from pirlhfi.sim.fw_ref import ctrl

    cfg = build_cfg(CtrlPars(policy="actor", actor_out_lsb=actor_export.out_lsb), PARS, 1)
    ins = _random_inputs(3000, 5)
    res = lockstep.lockstep_inputs(actor_mod, cfg, ins, actor_export)
    assert res.status_c == 0 and res.mismatch is None, str(res.mismatch)
    if shutil.which("make") is None:
        return
    fw = firmware_dir()
    cmd = ["make", "-s", "-C", str(fw), f"BUILD_DIR={tmp_path}", "ctrl-sanitized"]
    cmd += [f"GEN_DIR={actor_export.folder}", f"MODEL_PREFIX={actor_export.prefix}"]
    subprocess.run(cmd, check=True, capture_output=True)
    (tmp_path / "in.bin").write_bytes(cfg.tobytes() + ins.tobytes())
    r = subprocess.run(
        [str(tmp_path / "asan" / "ctrl_driver"), str(tmp_path / "in.bin"), str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and r.stderr == "", r.stderr
    raw = (tmp_path / "o").read_bytes()
    got = np.frombuffer(raw[4:], dtype=[("s", ctrl.ctrl_state_t), ("o", ctrl.ctrl_out_t)])
    model = cc.mlp_model_from_c(actor_mod, cc.actor_pointer(actor_mod, actor_export))
    _, _, hist, outs = lockstep.golden_run(cfg, ins, model)
    assert np.array_equal(got["o"]["duty"], outs["duty"])
    assert np.array_equal(got["s"]["actor_out"], hist["actor_out"])
    assert len(np.unique(hist["actor_out"])) > 1  # the actor ran on varied observations
    for k in range(0, len(ins), 97):
        assert lockstep.first_difference(hist[k], got["s"][k], "state") is None
