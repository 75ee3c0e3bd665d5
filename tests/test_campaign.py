"""`pirlhfi campaign`: the generator (train/campaign_gen.py) is reproducible from (preset,
index) and keeps the issue's ranges; the runner (train/campaign.py) resumes finished chunks,
refuses a folder made with other arguments, counts a planted runaway and not a normal run; the
command's --sil finds C and golden identical and --replay re-runs a case."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from pirlhfi import cli
from pirlhfi.commands import campaign as campaign_cmd
from pirlhfi.sim import profiles
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.machine import voltage_margin
from pirlhfi.sim.params import DSaturationPars, SimPars
from pirlhfi.sim.scenarios import LIMIT_MARGIN_V, Scenario
from pirlhfi.train import campaign, campaign_gen

PARS = SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars()))
CP = CtrlPars()


def _band_rpm(pars: SimPars, cp: CtrlPars) -> tuple[float, float]:
    """The handover band in mechanical rpm, from the back-EMF ψ_f ω_e = emf_v_lo..emf_v_hi."""
    k = 60.0 / (2.0 * math.pi) / pars.motor.psi_f / pars.motor.n_p
    return cp.emf_v_lo * k, cp.emf_v_hi * k


def test_generator_is_reproducible_from_preset_and_index():
    a = campaign_gen.case(PARS, CP, "table1", 7)
    assert campaign_gen.case(PARS, CP, "table1", 7) == a
    assert campaign_gen.case(PARS, CP, "table1", 8) != a
    assert campaign_gen.case(PARS, CP, "lowR", 7).scenario.speed != a.scenario.speed


def test_generator_ranges():
    lo, hi = _band_rpm(PARS, CP)
    t = np.arange(0.0, campaign_gen.DURATION_S, 1e-3)
    reversals = in_band = 0
    T_n = PARS.motor.T_n
    for i in range(200):
        c = campaign_gen.case(PARS, CP, "table1", i)
        sc = c.scenario
        for name, err in (("R_s", 0.3), ("L_d", 0.2), ("L_q", 0.2), ("psi_f", 0.1)):
            assert abs(c.model[name] - 1.0) <= err
        assert 1.0 <= sc.noise_factor <= 3.0 and 0.85 <= sc.V_dc_factor <= 1.0
        assert 0.0 <= sc.theta0_deg < 360.0 and sc.R_s_factor == 1.0
        load = profiles.parse(sc.load)
        levels = np.array(load.values[2::2])
        assert 1 <= levels.size <= 3 and np.all(np.abs(levels) <= 0.8 * T_n)
        assert load.values[0] == 0.0
        w = profiles.parse(sc.speed).at(t)
        assert np.all(w[t < campaign_gen.REST_S] == 0.0)  # at rest for the start-up pulses
        assert math.isclose(c.peak_rpm, np.max(np.abs(w)))
        # the peak is within the sagged link's voltage limit under the largest load
        sag = PARS.with_changes(
            inverter=replace(PARS.inverter, V_dc=PARS.inverter.V_dc * sc.V_dc_factor)
        )
        for tl in (np.max(np.abs(levels)), -np.max(np.abs(levels))):
            assert voltage_margin(sag, c.peak_rpm, tl, 0.0) >= LIMIT_MARGIN_V - 0.2
        knots = np.array(profiles.parse(sc.speed).values)
        in_band += bool(np.any((np.abs(knots) >= lo) & (np.abs(knots) <= hi)))
        reversals += bool(np.any(knots > 1.0) and np.any(knots < -1.0))
    assert in_band == 200  # every profile has a knot in the handover band
    assert 40 <= reversals <= 180  # many reverse, not all


def test_ablation_keeps_the_case_but_the_removed_errors():
    full = campaign_gen.case(PARS, CP, "table1", 3)
    bare = campaign_gen.case(PARS, CP, "table1", 3, ("model", "noise", "sag"))
    a, b = full.scenario, bare.scenario
    assert (a.speed, a.load, a.theta0_deg) == (b.speed, b.load, b.theta0_deg)
    assert set(bare.model.values()) == {1.0} and set(full.model.values()) != {1.0}
    assert b.noise_factor == 1.0 and b.V_dc_factor == 1.0
    with pytest.raises(ParameterError, match="unknown error source"):
        campaign_gen.case(PARS, CP, "table1", 3, ("load",))


@pytest.fixture
def short(monkeypatch):
    """Cases of 0.3 s, chunks of 1."""
    monkeypatch.setattr(campaign, "DURATION_S", 0.3)
    monkeypatch.setattr(campaign_gen, "DURATION_S", 0.3)
    monkeypatch.setattr(campaign, "CHUNK", 1)


def test_resume_skips_finished_chunks_and_refuses_other_arguments(tmp_path, short, monkeypatch):
    drives = {"table1": (PARS, CP)}
    args = {"n": 2, "seed": 0}
    first = campaign.run(tmp_path, drives, 2, 0, args, progress=False)
    assert len(first["table1"]) == 2
    (tmp_path / "chunks" / "table1_0001.json").unlink()
    calls = []
    real = campaign.run_chunk
    monkeypatch.setattr(campaign, "run_chunk", lambda *a, **k: calls.append(a) or real(*a, **k))
    again = campaign.run(tmp_path, drives, 2, 0, args, progress=False)
    assert len(calls) == 1 and [c.index for c in calls[0][2]] == [1]
    assert again == first  # the re-run chunk gives the same rows
    with pytest.raises(ParameterError, match="other arguments"):
        campaign.run(tmp_path, drives, 2, 1, {"n": 2, "seed": 1}, progress=False)


def _cases(upset: bool) -> list[campaign_gen.Case]:
    ones = dict.fromkeys(campaign_gen.MODEL_ERR, 1.0)
    return [
        campaign_gen.Case(
            "planted", i,
            Scenario(f"p{i}", "campaign", "50", f"ramp:0.05:0.15:0:{tl}",
                     upset_s=0.5 if upset else None),
            ones, 50.0, 0.0,  # no load step: the floor is 0
        )
        for i, tl in enumerate((1.0, 2.0, 3.0))
    ]  # fmt: skip


def test_planted_runaway_is_counted_and_a_normal_run_is_not(monkeypatch):
    """The paper's controller (no lock recovery, no fault reaction) at 50 rpm under 1, 2, 3 N·m
    (ramped in by 0.15 s) with its estimate turned by 180° at 0.5 s (as tests/test_fault.py:
    the 3 N·m motor runs away); the same without the upset runs normally."""
    monkeypatch.setattr(campaign, "DURATION_S", 1.0)
    cp = paper_setup(CtrlPars())
    rows = {}
    for upset in (True, False):
        rows[upset] = campaign.chunk_rows(PARS, cp, _cases(upset), 0)
    bad = rows[True][2]
    assert bad["runaway"] and bad["outcome"] == "runaway"
    assert bad["top_rpm"] > 1.2 * 50.0 + 100.0 and bad["true_lock_losses"] >= 1
    assert bad["undetected"] >= 1 and bad["fault"] == 0  # nothing acted on it
    for r in rows[False]:
        assert not r["runaway"] and r["outcome"] == "ok" and r["true_lock_losses"] == 0
        assert r["rms_err_deg"] < 10.0


def test_cli_sil_identical_and_replay(tmp_path, short):
    out = tmp_path / "c"
    argv = ["campaign", "--preset", "table1", "-n", "2", "--out", str(out), "--no-progress"]
    assert cli.main([*argv, "--sil", "2"]) == 0
    sil = json.loads((out / "sil.json").read_text(encoding="utf-8"))
    assert set(sil["verdict"]) == {"table1:0", "table1:1"}
    assert all(v.startswith("identical on all") for v in sil["verdict"].values())
    res = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert len(res["cases"]) == 2 and res["provenance"]["kind"] == "training"
    assert "--replay table1:" in (out / "worst.md").read_text(encoding="utf-8")
    assert cli.main([*argv, "--replay", "table1:1"]) == 0
    meta = json.loads((out / "replay" / "table1_1" / "trace.json").read_text(encoding="utf-8"))
    row = next(r for r in res["cases"] if r["index"] == 1)
    assert meta["case"] == row  # the replay scores as the campaign did
    assert cli.main([*argv[:4], "3", *argv[5:]]) == 2  # -n 3 in the same folder: refused


def test_cli_ctrl_tuning_reaches_every_case_and_its_replay(tmp_path, short):
    """--ctrl speed_gain_emf=2 --ctrl tl_ff=true: campaign.json records that tuning for the
    drive, the replay runs with it (the same row), a folder made without it refuses it;
    an unknown field or a value of the wrong type is refused naming it."""
    out = tmp_path / "c"
    argv = ["campaign", "--preset", "table1", "-n", "1", "--out", str(out), "--no-progress"]
    tuned = [*argv, "--ctrl", "speed_gain_emf=2", "--ctrl", "tl_ff=true"]
    assert cli.main(tuned) == 0
    res = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    ctrl = res["meta"]["drives"]["table1"]["ctrl"]
    assert ctrl["speed_gain_emf"] == 2.0 and ctrl["tl_ff"] is True
    row = res["cases"][0]
    assert row["unavoidable"] == (row["floor_rpm"] > 1.2 * row["peak_rpm"] + 100.0)
    key = "runaway unavoidable (floor above the bound)"
    assert res["summary"][0][key] == int(row["runaway"] and row["unavoidable"])
    assert cli.main([*tuned, "--replay", "table1:0"]) == 0
    meta = json.loads((out / "replay" / "table1_0" / "trace.json").read_text(encoding="utf-8"))
    assert meta["case"] == res["cases"][0] and meta["controller"]["speed_gain_emf"] == 2.0
    assert cli.main(argv) == 2  # the same folder without the tuning: other arguments
    for bad, name in (
        ("no_such=1", "no_such"),
        ("tl_ff=2", "tl_ff"),
        ("speed_gain_emf=x", "speed_gain_emf"),
    ):
        with pytest.raises(ParameterError, match=name):
            campaign_cmd.ctrl_overrides([bad])
