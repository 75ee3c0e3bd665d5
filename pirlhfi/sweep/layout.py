"""The sweep folder: where each task writes, reading a task's JSON back, and refusing a folder
made with another spec::

    DIR/sweep.toml                               the normalized spec (a rerun must match it)
    DIR/configs/<preset>/<variant>.toml          the effective configuration of each
    DIR/runs/<preset>/<variant>/<algo>_s<seed>/  the training run (pirlhfi train's layout),
                                                 export/, eval/ (run_suite's files), run.json
    DIR/baselines/<preset>/                      eval/ (fixed, heuristic, VESC-style),
                                                 headroom.json/.md, fig_headroom.png, run.json
    DIR/tables/<preset>/table2.md/.csv           Table 2 with every actor of the preset
    DIR/summary.md/.csv/.json, summary.png       mean ± std over seeds per group, the baselines
"""

from __future__ import annotations

import json
from pathlib import Path

from pirlhfi import config as config_mod
from pirlhfi.sim.atomic import write_text_atomic
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sweep.spec import SweepSpec

__all__ = ["baseline_folder", "check_folder", "read_json", "run_folder"]


def run_folder(out: str | Path, spec: SweepSpec, preset: str, variant: str, algo: str, seed: int):
    """DIR/runs/<preset>/<variant>/<algo>_s<seed>."""
    return Path(out) / "runs" / spec.label(preset) / variant / f"{algo}_s{seed}"


def baseline_folder(out: str | Path, spec: SweepSpec, preset: str) -> Path:
    """DIR/baselines/<preset>."""
    return Path(out) / "baselines" / spec.label(preset)


def read_json(path: Path) -> dict | None:
    """The JSON file's dict, None when it is missing or unreadable (a task not finished)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def check_folder(out: Path, spec: SweepSpec) -> None:
    """Refuse a folder made with another spec (or other effective configurations); record
    this one's."""
    texts = {out / "sweep.toml": spec.toml()}
    for p in spec.presets:
        for v in spec.variants:
            cfg = spec.config(p, v.name)
            texts[out / "configs" / spec.label(p) / f"{v.name}.toml"] = config_mod.show(cfg)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError(f"output folder {out} is not writable: {e.strerror}",
                             hint="choose another --out") from e  # fmt: skip
    for path, text in texts.items():
        if path.is_file() and path.read_text(encoding="utf-8") != text:
            what = "spec" if path.name == "sweep.toml" else f"configuration ({path})"
            raise ParameterError(
                f"{out} holds a sweep made with another {what}",
                hint=f"choose another --out, or delete the folder to redo it (compare {path} "
                "with the new one)",
            )
    for path, text in texts.items():
        write_text_atomic(path, text)
