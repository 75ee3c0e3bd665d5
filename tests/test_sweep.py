"""`pirlhfi sweep` on a tiny grid (tests/sweep_tiny.toml: 2 algorithms × 2 seeds of 8 episodes,
the quick evaluation subset): spec errors, Ray against in-process, a SIGKILLed driver resumed,
a failing run counted, the summary's numbers."""

from __future__ import annotations

import csv
import hashlib
import importlib.util
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pirlhfi import config, sweep
from pirlhfi.cli import main
from pirlhfi.sim.errors import ParameterError
from pirlhfi.train import checkpoint

TINY = Path(__file__).parent / "sweep_tiny.toml"
DOCS = Path(__file__).parents[1] / "docs" / "results" / "pirl-vs-rl" / "sweep.toml"
HAS_RAY = importlib.util.find_spec("ray") is not None
NO_RAY = "Ray is not installed (pip install -e '.[ray]')"


def _weights(out: Path) -> dict[str, str]:
    return {
        str(p.parent.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted((out / "runs").rglob("actor.safetensors"))
    }


def _numbers(x):
    """summary.json without what depends on the wall clock, the executor or the command line."""
    if isinstance(x, dict):
        skip = ("last_run", "provenance")
        return {k: _numbers(v) for k, v in x.items() if "wall" not in k and k not in skip}
    if isinstance(x, list):
        return [_numbers(v) for v in x]
    return x


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny sweep, in-process, one run after another."""
    out = tmp_path_factory.mktemp("sweep") / "sequential"
    sweep.run(sweep.load_spec(TINY), out, address="none", progress=False)
    return out


def _spec_text(**changes: str) -> str:
    text = TINY.read_text(encoding="utf-8")
    for old, new in changes.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('algos = ["pirl", "rl"]', 'algos = ["pirl", "ppo"]', "sweep.algos"),
        ("seeds = [0, 1]", "seeds = [0, 0]", "sweep.seeds"),
        ("seeds = [0, 1]", "seeds = [0, 1]\nsead = 3", "sead"),
        ("quick = true", 'quick = "yes"', "evaluate.quick"),
        ("seeds = 1", "seeds = 0", "evaluate.seeds"),
        ("fixed = [2.0]", "fixed = [9.0]", "evaluate.fixed"),
        ("episodes = 8", "episodez = 8", "episodez"),
        ('presets = ["quick"]', 'presets = ["no-such-preset"]', "no-such-preset"),
        ("[evaluate]", '[[sweep.variant]]\nname = "a b"\n\n[evaluate]', "sweep.variant[0].name"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_key(tmp_path: Path, old, new, key) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(_spec_text(**{old: new}), encoding="utf-8")
    with pytest.raises(ParameterError, match=key.replace("[", r"\[").replace("]", r"\]")):
        sweep.load_spec(bad)


def test_the_normalized_spec_reads_back_and_the_committed_experiment_is_valid() -> None:
    import tomllib

    for path in (TINY, DOCS):
        spec = sweep.load_spec(path)
        assert sweep.parse_spec(tomllib.loads(spec.toml())) == spec
    docs = sweep.load_spec(DOCS)
    assert docs.presets == ("table1", "saturated", "ipm48") and len(docs.runs()) == 30
    assert not docs.evaluate.quick and docs.evaluate.seeds == 2
    assert docs.config("table1", "base").pipeline.calib_episodes == 8  # the spec's override
    assert docs.config("ipm48", "base").ctrl.vh_max == config.load("ipm48").ctrl.vh_max


def test_the_sweep_writes_runs_baselines_and_a_summary(reference: Path) -> None:
    s = _summary(reference)
    assert not s["failed"] and s["last_run"]["ok"] == 5
    assert [(g["algo"], g["policy"]) for g in s["groups"]] == [
        ("pirl", "actor"), ("pirl", "embedded"), ("rl", "actor"), ("rl", "embedded"),
    ]  # fmt: skip
    assert all(g["seeds_ok"] == [0, 1] and g["mean_cost_J"][0] > 0 for g in s["groups"])
    run = reference / "runs" / "quick" / "base" / "pirl_s0"
    for f in ("actor.safetensors", "result.json", "export/manifest.json", "eval/results.json"):
        assert (run / f).is_file(), f
    base = s["baselines"]["quick"]
    # the headroom's constants run the same suite and noise seeds as the baselines' evaluation
    assert base["fixed 2 V"] == pytest.approx(
        json.loads((reference / "baselines/quick/headroom.json").read_text())["fixed_2V_J"]
    )
    assert base["per-scenario oracle"] <= base["best constant"] <= base["fixed 2 V"]
    hr = json.loads((reference / "baselines/quick/headroom.json").read_text())
    assert base["per-window oracle"] == pytest.approx(hr["window_oracle_J"])
    assert "| per-window oracle |" in (reference / "summary.md").read_text(encoding="utf-8")
    g = s["groups"][0]
    assert g["J_over_best_constant"][0] == pytest.approx(
        sum(x["mean_cost_J"] for x in g["per_seed"].values()) / 2 / base["best constant"]
    )
    table = (reference / "tables/quick/table2.md").read_text(encoding="utf-8")
    assert "| fixed 2 V |" in table and "| PIRL s1 embedded |" in table
    pairs = (reference / "tables/quick/paired.md").read_text(encoding="utf-8")
    hr = json.loads((reference / "baselines/quick/headroom.json").read_text())
    best = f"best constant {hr['best_constant_V']:g} V"
    assert "| PIRL s1 embedded | fixed 2 V |" in pairs
    assert f"| PIRL s1 embedded | {best} |" in pairs  # the headroom's cells, the same seeds
    assert "| PIRL s1 embedded | heuristic |" in pairs  # the tuned schedule
    # the mean over training seeds: its J is the mean of the seeds' J (an identity)
    rows = list(csv.DictReader(io.StringIO((reference / "tables/quick/paired.csv").read_text())))
    j = {(r["policy"], r["against"]): float(r["mean_J"]) for r in rows}
    pooled = j["PIRL embedded, mean of 2 seeds", "heuristic"]
    seeds = [j[f"PIRL s{k} embedded", "heuristic"] for k in (0, 1)]
    assert pooled == pytest.approx(sum(seeds) / 2, rel=1e-12)
    assert ("PIRL embedded, mean of 2 seeds", best) in j
    for name in ("summary.md", "summary.csv", "summary.png", "sweep.toml"):
        assert (reference / name).is_file(), name
    # every embedded row's export, with its proven bound (not sized here: no cycles)
    assert [(e["algo"], e["seed"]) for e in s["exports"]] == [
        (a, k) for a in ("pirl", "rl") for k in (0, 1)
    ]
    for e in s["exports"]:
        run = reference / "runs" / "quick" / "base" / f"{e['algo']}_s{e['seed']}"
        man = json.loads((run / "export" / "manifest.json").read_text(encoding="utf-8"))
        assert e["bound_exact_V"] == man["fixed_vs_float"]["bound_exact_V"] >= e["measured_max_V"]
        assert e["hidden"] == list(man["source"]["hidden"]) and "cycles" not in e
    assert "## Deployed exports" in (reference / "summary.md").read_text(encoding="utf-8")


def test_a_rerun_reuses_every_run_and_another_spec_is_refused(reference: Path, capsys) -> None:
    marks = {p: p.stat().st_mtime_ns for p in (reference / "runs").rglob("run.json")}
    assert main(["sweep", str(TINY), "--out", str(reference), "--address", "none",
                 "--no-progress"]) == 0  # fmt: skip
    assert "5 finished before, 0 to run" in capsys.readouterr().out
    assert marks == {p: p.stat().st_mtime_ns for p in marks}
    other = reference.parent / "other.toml"
    other.write_text(_spec_text(**{"seeds = [0, 1]": "seeds = [0, 2]"}), encoding="utf-8")
    assert main(["sweep", str(other), "--out", str(reference), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "another spec" in err and "hint:" in err


@pytest.mark.skipif(not HAS_RAY, reason=NO_RAY)
def test_ray_with_2_cpus_gives_the_weights_of_the_sequential_runs(reference, tmp_path) -> None:
    out = tmp_path / "ray"
    sweep.run(sweep.load_spec(TINY), out, num_cpus=2, progress=False)
    assert _summary(out)["last_run"]["executor"].startswith("Ray local")
    assert _weights(out) == _weights(reference) and len(_weights(out)) == 4
    assert _numbers(_summary(out)) == _numbers(_summary(reference))


def _killable_run(out: Path) -> Path | None:
    """A run folder whose training is past its first checkpoint and not finished."""
    for marker in (out / "runs").rglob(checkpoint.MARKER):
        run = marker.parent.parent
        try:
            episode = int(json.loads(marker.read_text())["file"][6:13])
        except (OSError, ValueError, KeyError):
            continue
        if 4 <= episode < 8 and not (run / "result.json").exists():
            return run
    return None


def test_a_sigkilled_sweep_resumes_to_the_same_results(reference, tmp_path) -> None:
    """With the default executor: a local Ray when it is installed, else in-process."""
    address = "local" if HAS_RAY else "none"
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "pirlhfi.cli", "sweep", str(TINY), "--out", str(out)]
    argv += ["--address", address, "--no-progress"] + (["--num-cpus", "2"] * (address == "local"))
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, start_new_session=True)
    deadline, run = time.monotonic() + 300, None
    while time.monotonic() < deadline and proc.poll() is None and run is None:
        run = _killable_run(out) if (out / "runs").is_dir() else None
        time.sleep(0.005)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)  # the driver only
    proc.wait()
    time.sleep(1.0)
    try:  # what the driver left of its local Ray (agents) goes with its session
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    log = (run / "train_log.csv").read_text(encoding="utf-8").splitlines()
    assert not (run / "run.json").exists()
    sweep.run(sweep.load_spec(TINY), out, address=address, num_cpus=2 if address == "local"
              else None, progress=False)  # fmt: skip
    assert (run / "train_log.csv").read_text(encoding="utf-8").splitlines()[: len(log)] == log
    assert _weights(out) == _weights(reference)
    assert _numbers(_summary(out)) == _numbers(_summary(reference))


def test_a_failing_run_is_counted_and_the_others_finish(tmp_path, monkeypatch, capsys) -> None:
    from pirlhfi.train import ddpg

    spec = tmp_path / "spec.toml"
    spec.write_text(_spec_text(**{'algos = ["pirl", "rl"]': 'algos = ["pirl"]',
                                  "embedded = true": "embedded = false",
                                  "headroom = true": "headroom = false"}))  # fmt: skip
    train = ddpg.train

    def failing(cfg, *a, **kw):
        if cfg.seed == 1:
            raise RuntimeError("injected failure")
        return train(cfg, *a, **kw)

    monkeypatch.setattr(ddpg, "train", failing)
    out = tmp_path / "out"
    argv = ["sweep", str(spec), "--out", str(out), "--address", "none", "--no-progress"]
    assert main(argv) == 1
    printed = capsys.readouterr().out
    assert "failed quick/base/pirl_s1" in printed and "injected failure" in printed
    assert "2 ok, 1 failed" in printed
    rec = json.loads((out / "runs/quick/base/pirl_s1/run.json").read_text())
    assert rec["status"] == "failed" and "RuntimeError: injected failure" in rec["error"]
    s = _summary(out)
    assert [f["task"] for f in s["failed"]] == ["quick/base/pirl_s1"]
    assert s["groups"][0]["seeds_ok"] == [0] and s["groups"][0]["n_failed"] == 1
    assert "Failed or missing tasks (1)" in (out / "summary.md").read_text()
    monkeypatch.setattr(ddpg, "train", train)
    assert main(argv) == 0  # the failed run is redone, the finished ones reused
    assert "2 finished before, 1 to run" in capsys.readouterr().out
    assert not _summary(out)["failed"]
