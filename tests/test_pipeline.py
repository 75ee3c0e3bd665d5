"""The main job end to end on a reduced budget: artifacts, report sections, reuse, errors, and
exit codes that hold (a failed check exits 1, says which, and is redone on a rerun)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pirlhfi import config, pipeline
from pirlhfi.cli import main
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.verify import c_controller

SMALL = {
    "train": {"episodes": 16, "learning_starts": 1000, "checkpoint_every": 16},
    "pipeline": {"algos": ["pirl"], "eval_seeds": 1, "calib_episodes": 1},
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pipeline")
    pipeline.run("quick", out, SMALL, progress=False)
    return out


def test_every_stage_writes_its_artifacts_and_the_report_has_every_section(run_dir: Path) -> None:
    for stage in pipeline.STAGES:
        if stage != "report":
            assert (run_dir / stage / "done.json").is_file(), stage
    assert (run_dir / "train" / "pirl_s0" / "actor.safetensors").is_file()
    for name in ("table2.md", "table2.csv", "scenarios.csv", "results.json"):
        assert (run_dir / "evaluate" / name).is_file(), name
    assert list((run_dir / "evaluate").glob("fig*.png"))
    for name in ("actor.onnx", "actor_weights.c", "actor_weights.h", "manifest.json"):
        assert (run_dir / "export" / "pirl_s0" / name).is_file(), name
    sil = (run_dir / "sil" / "done.json").read_text(encoding="utf-8")
    assert '"bit_exact": true' in sil
    assert (run_dir / "sil" / "sil.json").is_file()
    assert (run_dir / "firmware" / "bundle" / "README.md").is_file()
    assert (run_dir / "firmware" / "bundle" / "generated" / "actor_weights.c").is_file()
    latency = (run_dir / "latency" / "done.json").read_text(encoding="utf-8")
    assert (run_dir / "latency" / "latency.md").is_file() or '"skipped"' in latency
    report = (run_dir / "report.md").read_text(encoding="utf-8")
    for section in ("## Checks", "## Training", "## Evaluation", "## Export", "## Software in the loop",
                    "## Firmware bundle"):  # fmt: skip
        assert section in report, section
    assert "## Latency budget" in report
    assert "fixed 2 V" in report and "PIRL" in report
    assert "embedded PIRL [pirl_s0]" in report  # the deployed integer actor is evaluated
    assert "manifest](export/pirl_s0/manifest.json)" in report  # linked, not inlined


def test_a_rerun_reuses_every_finished_stage(run_dir: Path, capsys) -> None:
    marks = {s: (run_dir / s / "done.json").stat().st_mtime_ns for s in ("train", "export")}
    pipeline.run("quick", run_dir, SMALL, progress=False)
    printed = capsys.readouterr().out
    for stage in pipeline.STAGES[:-1]:
        assert f"{stage}: reusing" in printed
    assert marks == {s: (run_dir / s / "done.json").stat().st_mtime_ns for s in marks}


def test_another_configuration_in_the_same_folder_is_refused(run_dir: Path, capsys) -> None:
    code = main(["pipeline", "--out", str(run_dir), "--episodes", "17", "--no-progress"])
    assert code == 2
    assert "another configuration" in capsys.readouterr().err


def test_a_corrupt_actor_file_gives_the_model_file_error(run_dir: Path, tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(run_dir, out)
    (out / "train" / "pirl_s0" / "actor.safetensors").write_bytes(b"not a safetensors file")
    (out / "export" / "done.json").unlink()
    with pytest.raises(ModelFileError):
        pipeline.run("quick", out, SMALL, progress=False)


def test_a_corrupt_training_checkpoint_gives_the_model_file_error(
    run_dir: Path, tmp_path: Path
) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(run_dir, out)
    run = out / "train" / "pirl_s0"
    (run / "result.json").unlink()  # the train stage now resumes from the checkpoint
    (out / "train" / "done.json").unlink()
    for f in (run / "checkpoint").glob("*.safetensors"):
        f.write_bytes(b"\0" * 64)
    with pytest.raises(ModelFileError):
        pipeline.run("quick", out, SMALL, progress=False)


def test_an_unwritable_output_folder_is_one_clear_error(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["pipeline", "--out", str(blocker / "sub"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "not writable" in err and "hint:" in err


def test_an_unknown_preset_is_one_clear_error(capsys) -> None:
    assert main(["config", "show", "--preset", "no-such-preset"]) == 2
    assert "unknown preset" in capsys.readouterr().err


def test_a_sil_mismatch_exits_1_says_so_and_is_redone_on_a_rerun(
    run_dir: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    """The SIL stage with the deliberately wrong C build (FW_PERTURB_K_ADV, the one the
    lock-step tests use) in the otherwise finished small pipeline: exit 1 naming the stage and
    the mismatch, report.md says FAILED, no done.json; a rerun runs SIL again and fails again."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(run_dir, out)
    (out / "sil" / "done.json").unlink()
    preset = tmp_path / "small.toml"
    preset.write_text(config.show(config.load("quick", SMALL)), encoding="utf-8")
    build = c_controller.build_ctrl

    def perturbed(build_dir=None, defines=(), actor=None):
        return build(build_dir, (*defines, "FW_PERTURB_K_ADV=1"), actor)

    monkeypatch.setattr(c_controller, "build_ctrl", perturbed)
    argv = ["pipeline", "--preset", str(preset), "--out", str(out), "--no-progress"]
    for _ in range(2):
        assert main(argv) == 1
        cap = capsys.readouterr()
        assert "sil: running" in cap.out and "train: reusing" in cap.out
        assert "error: check failed: sil: lock-step mismatch C vs golden" in cap.err
        assert not (out / "sil" / "done.json").exists()
        assert (out / "sil" / "failed.json").is_file()
        assert "- FAILED sil: lock-step mismatch" in (out / "report.md").read_text()
    monkeypatch.undo()  # the correct build: the stage passes and is done again
    assert main(argv) == 0
    assert (out / "sil" / "done.json").is_file() and not (out / "sil" / "failed.json").exists()
    assert "- every check passed" in (out / "report.md").read_text()


def test_a_latency_budget_fails_only_when_one_is_asked_for(run_dir: Path) -> None:
    """The actor's cycles against a budget it misses by one cycle: a failure when the budget
    was asked for, none otherwise; a bit-exactness miss always fails."""
    import json

    lat = json.loads((run_dir / "latency" / "done.json").read_text())
    if "skipped" in lat:
        pytest.skip(lat["skipped"])
    result = lat["latency"]
    actor = result["measurements"]["actor"]
    actor["budget_cycles"], actor["fits"] = actor["worst_cycles"], True
    assert pipeline.latency_failures(result, budget_asked=True) == []
    actor["budget_cycles"], actor["fits"] = actor["worst_cycles"] - 1, False
    assert pipeline.latency_failures(result, budget_asked=False) == []
    (why,) = pipeline.latency_failures(result, budget_asked=True)
    assert f"{actor['worst_cycles']:,} cycles" in why
    result["measurements"]["tick"]["bit_exact"] = False
    assert len(pipeline.latency_failures(result, budget_asked=False)) == 1
    result["measurements"]["tick"]["bit_exact"] = True
    result["isr_actor"]["fits"] = False
    (why,) = pipeline.latency_failures(result, budget_asked=False)
    assert "whole ISR with the deployed actor" in why


def test_the_whole_isr_runs_with_the_deployed_actor_in_its_period(run_dir: Path) -> None:
    """The latency stage's whole-ISR measurement is the pipeline's own export (the primary
    run's), bit-exact on every tick, within the control period, and its slow task carries
    the actor: the worst slow tick exceeds the worst other tick by at least half the actor's
    own worst cycles."""
    import json

    lat = json.loads((run_dir / "latency" / "done.json").read_text())
    if "skipped" in lat:
        pytest.skip(lat["skipped"])
    isr, actor = lat["latency"]["isr_actor"], lat["latency"]["measurements"]["actor"]
    assert Path(isr["export"]) == Path(actor["source"])
    assert Path(isr["export"]).parent == run_dir / "export"
    assert isr["bit_exact"] and isr["fits"]
    assert isr["worst_cycles"] <= isr["budget_cycles"]
    assert isr["slow_tick_cycles"] - isr["fast_tick_cycles"] >= actor["worst_cycles"] / 2
    assert "whole ISR with the deployed actor" in (run_dir / "latency" / "latency.md").read_text()


def test_an_export_beyond_its_stated_bound_is_a_failed_check(run_dir: Path) -> None:
    import json

    man = json.loads((run_dir / "export" / "pirl_s0" / "manifest.json").read_text())
    assert (
        pipeline.failures({"export": json.loads((run_dir / "export" / "done.json").read_text())})
        == []
    )
    from pirlhfi.export.export_run import bound_failure

    assert bound_failure(man) is None
    man["fixed_vs_float"]["box_samples"]["pass"] = False
    assert "exceeds the proven bound" in bound_failure(man)


def test_the_budget_flag_is_the_config_key():
    """`pirlhfi pipeline --budget-us 18` lays pipeline.budget_us = 18 over the preset (what the
    export stage sizes by), as the TOML key would."""
    import argparse

    from pirlhfi.commands import pipeline as cmd

    parser = argparse.ArgumentParser()
    cmd.add_arguments(parser)
    tree = cmd.overrides(parser.parse_args(["--budget-us", "18"]))
    assert tree == {"pipeline": {"budget_us": 18.0}}
    assert config.load("quick", tree).pipeline.budget_us == 18.0
    assert cmd.overrides(parser.parse_args([])) == {}


def _sized_done(
    j_student: float, j_teacher: float, j_fixed: float, j_eval: tuple[float, float] = (3.1, 3.0)
) -> dict:
    """A pipeline's finished stages with a sized export: the sizing's J of the chosen student
    and its teacher; on the evaluation, fixed 2 V's J and (deployed, float teacher) J."""
    row = {"hidden": [8, 8], "cycles": {"central": 900}, "us": 6.0, "teacher": False}
    rows = [
        {**row, "chosen": True, "mean_cost_J": j_student},
        {**row, "hidden": [64, 64], "teacher": True, "mean_cost_J": j_teacher},
    ]
    sizing = {"table": rows, "budget_us": 18.0, "clock_mhz": 150.0, "band": "central",
              "tol": 0.01, "evaluation": "quick suite"}  # fmt: skip
    return {
        "export": {"runs": {"pirl_s0": {"manifest": {"sizing": sizing}}}},
        "evaluate": {
            "summary": {
                "fixed 2 V": {"mean_cost_J": [j_fixed, 0.0]},
                "embedded actor [pirl_s0]": {"mean_cost_J": [j_eval[0], 0.0]},
                "PIRL [pirl_s0]": {"mean_cost_J": [j_eval[1], 0.0]},
                "PIRL [pirl_s1]": {"mean_cost_J": [9.0, 0.0]},
            }
        },
    }


def test_the_report_states_the_deployed_actors_cost_against_its_teacher_and_fixed_2v() -> None:
    """A sized export's report section gives the student's J relative to its teacher's on the
    sizing's scenarios, and on the evaluation's the deployed actor's J relative to its own
    float teacher's (not another run's) and whether it is below the fixed 2 V baseline's; an
    unsized export has no section."""
    text = "\n".join(pipeline.deployed_section(_sized_done(3.0, 2.97, 3.5), "pirl_s0"))
    assert "+1.01%" in text and "J is 3.1000 against its float teacher's 3.0000 (+3.33%)" in text
    assert "(below it)" in text
    done = _sized_done(3.6, 3.6, 3.5, (3.52, 3.52))
    text = "\n".join(pipeline.deployed_section(done, "pirl_s0"))
    assert "+0.00%" in text and "(ABOVE it)" in text
    unsized = _sized_done(3.0, 3.0, 3.0)
    del unsized["export"]["runs"]["pirl_s0"]["manifest"]["sizing"]
    assert pipeline.deployed_section(unsized, "pirl_s0") == []


def test_the_report_says_a_trained_actor_that_fits_was_deployed_as_trained() -> None:
    """A sized export whose trained actor fit the budget (one row, as trained): the report
    names it as deployed as trained, compares it with fixed 2 V and claims no teacher."""
    done = _sized_done(3.0, 3.0, 3.5, (3.6, 3.6))
    sizing = done["export"]["runs"]["pirl_s0"]["manifest"]["sizing"]
    row = {"hidden": [8, 8], "cycles": {"central": 900}, "us": 6.0, "teacher": True}
    sizing["table"] = [row | {"chosen": True, "as_trained": True, "mean_cost_J": 3.6}]
    text = "\n".join(pipeline.deployed_section(done, "pirl_s0"))
    assert "trained 8-8 actor fits the budget: deployed as trained" in text
    assert "(ABOVE it" in text and "teacher" not in text
