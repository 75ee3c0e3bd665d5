"""Budget-driven sizing (export/sizing.py): distillation, the largest fitting candidate, no fit."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("unicorn")
pytest.importorskip("capstone")

import torch
from contracts import contract

from pirlhfi.export import sizing
from pirlhfi.sim.errors import ParameterError
from pirlhfi.train.actor_io import save_actor
from pirlhfi.train.networks import Actor

N_OBS = 6
IN_LSB = [2.0**-12] * N_OBS  # dimensionless observations: the int16 range is ±8
CANDIDATES = (8, 16)
BUDGET_CYCLES = 1800.0  # at 1 MHz: between the emulated 8-8 and 16-16 actors


@pytest.fixture(scope="module")
def teacher():
    torch.manual_seed(3)
    return Actor(contract(N_OBS, 0.5, (24, 24))).eval()


@pytest.fixture(scope="module")
def states():
    return np.random.default_rng(0).standard_normal((2000, N_OBS))


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("pil")


@pytest.fixture(scope="module")
def sized(teacher, states, build_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("sizing")
    save_actor(teacher, root / "teacher")
    man = sizing.export_sized(
        root / "teacher", root / "out", states, BUDGET_CYCLES, 1.0, candidates=CANDIDATES,
        steps=300, build_dir=build_dir, n_timed=64, in_lsb=IN_LSB,
    )  # fmt: skip
    return root / "out", man


def test_distil_is_seeded_and_beats_the_zero_predictor(teacher, states):
    a, rms_a = sizing.distil(teacher, (8, 8), states, steps=200, seed=1)
    b, rms_b = sizing.distil(teacher, (8, 8), states, steps=200, seed=1)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    with torch.no_grad():
        y = teacher(torch.from_numpy(states.astype(np.float32)))
    assert rms_a == rms_b < 0.5 * float(torch.sqrt(torch.mean(y**2)))


def test_picks_the_largest_candidate_that_fits(sized):
    _, man = sized
    rows = [r for r in man["sizing"]["table"] if not r["teacher"]]
    assert [r["hidden"][0] for r in rows] == sorted(CANDIDATES)
    chosen = [k for k, r in enumerate(rows) if r.get("chosen")]
    assert len(chosen) == 1
    k = chosen[0]
    assert rows[k]["cycles"]["central"] <= BUDGET_CYCLES
    assert k == len(rows) - 1 or rows[k + 1]["cycles"]["central"] > BUDGET_CYCLES
    assert man["sizing"]["chosen_hidden"] == rows[k]["hidden"] == man["source"]["hidden"]
    assert man["layers"][0]["n_out"] == rows[k]["hidden"][0]
    teacher_row = man["sizing"]["table"][-1]
    assert teacher_row["teacher"] and teacher_row["hidden"] == [24, 24]


def test_export_folder_has_manifest_sizing_and_table(sized):
    out, man = sized
    on_disk = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert on_disk["sizing"]["chosen_hidden"] == man["sizing"]["chosen_hidden"]
    md = (out / "sizing.md").read_text(encoding="utf-8")
    for r in man["sizing"]["table"]:
        assert f"{r['cycles']['central']:,}" in md
    assert (out / "actor_weights.c").is_file() and (out / "actor.onnx").is_file()


def test_impossible_budget_names_the_smallest_cycles(teacher, states, build_dir, sized):
    _, man = sized
    smallest = man["sizing"]["table"][0]
    with pytest.raises(sizing.NoFitError) as e:
        sizing.size(
            teacher, states, 0.5, 150.0, candidates=CANDIDATES, steps=300, build_dir=build_dir,
            n_timed=64, in_lsb=IN_LSB,
        )  # fmt: skip
    assert e.value.exit_code == 1
    assert f"takes {smallest['cycles']['central']:,} cycles" in str(e.value)


def _row(h: int, cycles: int, j: float | None, teacher: bool = False) -> dict:
    c = {"low": cycles, "central": cycles, "high": cycles}
    r = {"hidden": [h, h], "cycles": c, "us": cycles / 150, "fits": cycles <= 2700}
    r |= {"teacher": teacher, "rms_error_V": 0.0}
    return r if j is None else r | {"mean_cost_J": j}


def test_by_cost_the_smallest_fitting_student_within_tol_of_its_teacher_is_chosen():
    rows = [_row(8, 900, 3.30), _row(16, 1500, 3.02), _row(24, 2100, 2.99), _row(32, 2900, 2.9)]
    rows.append(_row(64, 7000, 3.00, teacher=True))
    assert sizing.choose(rows, tol=0.01)["hidden"] == [16, 16]  # 3.02 <= 3.03; 8-8 costs 10 % more
    assert [r.get("chosen", False) for r in rows] == [False, True, False, False, False]
    rows = [_row(8, 900, 3.30), _row(16, 1500, 3.2), _row(32, 2900, 2.9)]
    rows.append(_row(64, 7000, 3.00, teacher=True))
    with pytest.raises(sizing.NoFitError, match=r"the best, \[16, 16\], costs 3.2"):
        sizing.choose(rows, tol=0.01)  # the only one within 1 % (32-32) does not fit


def test_without_costs_the_largest_fitting_student_is_chosen():
    rows = [
        _row(8, 900, None),
        _row(16, 1500, None),
        _row(32, 2900, None),
        _row(64, 7000, None, True),
    ]
    assert sizing.choose(rows)["hidden"] == [16, 16]


def test_dagger_fits_the_teacher_where_the_rollout_goes(teacher, states):
    """A rollout that visits a region the first fit never saw (here: observations shifted by 3
    scales): after DAgger rounds the student matches the teacher there far better."""
    far = states[:500] + 3.0
    x = torch.from_numpy(far.astype(np.float32))
    with torch.no_grad():
        y = teacher(x)

    def err(student) -> float:
        with torch.no_grad():
            return float(torch.sqrt(torch.mean((student(x) - y) ** 2)))

    plain, _ = sizing.distil(teacher, (8, 8), states, steps=400, seed=2)
    seen = []

    def rollout(student):
        seen.append(student.hidden)
        return far

    dagger, _ = sizing.distil(teacher, (8, 8), states, 400, 2, rollout, dagger_rounds=2)
    assert seen == [(8, 8), (8, 8)] and dagger.contract == teacher.contract.with_hidden((8, 8))
    assert err(dagger) < 0.5 * err(plain)
    with pytest.raises(ParameterError, match="need a rollout"):
        sizing.distil(teacher, (8, 8), states, 10, 0, None, dagger_rounds=1)


def test_a_trained_actor_that_fits_is_exported_as_trained(states, build_dir, tmp_path, monkeypatch):
    """An 8-8 actor under a budget it fits: no student is distilled (distil is never called),
    the table holds its row alone, chosen as trained, and the export is byte for byte the plain
    export of the same actor on the same calibration states; sizing.md says so."""
    from pirlhfi.export.export_run import export

    torch.manual_seed(5)
    small = Actor(contract(N_OBS, 0.5, (8, 8))).eval()
    save_actor(small, tmp_path / "small")

    def no_distil(*a, **k):
        raise AssertionError("an actor that fits must not be distilled")

    monkeypatch.setattr(sizing, "distil", no_distil)
    man = sizing.export_sized(
        tmp_path / "small", tmp_path / "out", states, 1e6, 1.0, candidates=CANDIDATES,
        steps=300, build_dir=build_dir, n_timed=64, in_lsb=IN_LSB,
    )  # fmt: skip
    (row,) = man["sizing"]["table"]
    assert row["teacher"] and row["as_trained"] and row["chosen"] and row["fits"]
    assert row["cycles"]["central"] <= 1e6 and man["sizing"]["chosen_hidden"] == [8, 8]
    np.save(tmp_path / "states.npy", states, allow_pickle=False)
    plain = export(tmp_path / "small", tmp_path / "plain", calib=tmp_path / "states.npy",
                   in_lsb=IN_LSB)  # fmt: skip
    assert man["model_sha256"] == plain["model_sha256"]
    for f in ("actor_weights.c", "actor_weights.h"):
        assert (tmp_path / "out" / f).read_bytes() == (tmp_path / "plain" / f).read_bytes()
    md = (tmp_path / "out" / "sizing.md").read_text(encoding="utf-8")
    assert "exported as trained, no students were distilled" in md
    assert "8-8 (trained) **chosen**" in md and "(teacher)" not in md


def test_a_teacher_that_misses_the_budget_is_never_chosen():
    """The teacher row is chosen only when it fits; a fitting student is chosen otherwise."""
    rows = [_row(8, 900, 3.0), _row(64, 7000, 3.0, teacher=True)]
    assert sizing.choose(rows)["hidden"] == [8, 8] and not rows[1].get("chosen")
    rows = [_row(8, 900, 3.0, teacher=True)]
    assert sizing.choose(rows)["as_trained"]


def test_the_sizing_never_scores_on_an_evaluations_noise_seeds():
    """The students are chosen on noise seeds no evaluation of a pipeline preset (seeds
    0..eval_seeds-1) nor the headroom's oracle selection (2-3) uses, so a deployed row is never
    scored on the cells its choice saw."""
    from pirlhfi import config

    used = {2, 3}
    for preset in config.pipeline_presets():
        used |= set(range(config.load(preset).pipeline.eval_seeds))
    assert not used & set(sizing.COST_SEEDS), sorted(used & set(sizing.COST_SEEDS))


def test_a_sweep_runs_export_summary_is_its_sizing_and_its_bound(sized, tmp_path):
    """pirlhfi/sweep/tasks.py's export summary of a sized export: the chosen student's cycles
    and J, its teacher's J, the proven bound covering the measured error. (The whole ISR it
    adds with isr=True needs the firmware's input formats, which this fixture's are not: the
    next test.)"""
    from pirlhfi.sweep.tasks import _export_summary

    out, man = sized
    e = _export_summary(out, None, isr=False)
    sz = man["sizing"]
    chosen = next(r for r in sz["table"] if r.get("chosen"))
    assert e["hidden"] == sz["chosen_hidden"] == chosen["hidden"]
    assert e["cycles"] == chosen["cycles"][sz["band"]] and e["us"] == chosen["us"]
    f = man["fixed_vs_float"]
    checks = (f["box_samples"], f["worst_case_search"])
    assert e["measured_max_V"] == max(c["max_abs_error_V"] for c in checks) <= e["bound_exact_V"]
    assert e["bound_over_measured"] == pytest.approx(e["bound_exact_V"] / e["measured_max_V"])
    # with costs in the table (this fixture's sizing ran without them): the chosen row's J and
    # the teacher row's J, whatever their places in the table
    costed = json.loads(json.dumps(man))
    for k, r in enumerate(costed["sizing"]["table"]):
        r["mean_cost_J"] = 3.0 + k
    (tmp_path / "manifest.json").write_text(json.dumps(costed), encoding="utf-8")
    e = _export_summary(tmp_path, None, isr=False)
    rows = costed["sizing"]["table"]
    assert e["sizing_J"] == next(r for r in rows if r.get("chosen"))["mean_cost_J"]
    assert e["teacher_J"] == next(r for r in rows if r["teacher"])["mean_cost_J"] != e["sizing_J"]


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no arm-none-eabi-gcc")
def test_a_sweep_runs_export_summary_runs_the_whole_isr_with_the_sized_actor(tmp_path):
    """The summary's whole-ISR branch on a sized export in the firmware's observation formats
    (formats.OBS_LSB): fw_ctrl_step with the chosen student on the emulated Cortex-M4 at the
    sizing's build and clock, bit-exact with the golden model, its worst tick above the actor's
    own cycles and within the period; written to isr.json and read back, not run twice."""
    from types import SimpleNamespace

    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.fw_ref.formats import OBS_LSB
    from pirlhfi.sim.params import SimPars
    from pirlhfi.sweep.tasks import _export_summary

    torch.manual_seed(5)
    teacher = Actor(contract(N_OBS, 0.5, (64, 64))).eval()  # 7,000 cycles: does not fit
    states = np.random.default_rng(1).standard_normal((2000, N_OBS)) * 3000 * np.array(OBS_LSB)
    save_actor(teacher, tmp_path / "teacher")
    out = tmp_path / "export"
    man = sizing.export_sized(
        tmp_path / "teacher", out, states, 18.0, 150.0, candidates=(8,), steps=200,
        build_dir=tmp_path / "pil", n_timed=32,
    )  # fmt: skip
    sz = man["sizing"]
    assert sz["chosen_hidden"] == [8, 8]
    cfg = SimpleNamespace(pars=SimPars(), ctrl=CtrlPars())
    e = _export_summary(out, cfg, isr=True)["isr"]
    isr = json.loads((out / "isr.json").read_text(encoding="utf-8"))
    assert isr["variant"] == sz["variant"] and isr["band"] == sz["band"]
    assert e["bit_exact"] and e["fits"]
    chosen = next(r for r in sz["table"] if r.get("chosen"))
    assert chosen["cycles"][sz["band"]] < e["worst_cycles"] <= e["budget_cycles"]
    assert e["budget_cycles"] == pytest.approx(SimPars().timing.T_s * 1e6 * 150.0)
    (out / "isr.json").write_text(json.dumps(isr | {"worst_cycles": 1}), encoding="utf-8")
    assert _export_summary(out, cfg, isr=True)["isr"]["worst_cycles"] == 1  # read, not rerun
