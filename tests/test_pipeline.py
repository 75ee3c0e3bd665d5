"""The main job end to end on a reduced budget: artifacts, report sections, reuse, errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from pirlhfi import pipeline
from pirlhfi.cli import main
from pirlhfi.sim.errors import ModelFileError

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
    latency = (run_dir / "latency" / "done.json").read_text(encoding="utf-8")
    assert (run_dir / "latency" / "latency.md").is_file() or '"skipped"' in latency
    report = (run_dir / "report.md").read_text(encoding="utf-8")
    for section in ("## Training", "## Evaluation", "## Export", "## Software in the loop"):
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
