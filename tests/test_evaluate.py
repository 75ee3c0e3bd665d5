"""Evaluation scenarios, metrics, aggregation, report and the `pirlhfi evaluate` command."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from pirlhfi.cli import main
from pirlhfi.sim import profiles, scenarios
from pirlhfi.sim.machine import HEADROOM_V, voltage_margin
from pirlhfi.sim.params import SimPars
from pirlhfi.train import baselines, evaluate
from pirlhfi.train.reward import RewardPars

PARS = SimPars()


def test_full_scenario_list_covers_the_protocol():
    ss = scenarios.full(PARS)
    names = ss.names
    assert len(set(names)) == len(names)
    t = np.arange(0, ss.duration, 1e-3)
    top = {s.name: profiles.parse(s.speed).at(t).max() for s in ss.scenarios}
    load = {s.name: profiles.parse(s.load).at(t).max() for s in ss.scenarios}
    assert min(top.values()) == 0 and max(top.values()) == 500
    assert any(0 < v < 50 for v in top.values())
    for s in ss.scenarios:
        assert 0 <= load[s.name] <= PARS.motor.T_n
        if s.group == "steady":  # the operating point keeps the voltage headroom at V_h = 4 V
            assert voltage_margin(PARS, top[s.name], load[s.name], 4.0) >= HEADROOM_V - 1e-9
    groups = {s.group for s in ss.scenarios}
    assert groups == {"steady", "dynamic", "robust-R", "robust-noise"}
    assert any("step" in s.speed for s in ss.scenarios) and any(
        "step" in s.load for s in ss.scenarios
    )
    for s in ss.scenarios:
        if s.group.startswith("robust"):
            assert s.twin in names and (s.R_s_factor == 1.15 or s.noise_factor == 2.0)
    (thd,) = [s for s in ss.scenarios if s.thd]
    assert top[thd.name] == 100 and load[thd.name] == pytest.approx(PARS.motor.T_n)


def test_windows_cut_the_scored_span_at_the_profiles_breakpoints():
    """A steady scenario is one window; a breakpoint inside the span (a speed step, a ramp's
    end, a load ramp's start and end) starts a new one; breakpoints outside are ignored."""
    ss = scenarios.full(PARS)
    by = {s.name: scenarios.windows(s, ss.settle_s, ss.duration) for s in ss.scenarios}
    span = (ss.settle_s, ss.duration)
    assert all(by[s.name] == [span] for s in ss.scenarios if s.group == "steady")
    assert by["step_100-400rpm"] == [(0.35, 0.5), (0.5, 0.85)]
    assert by["loadramp_50rpm"] == [(0.35, 0.4), (0.4, 0.7), (0.7, 0.85)]
    sc = scenarios.Scenario("x", "dynamic", "ramp:0:0.2:0:100", "step:0.85:0:1")
    assert scenarios.windows(sc, 0.35, 0.85) == [span]


def test_mean_cost_by_hand():
    """A constant 0.01 rad error, a carrier on T_e (0.05 N·m) and i_d (0.4 A): mode "all" by
    the first design's formulas, mode "carrier" by the carrier's own costs (sim/hf.py)."""
    T_s, n = PARS.timing.T_s, 600
    inc = 2 * math.pi * round(PARS.timing.f_h * T_s * 2**32) / 2**32
    ph = np.arange(n) * inc
    car = np.sin(ph + 0.4)
    trace = {
        "theta_e": np.full(n, 1.0),
        "theta_e_hat": np.full(n, 1.0 - 0.01),
        "T_e": 5.0 + 0.05 * car,
        "i_d": 0.4 * car,
        "i_q": np.full(n, 20.0),
        "carrier_phase": ph,
    }
    m = PARS.motor
    rp = RewardPars(hf="all")
    got = evaluate.mean_cost(trace, PARS, rp, settle_s=0.01)
    steps = (n - 100) // 10
    blocks = (0.05 * car[100 : 100 + 10 * steps]).reshape(steps, 10)
    loss = 1.5 * m.R_s * np.mean((0.4 * car[100 : 100 + 10 * steps]) ** 2)
    hand = rp.w1 * 1e-4 + rp.w2 * np.mean(np.ptp(blocks, axis=1) ** 2) + rp.w3 * loss
    assert got["mean_cost_J"] == pytest.approx(hand, rel=1e-6)
    rp = RewardPars()
    got = evaluate.mean_cost(trace, PARS, rp, settle_s=0.02)
    pattern = 0.05 * np.sin(ph[-25:] + 0.4)  # the carrier torque's sampled pattern
    B = m.iron.B_at_psi_f * m.L_d * 0.4 / m.psi_f
    f, fe = PARS.timing.f_h, m.iron
    iron = fe.mass * (fe.k_h * f * B**fe.alpha + fe.k_e * (f * B) ** 2 + fe.k_ex * (f * B) ** 1.5)
    cu = 1.5 * m.R_s * 0.4**2 / 2
    hand = rp.w1 * 1e-4 + rp.w2 * np.ptp(pattern) ** 2 + rp.w3 * (cu + iron)
    assert got["mean_cost_J"] == pytest.approx(hand, rel=1e-4)
    assert got["carrier_cu_w"] == pytest.approx(cu, rel=1e-5)
    # windows: the error doubles from 0.04 s on; only the angle term of J changes there
    trace["theta_e_hat"][400:] = 1.0 - 0.02
    got = evaluate.mean_cost(trace, PARS, rp, 0.02, windows=[(0.02, 0.04), (0.04, 0.06)])
    assert got["window_steps"] == [20, 20]
    w0, w1 = got["window_J"]
    assert w0 == pytest.approx(hand, rel=1e-4)
    assert w1 - w0 == pytest.approx(rp.w1 * (0.02**2 - 0.01**2), rel=1e-6)
    assert (w0 + w1) / 2 == pytest.approx(got["mean_cost_J"], rel=1e-12)
    assert got["carrier_fe_w"] == pytest.approx(iron, rel=1e-4)


@pytest.fixture(scope="module")
def quick_results():
    ss = scenarios.quick(PARS)
    pols = [baselines.train_policy(p) for p in ("fixed", "vesc")]
    res = evaluate.evaluate(pols, ss, PARS, [0, 1], progress=False)
    return ss, pols, res


def test_same_seed_same_result(quick_results):
    ss, pols, res = quick_results
    again = evaluate.run_policy(pols[0], ss, PARS, 0, progress=False)
    assert again.rows == res[0].rows


def test_aggregate_has_every_policy_and_scenario(quick_results):
    ss, pols, res = quick_results
    agg = evaluate.aggregate(res, ss, PARS.motor.T_n)
    assert set(agg) == {p.name for p in pols}
    for p in pols:
        assert set(agg[p.name]["scenarios"]) == set(ss.names)
        rms = [r.rows[0]["rms_pos_err_deg"] for r in res if r.policy == p.name]
        assert agg[p.name]["scenarios"][ss.names[0]]["rms_pos_err_deg"][0] == pytest.approx(
            np.mean(rms)
        )
    fixed = agg["fixed 2 V"]["summary"]
    assert fixed["vh_min"][0] == fixed["vh_max"][0] == 2.0
    assert "robust_R_pct" in fixed and "robust_noise_pct" in fixed


def test_paired_comparisons_against_fixed_2v_and_the_reference(quick_results):
    """Each policy against fixed 2 V and against the reference, over the nominal scenarios ×
    the two seeds: the difference of the policies' mean cost J of Table 2's summary."""
    from pirlhfi.train.report import comparisons, comparisons_csv, comparisons_markdown

    ss, pols, res = quick_results
    agg = evaluate.aggregate(res, ss, PARS.motor.T_n)
    rows = comparisons(res, pols, ss, "vesc")
    assert [(r["policy"], r["against"]) for r in rows] == [("vesc", "fixed 2 V"),
                                                           ("fixed 2 V", "vesc")]  # fmt: skip
    nominal = sum(s.group in ("steady", "dynamic") for s in ss.scenarios)
    for r in rows:
        ja, jb = (agg[r[k]]["summary"]["mean_cost_J"][0] for k in ("policy", "against"))
        assert r["diff"] == pytest.approx(ja - jb) and r["ratio"] == pytest.approx(ja / jb - 1)
        assert (r["n_scenarios"], r["n_seeds"]) == (nominal, 2)
        assert r["ci"][0] < r["diff"] < r["ci"][1]
    lo, hi = (100 * x for x in rows[0]["ci_ratio"])
    assert f"[{lo:+.2f}, {hi:+.2f}] %" in comparisons_markdown(rows)
    assert comparisons_csv(rows).splitlines()[0].startswith("policy,against,mean_J,")


def test_evaluate_command_writes_the_report(tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(["evaluate", "--quick", "--seeds", "1", "--no-progress",
                 "--policy", "fixed", "--policy", "heuristic", "--out", str(out)])  # fmt: skip
    assert code == 0
    md = (out / "table2.md").read_text(encoding="utf-8")
    for name in ["fixed 2 V", "heuristic", *scenarios.quick(PARS).names]:
        assert name in md
    assert "| 2.9 |" in md and "| 2.1 |" in md  # the paper's values beside ours
    with open(out / "scenarios.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(scenarios.quick(PARS).scenarios)
    for fig in ("fig5_position_100rpm", "fig6_torque_Rs15", "fig7_improvement", "fig8_spectrum"):
        assert (out / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "results.json").is_file()
    assert "wrote" in capsys.readouterr().out
    paired_md = (out / "paired.md").read_text(encoding="utf-8")
    assert "| heuristic | fixed 2 V |" in paired_md and "– (one seed)" in paired_md


def test_evaluate_rejects_bad_input(tmp_path):
    assert main(["evaluate", "--policy", "bogus", "--out", str(tmp_path)]) == 2
    assert main(["evaluate", "--policy", "fixed", "--seeds", "0", "--out", str(tmp_path)]) == 2
    bad_ref = ["--policy", "fixed", "--reference", "vesc", "--out", str(tmp_path)]
    assert main(["evaluate", *bad_ref]) == 2
