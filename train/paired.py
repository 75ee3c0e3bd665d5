"""Paired comparison of two policies' mean cost J on the same cells (scenario × noise seed).

Both policies ran the same scenarios with the same noise seeds, so each cell's difference
d = J_a − J_b cancels what the cell does to both (the operating point, the noise realisation).
The estimand is the suite's mean over its *fixed* scenarios of the expected difference over
the noise: mean_s E[d_s]. The scenarios are the suite's design, not a sample of operating
points (its mean J is defined over them), so the only chance in the estimate is the noise
seed, and the variance is the within-scenario one:

    Var(d̄) = (1/S²) Σ_s s_s² / K,    s_s² the variance of d over the K seeds of scenario s,

with a t-quantile on Welch-Satterthwaite degrees of freedom (the noise differs a lot between
scenarios). This is a stratified paired t-interval. A t-interval over the S·K cells pooled
would count the scenario-to-scenario spread of d (an oracle gains much at some operating
points, nothing at others) as noise and be too wide; an interval clustered by scenario would
answer "over a population of operating points", which the suite does not sample. It needs
K >= 2 seeds; with one seed the interval is None.

Units: J and the differences are the training cost per 1 ms step (dimensionless, eq. 5);
"ratio" values are fractions of the reference's mean J (0.005 = 0.5 %). The ratio's interval
divides by the reference's estimated mean J, taken as exact (its own noise changes the
ratio by its relative error, ~0.1 %, a second-order effect).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from pirlhfi.sim.errors import ParameterError

__all__ = ["LEVEL", "TARGET", "paired"]

LEVEL = 0.95  # confidence level of the intervals
TARGET = 0.005  # the half-width the claims need: 0.5 % of the reference's mean J
MAX_SEEDS = 100_000  # seeds_needed above this is reported as None


def _half_width(var_s: np.ndarray, n_seeds: int, level: float) -> tuple[float, float]:
    """(half-width, degrees of freedom) of the stratified interval for per-scenario variances
    var_s of the difference and n_seeds seeds per scenario."""
    v = var_s / n_seeds / var_s.size**2  # each scenario's share of Var(d̄)
    total = float(v.sum())
    if total == 0.0:
        return 0.0, math.inf
    df = total**2 / float(np.sum(v**2) / (n_seeds - 1))
    return float(stats.t.ppf(0.5 + level / 2, df)) * math.sqrt(total), df


def paired(a, b, level: float = LEVEL, target: float = TARGET) -> dict:
    """Policy a against the reference b: a and b are J per cell, shape (scenarios, seeds),
    the same cells for both. Returns a JSON-able dict:

    - ``mean_a``, ``mean_b``: the mean J of each over the cells;
    - ``diff``: mean of J_a − J_b (negative: a costs less); ``ratio``: diff / mean_b;
    - ``ci``, ``ci_ratio``: its ``level`` interval [lo, hi], in J and as a fraction of mean_b
      (None with one seed); ``half_width_ratio``: the interval's half-width / mean_b;
    - ``df``: the t-quantile's degrees of freedom; ``n_scenarios``, ``n_seeds``;
    - ``seeds_needed``: the least seeds per scenario for a half-width <= target · mean_b at the
      observed per-scenario variances (``cells_needed`` = scenarios × that; None with one
      seed, or beyond MAX_SEEDS).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.size == 0:
        raise ParameterError(
            f"paired: need two (scenarios, seeds) arrays, got {a.shape}, {b.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ParameterError("paired: costs must be finite")
    if b.mean() <= 0:
        raise ParameterError(f"paired: the reference's mean J must be > 0, got {b.mean()}")
    d = a - b
    n_sc, k = d.shape
    mean_b = float(b.mean())
    out = {"mean_a": float(a.mean()), "mean_b": mean_b, "diff": float(d.mean())}
    out |= {"ratio": out["diff"] / mean_b, "n_scenarios": n_sc, "n_seeds": k, "level": level}
    out |= dict.fromkeys(("ci", "ci_ratio", "half_width_ratio", "df"))
    out |= dict.fromkeys(("seeds_needed", "cells_needed"))
    if k < 2:
        return out
    var_s = d.var(axis=1, ddof=1)
    hw, df = _half_width(var_s, k, level)
    out["ci"] = [out["diff"] - hw, out["diff"] + hw]
    out["ci_ratio"] = [x / mean_b for x in out["ci"]]
    out["half_width_ratio"] = hw / abs(mean_b)
    out["df"] = df if math.isfinite(df) else None  # None: no spread at all
    goal = target * abs(mean_b)
    # the normal quantile's answer is a lower bound (t > z); step up from it to the least
    z = float(stats.norm.ppf(0.5 + level / 2))
    n = max(2, math.ceil((z * math.sqrt(var_s.sum()) / n_sc / goal) ** 2))
    while n <= MAX_SEEDS and _half_width(var_s, n, level)[0] > goal:
        n += 1
    if n <= MAX_SEEDS:
        out["seeds_needed"], out["cells_needed"] = n, n * n_sc
    return out
