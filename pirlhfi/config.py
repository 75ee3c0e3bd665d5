"""The run configuration: one typed ``RunConfig`` built once from a preset or TOML file, used by
every command.

Sources (``load(source)``), in this order:
- a pipeline preset shipped in pirlhfi/presets/ (``quick``, ``paper``, ``saturated``,
  ``ipm48``),
- a plant preset shipped in sim/presets/ (``table1``, ``lowR``, ``noisy``, ``saturated``,
  ``ipm48``, ``hub48``; a pipeline preset of the same name wins): the defaults of every other section on
  that plant,
- a path to a ``.toml`` file.
A file has the plant sections of ``pirlhfi.sim.params`` (``[motor]``, ``[inverter]``,
``[sensors]``, ``[timing]``), ``[ctrl]`` (``CtrlPars``), ``[env]`` and ``[env.reward]``
(``EnvConfig``, ``RewardPars``), ``[train]`` (``DDPGConfig`` without algo/seed) and
``[pipeline]`` (``PipelineCfg``). ``[pipeline] plant = "NAME"`` (default ``table1``) names the
plant preset the file's own plant sections are laid over: the plant of every command that
reads the file. Unknown sections or keys are errors that name them; a value is never
overridden silently (command-line flags are laid over the tree before it is validated).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from pirlhfi.sim import presets
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError, check_keys
from pirlhfi.sim.params import SimPars
from pirlhfi.toml_writer import toml_value
from pirlhfi.train.ddpg_config import DDPGConfig
from pirlhfi.train.env import EnvConfig, HfiAmplitudeVecEnv
from pirlhfi.train.reward import ALGOS, RewardPars, for_algo

__all__ = ["PipelineCfg", "RunConfig", "load", "pipeline_presets", "show"]

SECTIONS = (*SimPars.SECTIONS, "ctrl", "env", "train", "pipeline")


@dataclass(frozen=True)
class PipelineCfg:
    """What the pipeline runs beyond one training run's hyperparameters."""

    plant: str = "table1"  # plant preset the file's plant sections are laid over
    algos: tuple[str, ...] = ALGOS  # trained agents; both for Table 2
    seeds: tuple[int, ...] = (0,)  # training seeds (one process per run, one per core)
    eval_quick: bool = True  # the short scenario subset instead of the full suite
    eval_seeds: int = 2  # noise seeds of the evaluation
    calib_episodes: int = 2  # env episodes of the trained actor recorded for quantization
    sil_quick: bool = True  # SIL on the short scenario subset
    clock_mhz: float = 150.0  # DSP clock of the latency budget
    # actor latency budget, µs (the paper's 18 at 150 MHz); None: cycles measured and reported
    # against the paper's 18 µs, not a check (the pipeline does not fail on them)
    budget_us: float | None = None
    workers: int = 2  # parallel training processes

    def __post_init__(self) -> None:
        if not self.algos or any(a not in ALGOS for a in self.algos):
            raise ParameterError(f"pipeline.algos: each of {list(ALGOS)}; got {self.algos!r}")
        if not self.seeds or any(not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ParameterError(f"pipeline.seeds: integers >= 0, got {self.seeds!r}")
        for name in ("eval_seeds", "calib_episodes", "workers"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ParameterError(f"pipeline.{name}: an integer >= 1, got {v!r}")
        for name in ("clock_mhz", "budget_us"):
            v = getattr(self, name)
            if name == "budget_us" and v is None:
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"pipeline.{name}: a finite number > 0, got {v!r}")
        if self.plant not in presets.names():
            raise ParameterError(
                f"pipeline.plant: {self.plant!r} is not a plant preset; known "
                f"{', '.join(presets.names())}"
            )


@dataclass(frozen=True)
class RunConfig:
    """The parsed, validated configuration. ``train`` carries the [train] settings with the
    default algo and seed; a run's own is ``ddpg(algo, seed)``."""

    source: str  # the preset name or file it was loaded from
    tree: dict[str, Any]  # the merged TOML tree (plant sections complete)
    pars: SimPars
    ctrl: CtrlPars
    env: EnvConfig
    train: DDPGConfig
    pipeline: PipelineCfg

    def ddpg(self, algo: str, seed: int) -> DDPGConfig:
        """The DDPGConfig of one run."""
        return dataclasses.replace(self.train, algo=algo, seed=seed)

    def reward(self, algo: str) -> RewardPars:
        """The reward of an algorithm (PIRL: [env.reward]'s λ; standard RL: λ = 0)."""
        return for_algo(self.env.reward, algo)

    def make_env(self, algo: str, num_envs: int) -> HfiAmplitudeVecEnv:
        """The training environment of an algorithm: this plant, controller tuning, [env]
        settings, the algorithm's reward and the run's discount."""
        env = dataclasses.replace(self.env, reward=self.reward(algo))
        return HfiAmplitudeVecEnv(num_envs, env, self.pars, self.ctrl, gamma=self.train.gamma)

    def validator(self, algo: str):
        """The trainer's validation score for an algorithm's runs (train/validation.py), or
        None when [train] eval_every is 0."""
        if not self.train.eval_every:
            return None
        from pirlhfi.train.validation import Validator

        t = self.train
        env = dataclasses.replace(self.env, reward=self.reward(algo))
        return Validator(
            self.pars, self.ctrl, env, t.eval_episodes, t.eval_seed, t.eval_set, t.eval_noise_seeds
        )

    def env_meta(self, algo: str) -> dict[str, Any]:
        """What a training run records about its environment (result.json, checkpoint): the
        source, the plant, the controller tuning and the algorithm's env settings."""
        env = dataclasses.replace(self.env, reward=self.reward(algo))
        return {
            "preset": self.source,
            "obs": self.env.obs,
            "plant": dataclasses.asdict(self.pars),
            "ctrl": dataclasses.asdict(self.ctrl),
            "env": dataclasses.asdict(env),
        }

    def digest(self) -> str:
        """A short hash of every effective value (``show``'s text)."""
        return hashlib.sha256(show(self).encode()).hexdigest()[:16]


def pipeline_presets() -> list[str]:
    """The names of the shipped pipeline presets (pirlhfi/presets/)."""
    folder = resources.files("pirlhfi") / "presets"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def _source_tree(source: str | Path) -> dict[str, Any]:
    """The TOML tree a source names (see the module docstring)."""
    name = str(source)
    if name.endswith(".toml"):
        return presets.read_toml(Path(name))
    if name in pipeline_presets():
        res = resources.files("pirlhfi") / "presets" / f"{name}.toml"
        return presets.read_toml(Path(str(res)), res.read_text(encoding="utf-8"))
    if name in presets.names():
        return {"pipeline": {"plant": name}}
    raise ParameterError(
        f"unknown preset {name!r}",
        hint=f"pipeline presets: {', '.join(pipeline_presets())}; plant presets: "
        f"{', '.join(presets.names())}; or a path to a .toml file",
    )


def _typed(klass: type, d: dict[str, Any], section: str) -> Any:
    check_keys(d, (f.name for f in fields(klass)), f"[{section}]")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    try:
        return klass(**kw)
    except TypeError as e:
        raise ParameterError(f"[{section}]: {e}") from e


def load(source: str | Path = "quick", overrides: dict[str, Any] | None = None) -> RunConfig:
    """Load a preset or TOML file (see the module docstring), lay ``overrides`` (the same
    section tree, e.g. from command-line flags) over it and validate every section."""
    tree = _source_tree(source)
    if overrides:
        tree = presets.merge(tree, overrides)
    unknown = set(tree) - set(SECTIONS)
    if unknown:
        raise ParameterError(f"unknown section(s) {sorted(unknown)}; allowed {list(SECTIONS)}")
    pipe = _typed(PipelineCfg, dict(tree.get("pipeline", {})), "pipeline")
    plant_tree = presets.merge(
        presets.load(pipe.plant), {k: tree[k] for k in SimPars.SECTIONS if k in tree}
    )
    pars = SimPars.from_dict(plant_tree)
    ctrl = _typed(CtrlPars, dict(tree.get("ctrl", {})), "ctrl")
    env = dict(tree.get("env", {}))
    if "reward" in env:
        env["reward"] = _typed(RewardPars, dict(env["reward"]), "env.reward")
    env_cfg = _typed(EnvConfig, env, "env")
    train = dict(tree.get("train", {}))
    for key in ("algo", "seed"):
        if key in train:
            raise ParameterError(f"[train]: {key!r} is set per run (pipeline.algos/seeds, --algo)")
    ddpg = _typed(DDPGConfig, train, "train")
    merged = presets.merge(tree, plant_tree)
    cfg = RunConfig(str(source), merged, pars, ctrl, env_cfg, ddpg, pipe)
    HfiAmplitudeVecEnv(1, env_cfg, pars, ctrl, gamma=ddpg.gamma)  # cross-section checks now
    return cfg


def show(cfg: RunConfig) -> str:
    """The effective configuration as TOML text (every field, defaults included)."""
    lines: list[str] = []

    def section(name: str, obj: Any) -> None:
        lines.append(f"[{name}]")
        for f in fields(obj):
            v = getattr(obj, f.name)
            if name == "train" and f.name in ("algo", "seed"):
                continue  # set per run from pipeline.algos and pipeline.seeds
            if v is None and f.default is None:
                lines.append(f"# {f.name}: off")
            elif v is None:  # off where the default is on (motor.iron): false turns it off
                lines.append(f"{f.name} = false")
            elif not dataclasses.is_dataclass(v):
                lines.append(f"{f.name} = {toml_value(v)}")
        lines.append("")
        for f in fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                section(f"{name}.{f.name}", v)

    for name in SimPars.SECTIONS:
        section(name, getattr(cfg.pars, name))
    section("ctrl", cfg.ctrl)
    section("env", cfg.env)
    section("train", cfg.train)
    section("pipeline", cfg.pipeline)
    return "\n".join(lines).rstrip() + "\n"
