"""The effective configuration of a pipeline run: a preset TOML, then command-line overrides.

A config file has the plant sections of ``pirlhfi.sim.params`` (``[motor]``, ``[inverter]``,
``[sensors]``, ``[timing]``), ``[env]`` (``pirlhfi.train.env.EnvConfig`` fields), ``[train]``
(``pirlhfi.train.ddpg.DDPGConfig`` fields) and ``[pipeline]`` (``PipelineCfg`` below). A
``[pipeline] plant = "NAME"`` key names the plant preset the file's own plant sections are laid
over. Unknown sections or keys are errors that name them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pirlhfi.sim import presets
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars

SECTIONS = (*SimPars.SECTIONS, "env", "train", "pipeline")
PIPELINE_PRESETS = ("quick", "paper", "saturated")


@dataclass(frozen=True)
class PipelineCfg:
    """What the pipeline runs beyond one training run's hyperparameters."""

    plant: str = "table1"  # plant preset the file's plant sections are laid over
    algos: tuple[str, ...] = ("pirl", "rl")  # trained agents; both for Table 2
    seeds: tuple[int, ...] = (0,)  # training seeds (one process per run, one per core)
    eval_quick: bool = True  # the short scenario subset instead of the full suite
    eval_seeds: int = 2  # noise seeds of the evaluation
    calib_episodes: int = 2  # env episodes of the trained actor recorded for quantization
    sil_quick: bool = True  # SIL on the short scenario subset
    clock_mhz: float = 150.0  # DSP clock of the latency budget
    budget_us: float = 18.0  # actor latency budget (the paper's 18 µs at 150 MHz)
    workers: int = 2  # parallel training processes

    def __post_init__(self) -> None:
        if not self.algos or any(a not in ("pirl", "rl") for a in self.algos):
            raise ParameterError(f"pipeline.algos: each of 'pirl', 'rl'; got {self.algos!r}")
        if not self.seeds or any(not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ParameterError(f"pipeline.seeds: integers >= 0, got {self.seeds!r}")
        for name in ("eval_seeds", "calib_episodes", "workers"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ParameterError(f"pipeline.{name}: an integer >= 1, got {v!r}")
        for name in ("clock_mhz", "budget_us"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"pipeline.{name}: a finite number > 0, got {v!r}")


def _typed(klass: type, d: dict[str, Any], section: str) -> Any:
    names = {f.name: f for f in fields(klass)}
    unknown = set(d) - set(names)
    if unknown:
        raise ParameterError(
            f"[{section}]: unknown key(s) {sorted(unknown)}; allowed {sorted(names)}"
        )
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    try:
        return klass(**kw)
    except TypeError as e:
        raise ParameterError(f"[{section}]: {e}") from e


@dataclass(frozen=True)
class RunConfig:
    """The parsed, validated configuration: plant, env and train settings, pipeline."""

    raw: dict[str, Any]  # the merged TOML tree
    pars: SimPars
    env: dict[str, Any]  # EnvConfig keyword arguments
    train: dict[str, Any]  # DDPGConfig keyword arguments (without algo/seed)
    pipeline: PipelineCfg


def load(
    preset_or_file: str | Path = "quick", overrides: dict[str, Any] | None = None
) -> RunConfig:
    """Load a pipeline preset (or TOML file), lay ``overrides`` (same section tree) over it."""
    tree = presets.load(preset_or_file)
    if overrides:
        tree = presets.merge(tree, overrides)
    unknown = set(tree) - set(SECTIONS)
    if unknown:
        raise ParameterError(f"unknown section(s) {sorted(unknown)}; allowed {list(SECTIONS)}")
    pipe = _typed(PipelineCfg, dict(tree.get("pipeline", {})), "pipeline")
    plant_tree = presets.load(pipe.plant) if pipe.plant != str(preset_or_file) else {}
    plant_tree = presets.merge(plant_tree, {k: tree[k] for k in SimPars.SECTIONS if k in tree})
    pars = SimPars.from_dict(plant_tree)
    env = dict(tree.get("env", {}))
    train = dict(tree.get("train", {}))
    for key in ("algo", "seed"):
        if key in train:
            raise ParameterError(f"[train]: {key!r} is set by the pipeline (pipeline.algos/seeds)")
    cfg = RunConfig(tree, pars, env, train, pipe)
    env_config(cfg)  # validate now, not when the stage runs
    ddpg_config(cfg, "pirl", 0)
    merged = presets.merge(plant_tree, {k: v for k, v in tree.items() if k not in SimPars.SECTIONS})
    return dataclasses.replace(cfg, raw=merged)


def env_config(cfg: RunConfig) -> Any:
    """The validated pirlhfi.train.env.EnvConfig of ``cfg`` (``[env]``, ``[env.reward]``)."""
    from pirlhfi.train.env import EnvConfig
    from pirlhfi.train.reward import RewardPars

    env = dict(cfg.env)
    if "reward" in env:
        env["reward"] = _typed(RewardPars, dict(env["reward"]), "env.reward")
    return _typed(EnvConfig, env, "env")


def ddpg_config(cfg: RunConfig, algo: str, seed: int) -> Any:
    """The validated pirlhfi.train.ddpg.DDPGConfig of ``cfg`` for one run."""
    from pirlhfi.train.ddpg import DDPGConfig

    return _typed(DDPGConfig, {**cfg.train, "algo": algo, "seed": seed}, "train")


def show(cfg: RunConfig) -> str:
    """The effective configuration as TOML text (every field, defaults included)."""
    lines: list[str] = []

    def section(name: str, obj: Any) -> None:
        lines.append(f"[{name}]")
        for f in fields(obj):
            v = getattr(obj, f.name)
            if name == "train" and f.name in ("algo", "seed"):
                continue  # set per run from pipeline.algos and pipeline.seeds
            if v is None:
                lines.append(f"# {f.name}: off")
            elif not dataclasses.is_dataclass(v):
                lines.append(f"{f.name} = {_toml_value(v)}")
        lines.append("")
        for f in fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                section(f"{name}.{f.name}", v)

    for name in SimPars.SECTIONS:
        section(name, getattr(cfg.pars, name))
    section("env", env_config(cfg))
    section("train", ddpg_config(cfg, "pirl", 0))
    section("pipeline", cfg.pipeline)
    return "\n".join(lines).rstrip() + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)
