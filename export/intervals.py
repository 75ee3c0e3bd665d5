"""Proven pre-activation ranges of an MLP over an input box, by interval propagation.

For a Linear layer y = W x + b with every x_j in [lo_j, hi_j], each y_i lies in
[b_i + Σ_j min(W_ij lo_j, W_ij hi_j), b_i + Σ_j max(W_ij lo_j, W_ij hi_j)] (exact for one layer);
ReLU maps an interval to an interval. Through several layers the correlation between neurons is
lost, so the ranges are sound but wider than what inputs reach. Cutting the input box into
``splits`` equal parts per entry (``splits ** n_in`` sub-boxes that together cover it) and
propagating each sub-box on its own tightens them. Every float64 sum is widened outward by
1e-9 of the sum of its absolute terms (far above float64 rounding, ≤ n · 1.1e-16), so rounding
cannot make a range too narrow.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["layer_ranges", "propagate", "splits_for", "sub_boxes"]

WIDEN = 1e-9  # relative outward widening of every computed bound


def splits_for(n_in: int, max_sub_boxes: int) -> int:
    """The largest number of parts per input entry with ``parts ** n_in <= max_sub_boxes``
    (at least 1)."""
    s = 1
    while (s + 1) ** n_in <= max_sub_boxes:
        s += 1
    return s


def sub_boxes(lo, hi, splits: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners [splits ** n, n] of the sub-boxes that tile the box [lo, hi]."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    n = lo.shape[0]
    edges = [np.linspace(lo[j], hi[j], splits + 1) for j in range(n)]
    idx = np.array(list(itertools.product(range(splits), repeat=n)), dtype=np.int64)
    box_lo = np.stack([edges[j][idx[:, j]] for j in range(n)], axis=1)
    box_hi = np.stack([edges[j][idx[:, j] + 1] for j in range(n)], axis=1)
    return box_lo, box_hi


def propagate(
    layers: list[tuple[np.ndarray, np.ndarray]], box_lo: np.ndarray, box_hi: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per layer, per sub-box [B, n_out]: the proven min and max of the layer's pre-activation
    W x + b over every input of the sub-box (rows of box_lo/box_hi [B, n_in]), ReLU between
    layers (the float network of quantize.float_forward: layers [(W [out, in], b [out])])."""
    lo_b, hi_b = box_lo, box_hi
    out = []
    for w, b in layers:
        wp, wn = np.maximum(w, 0.0), np.minimum(w, 0.0)
        slack = WIDEN * (np.maximum(np.abs(lo_b), np.abs(hi_b)) @ np.abs(w).T + np.abs(b))
        y_lo = lo_b @ wp.T + hi_b @ wn.T + b - slack
        y_hi = hi_b @ wp.T + lo_b @ wn.T + b + slack
        out.append((y_lo, y_hi))
        lo_b, hi_b = np.maximum(y_lo, 0.0), np.maximum(y_hi, 0.0)
    return out


def layer_ranges(
    layers: list[tuple[np.ndarray, np.ndarray]], lo, hi, splits: int = 1
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per layer the proven (min, max) of every output over the whole box [lo, hi]: hidden
    layers after ReLU, the last layer before its activation."""
    pre = propagate(layers, *sub_boxes(lo, hi, splits))
    out = []
    for k, (y_lo, y_hi) in enumerate(pre):
        if k < len(layers) - 1:
            y_lo, y_hi = np.maximum(y_lo, 0.0), np.maximum(y_hi, 0.0)
        out.append((y_lo.min(axis=0), y_hi.max(axis=0)))
    return out
