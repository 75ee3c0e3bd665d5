"""The sweep spec: a grid of training runs (preset × variant × algorithm × seed) and what each
run's evaluation and each preset's baselines run, read from a TOML file and validated::

    [sweep]
    presets = ["table1", "saturated"]        # preset names or TOML paths (config.load)
    algos = ["pirl", "rl"]
    seeds = [0, 1, 2, 3, 4]
    overrides = {train = {episodes = 800}}   # laid over every run's configuration
    [[sweep.variant]]                         # optional (ablations); default one "base"
    name = "paper-obs"
    overrides = {env = {obs = "paper"}}       # laid over the sweep's overrides
    [evaluate]
    seeds = 2          # noise seeds of the evaluation suite
    quick = false      # the quick subset instead of the full suite
    embedded = true    # also export the actor and evaluate the integer one in the controller
    isr = false        # and run the whole ISR with it on the emulated Cortex-M4 (a sized export)
    headroom = true    # per preset: best constant, per-scenario oracle, tuned schedule, VESC
    fixed = [2.0]      # constant V_h baselines per preset
    headroom_points = 15, headroom_fit_episodes = 64, headroom_fit_evals = 150

Baselines use each preset's configuration with the sweep's overrides but no variant's.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pirlhfi import config as config_mod
from pirlhfi.sim import presets
from pirlhfi.sim.errors import ParameterError, check_keys
from pirlhfi.toml_writer import toml_value
from pirlhfi.train.reward import ALGOS

__all__ = ["EvalSpec", "SweepSpec", "Variant", "load_spec", "parse_spec"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class Variant:
    """An ablation: a name (its folder) and a config tree laid over the sweep's overrides."""

    name: str = "base"
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class EvalSpec:
    """What each run's evaluation and each preset's baselines run."""

    seeds: int = 2  # noise seeds 0..seeds-1
    quick: bool = False  # the quick scenario subset
    embedded: bool = True  # export the actor and evaluate the integer one too
    isr: bool = False  # the whole ISR with a sized export's actor on the emulated Cortex-M4
    # (export/latency.py isr_with_actor: cycles against the period, lock-step with the golden)
    headroom: bool = True  # train.headroom per preset
    fixed: tuple[float, ...] = (2.0,)  # constant V_h baselines, V
    headroom_points: int = 15  # constants from vh_min to vh_max of each preset (0.25 V steps
    # over Table 1's 0.5-4 V, 0.129 V over the IPM preset's 0.2-2 V), plus the fixed baselines
    headroom_fit_episodes: int = 64  # training-distribution episodes of the schedule fit
    headroom_fit_evals: int = 150  # its Nelder-Mead evaluations


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring); preset paths are absolute."""

    presets: tuple[str, ...]
    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    overrides: dict = field(default_factory=dict)
    variants: tuple[Variant, ...] = (Variant(),)
    evaluate: EvalSpec = EvalSpec()

    def label(self, preset: str) -> str:
        """The folder name of a preset: its name, or its file's stem."""
        return Path(preset).stem if preset.endswith(".toml") else preset

    def config(self, preset: str, variant: str | None) -> config_mod.RunConfig:
        """The run configuration of a preset under the sweep's overrides and a variant's (None:
        the sweep's only, the baselines')."""
        tree = self.overrides
        if variant is not None:
            v = next(v for v in self.variants if v.name == variant)
            tree = presets.merge(tree, v.overrides)
        return config_mod.load(preset, tree)

    def runs(self) -> list[tuple[str, str, str, int]]:
        """Every (preset, variant, algo, seed) of the grid, in order."""
        return [
            (p, v.name, a, s)
            for p in self.presets
            for v in self.variants
            for a in self.algos
            for s in self.seeds
        ]

    def toml(self) -> str:
        """The normalized spec as TOML (what DIR/sweep.toml holds)."""
        lines = ["[sweep]"]
        lines.append(f"presets = {toml_value(list(self.presets))}")
        lines.append(f"algos = {toml_value(list(self.algos))}")
        lines.append(f"seeds = {toml_value(list(self.seeds))}")
        lines.append(f"overrides = {toml_value(self.overrides)}")
        for v in self.variants:
            lines += ["", "[[sweep.variant]]", f"name = {toml_value(v.name)}"]
            lines.append(f"overrides = {toml_value(v.overrides)}")
        lines += ["", "[evaluate]"]
        for f in dataclasses.fields(EvalSpec):
            lines.append(f"{f.name} = {toml_value(getattr(self.evaluate, f.name))}")
        return "\n".join(lines) + "\n"


def _list(d: dict, key: str, where: str, kind: type | tuple[type, ...], required: bool = True):
    if key not in d:
        if required:
            raise ParameterError(f"{where}.{key}: required")
        return None
    v = d[key]
    ok = (
        isinstance(v, list)
        and v
        and all(isinstance(x, kind) and not isinstance(x, bool) for x in v)
    )
    if not ok or len(set(v)) != len(v):
        raise ParameterError(f"{where}.{key}: a non-empty list of distinct values, got {v!r}")
    return v


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _table(v: Any, where: str) -> dict:
    if not isinstance(v, dict):
        raise ParameterError(f"{where}: a table of config sections, got {v!r}")
    return v


def parse_spec(tree: dict, base: Path | None = None) -> SweepSpec:
    """Validate a spec tree (errors name the key); TOML paths among the presets are resolved
    against ``base`` (the spec file's folder). Every (preset, variant) configuration is loaded
    here, so a bad override fails before anything runs."""
    check_keys(tree, ("sweep", "evaluate"), "spec")
    sw = _table(tree.get("sweep"), "[sweep]") if "sweep" in tree else {}
    check_keys(sw, ("presets", "algos", "seeds", "overrides", "variant"), "sweep")
    raw_presets = _list(sw, "presets", "sweep", str)
    algos = _list(sw, "algos", "sweep", str)
    if any(a not in ALGOS for a in algos):
        raise ParameterError(f"sweep.algos: each of {list(ALGOS)}, got {algos!r}")
    seeds = _list(sw, "seeds", "sweep", int)
    if any(s < 0 for s in seeds):
        raise ParameterError(f"sweep.seeds: integers >= 0, got {seeds!r}")
    overrides = _table(sw.get("overrides", {}), "sweep.overrides")
    variants = []
    raw_variants = sw.get("variant", [{"name": "base"}])
    if not isinstance(raw_variants, list) or not raw_variants:
        raise ParameterError("sweep.variant: a list of tables ([[sweep.variant]])")
    for i, v in enumerate(raw_variants):
        where = f"sweep.variant[{i}]"
        check_keys(_table(v, where), ("name", "overrides"), where)
        name = v.get("name")
        if not isinstance(name, str) or not _NAME.match(name):
            raise ParameterError(f"{where}.name: a folder name ([A-Za-z0-9._-]), got {name!r}")
        variants.append(Variant(name, _table(v.get("overrides", {}), f"{where}.overrides")))
    if len({v.name for v in variants}) != len(variants):
        raise ParameterError(
            f"sweep.variant: names must be distinct, got {[v.name for v in variants]}"
        )
    ev = _table(tree.get("evaluate", {}), "[evaluate]")
    check_keys(ev, tuple(f.name for f in dataclasses.fields(EvalSpec)), "evaluate")
    kw: dict[str, Any] = {}
    for name, v in ev.items():
        default, where = getattr(EvalSpec(), name), f"evaluate.{name}"
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise ParameterError(f"{where}: true or false, got {v!r}")
        elif isinstance(default, tuple):
            v = tuple(float(x) for x in _list(ev, name, "evaluate", (int, float)))
        elif isinstance(default, float):
            if not (_number(v) and 0 < v < math.inf):
                raise ParameterError(f"{where}: a number > 0, got {v!r}")
            v = float(v)
        elif not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ParameterError(f"{where}: an integer >= 1, got {v!r}")
        kw[name] = v
    resolved = []
    for p in raw_presets:
        if p.endswith(".toml"):
            path = Path(p) if Path(p).is_absolute() or base is None else base / p
            p = str(path.resolve())
        resolved.append(p)
    spec = SweepSpec(
        tuple(resolved), tuple(algos), tuple(seeds), overrides, tuple(variants), EvalSpec(**kw)
    )
    labels = [spec.label(p) for p in spec.presets]
    bad = [x for x in labels if not _NAME.match(x)]
    if bad or len(set(labels)) != len(labels):
        raise ParameterError(
            f"sweep.presets: folder names must be distinct and plain, got {labels}"
        )
    for p in spec.presets:
        for v in [None, *(v.name for v in spec.variants)]:
            what = f"sweep.presets {spec.label(p)!r}" + (f", variant {v!r}" if v else "")
            try:
                cfg = spec.config(p, v)
            except ParameterError as e:
                raise ParameterError(f"{what}: {e}", hint=e.hint) from e
            bad_v = [x for x in spec.evaluate.fixed if not cfg.ctrl.vh_min <= x <= cfg.ctrl.vh_max]
            if bad_v:
                raise ParameterError(
                    f"evaluate.fixed: {bad_v} outside [{cfg.ctrl.vh_min}, {cfg.ctrl.vh_max}] V "
                    f"of {what}"
                )
    return spec


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file."""
    path = Path(path)
    try:
        return parse_spec(presets.read_toml(path), path.parent)
    except ParameterError as e:
        if str(path) in str(e):
            raise
        raise ParameterError(f"{path}: {e}", hint=e.hint) from e
