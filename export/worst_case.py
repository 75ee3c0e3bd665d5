"""The largest C-vs-float error a search finds over an export's input box: a lower bound on the
true maximum, which the proven bound (quantize.error_bound) is judged against.

Uniform samples of a 6-input box rarely land where the rounding errors of 128 neurons add up:
on the quick pipeline's 6-64-64-1 actor 10^5 of them find 3.7-3.9 mV, this search 6.0-6.2 mV
(tests/test_box_bound.py). The search is a seeded random local search on the integer inputs:
the KEEP worst uniform samples each try MOVES perturbations per round for ROUNDS rounds
(Gaussian, on a random half of the inputs, std RADIUS of the box's width shrinking by SHRINK
per round, at least 1 LSB), keeping a move where the error grows. Errors are |fixed − float|
(V) as quantize.fixed_minus_float computes them: the integer reference (bit-exact with the C)
against the float actor in float64.
"""

from __future__ import annotations

import numpy as np

__all__ = ["worst_inputs"]

KEEP = 256  # chains, started from the worst uniform samples
MOVES = 16  # perturbations per chain and round
ROUNDS = 400
RADIUS = 0.2  # first perturbation std, fraction of the box's width per input
SHRINK = 0.985  # per round


def _errors(q, x: np.ndarray) -> np.ndarray:
    """max over outputs of |fixed − float| (V) per integer input row."""
    from pirlhfi.export.quantize import fixed_minus_float

    return np.abs(fixed_minus_float(q, x.astype(np.int16))).max(axis=1)


def worst_inputs(q, x_start: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The search's end points [KEEP, n_in] (int16 LSBs, inside q's declared box) and their
    errors (V), from the KEEP worst rows of x_start (int16 inputs of the box; seeded)."""
    lo = np.asarray(q.model.in_lo, dtype=np.int64)
    hi = np.asarray(q.model.in_hi, dtype=np.int64)
    rng = np.random.default_rng(seed)
    x = np.asarray(x_start, dtype=np.int64)
    err = _errors(q, x)
    pick = np.argsort(-err, kind="stable")[:KEEP]
    x, err = x[pick], err[pick]
    k, n_in = x.shape
    width = (hi - lo).astype(np.float64)
    rows = np.arange(k)
    for r in range(ROUNDS):
        step = np.maximum(RADIUS * SHRINK**r * width, 1.0)
        move = rng.standard_normal((k, MOVES, n_in)) * step * (rng.random((k, MOVES, n_in)) < 0.5)
        cand = np.clip(x[:, None, :] + np.round(move).astype(np.int64), lo, hi)
        e = _errors(q, cand.reshape(k * MOVES, n_in)).reshape(k, MOVES)
        best = np.argmax(e, axis=1)
        better = e[rows, best] > err
        x[better] = cand[rows, best][better]
        err[better] = e[rows, best][better]
    return x.astype(np.int16), err
