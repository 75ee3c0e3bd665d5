"""The run configuration (pirlhfi/config.py): sources, validation, no silent overrides, and one
plant for every command."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from importlib import resources

import pytest

from pirlhfi import config
from pirlhfi.cli import main
from pirlhfi.sim import presets
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.trace import read_trace
from pirlhfi.toml_writer import toml_key, toml_value
from pirlhfi.train.ddpg_config import DDPGConfig

LOW_R = presets.plant("lowR").motor.R_s


def test_sources_pipeline_preset_plant_preset_and_file(tmp_path):
    quick = config.load("quick")
    shipped = tomllib.loads(resources.files("pirlhfi.presets").joinpath("quick.toml").read_text())
    assert (
        quick.pipeline.plant == "table1" and shipped["train"]["episodes"] != DDPGConfig().episodes
    )
    assert quick.train.episodes == shipped["train"]["episodes"]  # the file over the defaults
    assert quick.pars == presets.plant("table1")
    low = config.load("lowR")  # a plant preset: that plant, every other section's defaults
    assert low.pars == presets.plant("lowR") and low.pipeline.plant == "lowR"
    assert low.train == config.load("table1").train and low.ctrl == CtrlPars()
    sat = config.load("saturated")  # the pipeline preset, on the saturated plant
    assert sat.pars == presets.plant("saturated") and sat.pipeline.seeds == (0, 1, 2, 3, 4)
    f = tmp_path / "run.toml"
    f.write_text('[pipeline]\nplant = "lowR"\n[motor]\nJ = 4e-3\n[ctrl]\nvh_max = 3.5\n')
    cfg = config.load(f)
    assert cfg.pars.motor.R_s == LOW_R and cfg.pars.motor.J == 4e-3
    assert cfg.ctrl.vh_max == 3.5
    with pytest.raises(ParameterError, match="unknown preset"):
        config.load("nope")


def test_unknown_sections_keys_and_per_run_keys_are_errors(tmp_path):
    cases = {
        "[foo]\nx = 1\n": "unknown section",
        "[env]\nlr = 1\n": r"\[env\]: unknown key",
        "[train]\nalgo = 'rl'\n": "set per run",
        "[pipeline]\nplant = 'quick'\n": "not a plant preset",
        "[ctrl]\nvh_fixed = 9.0\n": "vh_fixed",
        "[env]\nvh0_max = 5.0\n": "vh0",  # outside the controller's V_h range
    }
    for i, (text, match) in enumerate(cases.items()):
        f = tmp_path / f"bad{i}.toml"
        f.write_text(text)
        with pytest.raises(ParameterError, match=match):
            config.load(f)


def test_reward_lambda_and_gamma_reach_the_environment_unchanged():
    """[env.reward] lam is PIRL's λ (standard RL's is 0), [train] gamma sizes the env's lock
    penalty: nothing in between overrides them."""
    cfg = config.load("quick", {"env": {"reward": {"lam": 0.25}}, "train": {"gamma": 0.95}})
    env = cfg.make_env("pirl", 2)
    assert env.config.reward.lam == 0.25 and cfg.make_env("rl", 2).config.reward.lam == 0.0
    r_min = env.config.reward.r_min
    assert env._lock_penalty == pytest.approx(r_min / (1 - 0.95))
    assert cfg.ddpg("rl", 3) == replace(cfg.train, algo="rl", seed=3)


def test_show_is_a_complete_round_trip(tmp_path):
    cfg = config.load("paper", {"ctrl": {"obs_bw_hz": 25.0}, "motor": {"iron": False}})
    assert cfg.pars.motor.iron is None
    f = tmp_path / "shown.toml"
    f.write_text(config.show(cfg))
    again = config.load(f)
    assert (again.pars, again.ctrl, again.env, again.train, again.pipeline) == (
        cfg.pars, cfg.ctrl, cfg.env, cfg.train, cfg.pipeline,
    )  # fmt: skip
    assert again.digest() == cfg.digest()


def test_the_toml_writer_escapes_strings_so_tomllib_reads_them_back():
    """Quotes, backslashes, a newline and the other control characters, in values and keys
    (config.show and the sweep's sweep.toml write with it)."""
    s = 'a "quoted" C:\\dir\\ \\u0041\nnext line\ttab \x00\x1b\x7f é'
    tree = {"s": s, "array": [s, 1, 2.5, -float("inf"), True], "table": {s: s, "bare_key": -1}}
    text = "\n".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in tree.items())
    assert len(text.splitlines()) == len(tree)  # the newline escaped: one line per value
    assert tomllib.loads(text) == tree
    with pytest.raises(ParameterError, match="cannot write None"):
        toml_value([None])


def test_one_plant_for_every_command(tmp_path, cbuild_dir):
    """A TOML file with [pipeline] plant = "lowR" gives the lowR plant to simulate, sil,
    evaluate, train and the firmware cfg export."""
    f = tmp_path / "low.toml"
    f.write_text('[pipeline]\nplant = "lowR"\n')
    assert main(["simulate", "--preset", str(f), "--duration", "0.05", "--settle", "0.01",
                 "--out", str(tmp_path / "sim")]) == 0  # fmt: skip
    assert read_trace(tmp_path / "sim" / "trace.npz")[1]["pars"]["motor"]["R_s"] == LOW_R
    sil_out = tmp_path / "sil"
    assert main(["sil", "--preset", str(f), "--scenario", "20rpm_50%Tn", "--duration", "0.05",
                 "--build-dir", str(cbuild_dir), "--out", str(sil_out)]) == 0  # fmt: skip
    meta = read_trace(sil_out / "20rpm_50%Tn" / "trace.npz")[1]
    assert meta["pars"]["motor"]["R_s"] == LOW_R
    ev = tmp_path / "eval"
    assert main(["evaluate", "--preset", str(f), "--policy", "fixed", "--quick", "--seeds", "1",
                 "--no-progress", "--out", str(ev)]) == 0  # fmt: skip
    assert json.loads((ev / "results.json").read_text())["meta"]["pars"]["motor"]["R_s"] == LOW_R
    run = tmp_path / "run"
    argv = ["train", "--config", str(f), "--episodes", "1", "--num-envs", "2"]
    argv += ["--learning-starts", "128", "--quiet", "--out", str(run)]
    assert main(argv) == 0
    assert json.loads((run / "result.json").read_text())["env"]["plant"]["motor"]["R_s"] == LOW_R
    # the firmware cfg: its voltage-model constants follow the plant (k_psi ∝ ψ_f is shared,
    # the current PI's integral gain ∝ R_s is not)
    from pirlhfi.verify import cfg_codegen

    c_low, c_t1 = tmp_path / "low.c", tmp_path / "t1.c"
    assert main(["firmware", "cfg", "--preset", str(f), "--out", str(c_low)]) == 0
    assert main(["firmware", "cfg", "--preset", "table1", "--out", str(c_t1)]) == 0
    want = cfg_codegen.cfg_source(presets.plant("lowR"), CtrlPars(), "ctrl_cfg", "")
    body = c_low.read_text().split("*/", 1)[1]
    assert body == want.split("*/", 1)[1] and body != c_t1.read_text().split("*/", 1)[1]
