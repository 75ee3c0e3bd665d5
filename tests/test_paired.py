"""The paired comparison (train/paired.py) and the disjoint selection of the headroom's best
constant and oracle (train/headroom.py), on synthetic costs of known distribution."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pirlhfi.sim.errors import ParameterError
from pirlhfi.train import headroom
from pirlhfi.train.paired import paired

S, K = 10, 4  # scenarios, seeds


def _suite(rng):
    """A synthetic suite: per scenario a base J, the true difference of policy a (of both
    signs: an oracle gains at some points, not at others) and a noise level (heteroscedastic)."""
    base = rng.uniform(1.0, 5.0, S)
    delta = rng.normal(-0.05, 0.08, S)
    sigma = rng.uniform(0.01, 0.06, S)
    return base, delta, sigma


def _draw(rng, base, delta, sigma, k):
    """J of a and b on (S, k) cells: both share the cell's noise realisation (same seed, twice
    the size of each policy's own noise)."""
    shared = 2.0 * sigma[:, None] * rng.standard_normal((S, k))
    b = base[:, None] + shared + sigma[:, None] * rng.standard_normal((S, k))
    a = base[:, None] + delta[:, None] + shared + sigma[:, None] * rng.standard_normal((S, k))
    return a, b


def test_interval_covers_the_true_difference_95_percent_of_the_time():
    """2,000 repeats on a fixed suite: the true mean difference (the mean of the per-scenario
    differences) lies in the 95 % interval in 93-97 % of them. Fails for a z = 1 interval
    (~70 %), for an interval over the pooled cells (it counts the scenarios' spread of the
    difference as noise: ~100 %) and for an unpaired one (~100 %)."""
    rng = np.random.default_rng(7)
    base, delta, sigma = _suite(rng)
    hits = 0
    for _ in range(2000):
        lo, hi = paired(*_draw(rng, base, delta, sigma, K))["ci"]
        hits += lo <= delta.mean() <= hi
    assert 0.93 <= hits / 2000 <= 0.97


def test_pairing_shrinks_the_interval_when_cells_share_an_effect():
    """Scenario and seed effects common to both policies cancel in the paired difference. Its
    interval is narrower than the same stratified interval without the pairing (variances of
    a and b added: sqrt(2/10) of it in theory, the shared effect being twice each policy's
    own noise) and far narrower than Welch's over the cells (which also counts the scenarios'
    spread of J), and still covers the truth. Fails when paired() adds the variances."""
    rng = np.random.default_rng(3)
    base, delta, sigma = _suite(rng)
    a, b = _draw(rng, base, delta, sigma, K)
    p = paired(a, b)
    half_paired = (p["ci"][1] - p["ci"][0]) / 2
    var_unpaired = np.sum(a.var(axis=1, ddof=1) + b.var(axis=1, ddof=1)) / K / S**2
    half_unpaired = stats.t.ppf(0.975, S * (K - 1)) * np.sqrt(var_unpaired)
    welch = stats.ttest_ind(a.ravel(), b.ravel(), equal_var=False).confidence_interval(0.95)
    assert half_paired < 0.6 * half_unpaired
    assert half_paired < 0.05 * (welch.high - welch.low) / 2
    assert p["ci"][0] <= delta.mean() <= p["ci"][1]


def test_seeds_needed_reaches_the_target_half_width():
    """seeds_needed from 4 seeds, then fresh draws with that many seeds: their half-width is
    about 0.5 % of J (median within 15 %: the variance is estimated from 4 seeds), and with
    half as many it is clearly larger."""
    rng = np.random.default_rng(11)
    base, delta, sigma = _suite(rng)
    n = paired(*_draw(rng, base, delta, sigma, K))["seeds_needed"]
    assert n > K  # the 4-seed interval does not resolve 0.5 %

    def median_hw(k):
        return np.median(
            [paired(*_draw(rng, base, delta, sigma, k))["half_width_ratio"] for _ in range(40)]
        )

    assert median_hw(n) == pytest.approx(0.005, rel=0.15)
    assert median_hw(max(2, n // 2)) > 1.25 * 0.005


def test_ratio_units_and_one_seed():
    a, b = np.full((3, 1), 2.2), np.full((3, 1), 2.0)
    p = paired(a, b)
    assert p["diff"] == pytest.approx(0.2) and p["ratio"] == pytest.approx(0.1)
    assert p["ci"] is None and p["seeds_needed"] is None  # no within-scenario variance
    with pytest.raises(ParameterError, match="scenarios, seeds"):
        paired(np.ones((3, 2)), np.ones((3, 1)))


def test_oracle_picked_on_its_scoring_seeds_is_biased_low_and_disjoint_is_not():
    """15 identical constants (true J = 1 at every scenario) plus noise: the oracle and best
    constant picked on the seeds they are scored on come out below the truth (the minimum
    picks the lucky noise), picked on disjoint seeds they are unbiased."""
    rng = np.random.default_rng(5)
    G, n_sc, k, sigma, reps = 15, 8, 2, 0.03, 400
    nominal = np.ones(n_sc, dtype=bool)
    same, disjoint, best_same, best_disjoint = [], [], [], []
    for _ in range(reps):
        select = 1.0 + sigma * rng.standard_normal((G, n_sc, k))
        score = 1.0 + sigma * rng.standard_normal((G, n_sc, k))
        g_in, o_in = headroom.select(score.mean(axis=2), nominal)
        g_out, o_out = headroom.select(select.mean(axis=2), nominal)
        same.append(headroom.oracle_cells(score, o_in).mean())
        disjoint.append(headroom.oracle_cells(score, o_out).mean())
        best_same.append(score[g_in].mean())
        best_disjoint.append(score[g_out].mean())
    se = sigma / np.sqrt(k * n_sc * reps)  # of a mean over reps of n_sc × k cells
    # E[min of 15 standard normals] = -1.74: the oracle's bias is -1.74 σ / sqrt(k)
    assert np.mean(same) - 1.0 == pytest.approx(-1.74 * sigma / np.sqrt(k), rel=0.1)
    assert np.mean(best_same) - 1.0 < -10 * se
    assert abs(np.mean(disjoint) - 1.0) < 4 * se
    assert abs(np.mean(best_disjoint) - 1.0) < 4 * se
