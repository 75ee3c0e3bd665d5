"""Sweeps: a grid of training runs (preset × variant × algorithm × seed), each a normal training
run plus its export and evaluation, executed as Ray tasks or one after another in-process, then
aggregated into one table and figure.

``spec`` (the TOML spec: ``load_spec``, ``parse_spec``), ``layout`` (the sweep folder),
``tasks`` (one run, one preset's baselines), ``runner`` (``run``: the tasks as Ray tasks or
in-process, resumable), ``aggregate`` (mean ± std over the seeds), ``report`` (summary.md/.csv/
.png, Table 2 per preset).
"""

from pirlhfi.sweep.runner import run
from pirlhfi.sweep.spec import EvalSpec, SweepSpec, Variant, load_spec, parse_spec

__all__ = ["EvalSpec", "SweepSpec", "Variant", "load_spec", "parse_spec", "run"]
