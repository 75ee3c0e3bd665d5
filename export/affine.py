"""Proven bound on |tanh(ẑ) − tanh(z)| between an integer MLP and its float twin over an input
box, by affine arithmetic (zonotopes) refined by branch and bound on sub-boxes.

What is compared, for every integer input x of the box (the same x enters both, so the input
error is 0): the float network a_l = relu(W_l a_(l−1) + b_l) (no ReLU on the last layer, whose
output is z) and the integer one, written in real units, â_l = g_l(round_l(Ŵ_l â_(l−1) + b̂_l))
with Ŵ, b̂ the quantized weights and biases as reals (exact: integer · 2^-f), round_l the
requantization rshift_round to the output format (error in (−h_l, h_l], h_l = 2^-(fo+1), 0 when
the shift is 0) and g_l = relu ∘ sat16 (sat16 alone on the last layer).

Symbols. Every quantity is an affine form c + Σ_k g_k ε_k of symbols ε_k ∈ [−1, 1], all functions
of x: the input symbols (x = box centre + half-width · ε), and per layer and neuron one fresh
symbol of the float activation and one of the error. Both the float activation a_l and the
error δ_l = â_l − a_l are forms over the same symbols, so the weight error (Ŵ − W) a_(l−1), the
propagated error Ŵ δ_(l−1) and the new rounding all stay correlated with the input and with one
another; interval arithmetic (the export's former bound) took |Ŵ| |e| per layer and lost that.

Per layer, with p = W a + b the float pre-activation and δ_pre = (Ŵ − W) a + Ŵ δ + (b̂ − b) + r
(|r| ≤ h) the pre-activation error, so p̂ = p + δ_pre:
- float ReLU (DeepZ): p proven ≥ 0 keeps p, ≤ 0 gives 0, otherwise relu(p) = λ p + ν + ν η with
  λ = u/(u − l), ν = −λ l/2 on the proven range [l, u] of p (a fresh symbol η).
- error through g: δ_post = g(p̂) − relu(p) = [g(p̂) − g(p)] + [g(p) − relu(p)]. The second
  term is 0 where p ≤ m = 32767 · 2^-fo (the quantizer picks the formats from the ranges of
  export/intervals.py, so it is 0 everywhere in practice), else in [−(max p − m), 0]. g is
  nondecreasing and 1-Lipschitz, so g(p̂) − g(p) = t · δ_pre for some t ∈ [0, 1]: saturation
  needs no argument of its own. Proven p, p̂ ≤ 0: it is 0; proven p, p̂ ∈ [0, m] (g's
  identity range): it is δ_pre; otherwise μ δ_pre + β with β ∈ [min, max] of (t − μ) d over
  the corners t ∈ {0, 1}, d ∈ {l, u} of δ_pre's range (the extremes of a bilinear function),
  μ the breakpoint of that width that makes it smallest. A fresh symbol ξ per neuron carries
  β, the second term and the rounding.
- last layer: |sat(ẑ) − sat(z)| ≤ |δ_pre| (sat is 1-Lipschitz), and both lie in the proven
  range H of z and ẑ clipped to the Q(tanh_in_frac) range, so |tanh(sat ẑ) − tanh(sat z)| ≤
  min(max|δ_pre| · sech²(min_H |v|), tanh(max H) − tanh(min H)) (mean value theorem).

Float64 arithmetic: every affine step's rounding is far below ``intervals.WIDEN`` of the sum of
the absolute values of its terms; that much is added to each neuron's fresh symbol and to
every computed range, so the forms stay sound in floating point. A caller-given per-neuron
``slack`` on layer 1 (the float64 folding of the normalization into layer 1) enters both
the float range and the error.

Branch and bound: the box's integer points are split in two along the input of largest
Σ_i |W1_ij| · width_j, always cutting the sub-boxes with the largest bound first, until
``budget`` sub-boxes have been evaluated or the bound is down to ``target``; a sub-box keeps the smaller of its own bound and its
parent's (both are proven for it). The result is the maximum over the leaves, which tile the
box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pirlhfi.export.intervals import WIDEN

__all__ = ["Layer", "box_bounds", "tanh_gap_bound"]

CHUNK = 256  # sub-boxes evaluated together (memory: CHUNK · width · symbols float64)


@dataclass(frozen=True)
class Layer:
    """One layer of the float network and of its integer twin, all in real units.

    w, b: float weights [out, in] and bias [out]; wq, bq: the quantized ones as reals (integer
    · 2^-f, so exact in float64); half_ulp [out]: the requantization rounding radius 2^-(fo+1)
    (0 where the shift is 0); out_max: the largest value of the output format, 32767 · 2^-fo;
    relu: hidden layer; slack [out]: a further proven bound on |float pre-activation − p| (0
    except for the normalization folding of layer 1).
    """

    w: np.ndarray
    b: np.ndarray
    wq: np.ndarray
    bq: np.ndarray
    half_ulp: np.ndarray
    out_max: float
    relu: bool
    slack: np.ndarray


def _range(c, rad):
    """Proven [lo, hi] of c + [−rad, rad] (widened for float64 rounding)."""
    pad = WIDEN * (np.abs(c) + rad)
    return c - rad - pad, c + rad + pad


def _rad(g):
    """Radius of the generators g [n, B, S] per neuron and sub-box: Σ_k |g_k| [n, B]."""
    return np.abs(g).sum(axis=-1)


def _mat(w, g):
    """w [out, n] times the generators g [n, B, S] (one GEMM): [out, B, S]."""
    n, nb, ns = g.shape
    return (w @ g.reshape(n, nb * ns)).reshape(w.shape[0], nb, ns)


def _fresh(v):
    """[n, B] -> [n, B, n] generators of one fresh symbol per neuron, v its coefficient."""
    out = np.zeros(v.shape + v.shape[:1])
    idx = np.arange(v.shape[0])
    out[idx, :, idx] = v
    return out


def _bowtie(lo, hi):
    """Slope μ and interval [β_lo, β_hi] with t · d − μ d ∈ [β_lo, β_hi] for every t ∈ [0, 1]
    and d ∈ [lo, hi]: μ the breakpoint of the interval's width that makes it smallest."""
    span = np.where(hi > lo, hi - lo, 1.0)
    one = np.ones_like(lo)
    mu = np.stack([0 * one, 0.5 * one, one, np.clip(hi / span, 0, 1), np.clip(-lo / span, 0, 1)])
    corners = np.stack([-mu * lo, -mu * hi, (1 - mu) * lo, (1 - mu) * hi])
    b_lo, b_hi = corners.min(axis=0), corners.max(axis=0)
    k = np.argmin(b_hi - b_lo, axis=0)[None]
    return tuple(np.take_along_axis(v, k, axis=0)[0] for v in (mu, b_lo, b_hi))


def box_bounds(layers: list[Layer], lo: np.ndarray, hi: np.ndarray, tanh_lim) -> np.ndarray:
    """Per sub-box (rows of lo, hi [B, n_in], inputs in the layer-1 input units) the proven
    max of |tanh(sat ẑ) − tanh(sat z)| (dimensionless); tanh_lim = (min, max) of the tanh input
    format (sat's range, real units).

    Layout [neuron, sub-box, symbol]; the float activation's generators ``ga`` span the input
    and float symbols (A), the error's span those (``gda``) and the error symbols (``gdx``).
    """
    ca = ((lo + hi) / 2.0).T
    ga = _fresh(((hi - lo) / 2.0).T)
    cd, gda, gdx = np.zeros_like(ca), np.zeros_like(ga), np.zeros((*ga.shape[:2], 0))
    # the radii _rad(ga), _rad(gda) + _rad(gdx), carried from layer to layer (a ReLU's forms are
    # its input's times λ or μ >= 0, plus one fresh symbol per neuron)
    r_a, r_d = ((hi - lo) / 2.0).T, np.zeros_like(ca)
    for layer in layers:
        n_out, n_a = layer.w.shape[0], ga.shape[-1]
        dw, db = layer.wq - layer.w, layer.bq - layer.b
        g_both = _mat(np.concatenate([layer.w, dw]), ga)
        gp, g_err = g_both[:n_out], g_both[n_out:]
        g_prop = _mat(layer.wq, np.concatenate([gda, gdx], axis=-1))
        gpa, gpx = g_err + g_prop[..., :n_a], g_prop[..., n_a:]
        ra, rd = np.abs(ca) + r_a, np.abs(cd) + r_d
        cp = layer.w @ ca + layer.b[:, None]
        sp = WIDEN * (np.abs(layer.w) @ ra + np.abs(layer.b)[:, None]) + layer.slack[:, None]
        cdp = dw @ ca + layer.wq @ cd + db[:, None]
        sdp = WIDEN * (np.abs(dw) @ ra + np.abs(layer.wq) @ rd + np.abs(db)[:, None])
        sdp = sdp + (layer.half_ulp + layer.slack)[:, None]
        rx, rp, rpa = _rad(gpx), _rad(gp), _rad(gpa)
        p_lo, p_hi = _range(cp, rp + sp)
        d_lo, d_hi = _range(cdp, rpa + rx + sdp)
        h_lo, h_hi = _range(cp + cdp, _rad(gp + gpa) + rx + sp + sdp)
        if not layer.relu:
            lim_lo, lim_hi = tanh_lim
            v_lo = np.clip(np.minimum(p_lo, h_lo), lim_lo, lim_hi)
            v_hi = np.clip(np.maximum(p_hi, h_hi), lim_lo, lim_hi)
            near = np.where((v_lo <= 0) & (v_hi >= 0), 0.0, np.minimum(np.abs(v_lo), np.abs(v_hi)))
            dz = np.maximum(np.abs(d_lo), np.abs(d_hi))
            gap = np.minimum(dz / np.cosh(near) ** 2, np.tanh(v_hi) - np.tanh(v_lo))
            return np.max(gap + WIDEN * (1.0 + dz), axis=0)
        # float ReLU (DeepZ)
        lam = np.where(p_lo >= 0, 1.0, np.where(p_hi <= 0, 0.0, p_hi / (p_hi - p_lo)))
        nu = np.where((p_lo < 0) & (p_hi > 0), -lam * p_lo / 2.0, 0.0)
        ca, ga_n, eta = lam * cp + nu, lam[..., None] * gp, lam * sp + nu
        # error through g = relu ∘ sat16, and g(p) − relu(p) ∈ [−over, 0]
        over = np.maximum(p_hi - layer.out_max, 0.0)
        dead = (p_hi <= 0) & (h_hi <= 0)
        live = (p_lo >= 0) & (h_lo >= 0) & (np.maximum(p_hi, h_hi) <= layer.out_max)
        mu, b_lo, b_hi = _bowtie(d_lo, d_hi)
        mu = np.where(dead, 0.0, np.where(live, 1.0, mu))
        b_lo = np.where(dead | live, 0.0, b_lo) - over
        b_hi = np.where(dead | live, 0.0, b_hi)
        cd, gda_n, gdx_n = mu * cdp + (b_lo + b_hi) / 2.0, mu[..., None] * gpa, mu[..., None] * gpx
        xi = mu * sdp + (b_hi - b_lo) / 2.0
        r_an, r_dn = lam * rp, mu * (rpa + rx)  # _rad(ga_n), _rad(gda_n) + _rad(gdx_n)
        eta = eta + WIDEN * (np.abs(ca) + r_an + eta)
        xi = xi + WIDEN * (np.abs(cd) + r_dn + xi)
        r_a, r_d = r_an + np.abs(eta), r_dn + np.abs(xi)
        ga = np.concatenate([ga_n, _fresh(eta)], axis=-1)
        gda = np.concatenate([gda_n, np.zeros_like(ga_n[..., :n_out])], axis=-1)
        gdx = np.concatenate([gdx_n, _fresh(xi)], axis=-1)
    raise ValueError("the last layer must have no ReLU")


def _evaluate(layers, lo, hi, tanh_lim) -> np.ndarray:
    """box_bounds in chunks of CHUNK sub-boxes (integer corners lo, hi [B, n_in])."""
    parts = [
        box_bounds(layers, lo[k : k + CHUNK] * 1.0, hi[k : k + CHUNK] * 1.0, tanh_lim)
        for k in range(0, lo.shape[0], CHUNK)
    ]
    return np.concatenate(parts)


def _split_dim(layer: Layer, lo, hi) -> np.ndarray:
    """Per sub-box [B, n_in] the input to cut: the largest Σ_i |W1_ij| · width_j."""
    return np.argmax(np.abs(layer.w).sum(axis=0) * (hi - lo), axis=1)


def tanh_gap_bound(layers: list[Layer], lo, hi, tanh_lim, budget: int, target: float) -> float:
    """Proven max over every integer input of the box [lo, hi] (layer-1 input units) of
    |tanh(sat ẑ) − tanh(sat z)|, by branch and bound over at most ``budget`` sub-box
    evaluations, stopping early once it is ≤ ``target``."""
    lo = np.asarray(lo, dtype=np.int64)[None, :]
    hi = np.asarray(hi, dtype=np.int64)[None, :]
    val = _evaluate(layers, lo, hi, tanh_lim)
    spent = 1
    while spent < budget and np.max(val) > target:
        can = np.any(hi > lo, axis=1)
        order = np.argsort(-np.where(can, val, -np.inf), kind="stable")
        k = min(int(can.sum()), (budget - spent) // 2, CHUNK // 2)
        if k == 0:
            break
        pick = order[:k]
        p_lo, p_hi = lo[pick], hi[pick]
        dim = _split_dim(layers[0], p_lo, p_hi)
        rows = np.arange(k)
        mid = (p_lo[rows, dim] + p_hi[rows, dim]) // 2
        a_hi, b_lo = p_hi.copy(), p_lo.copy()
        a_hi[rows, dim] = mid
        b_lo[rows, dim] = mid + 1
        c_lo, c_hi = np.concatenate([p_lo, b_lo]), np.concatenate([a_hi, p_hi])
        c_val = np.minimum(_evaluate(layers, c_lo, c_hi, tanh_lim), np.tile(val[pick], 2))
        keep = np.ones(len(val), dtype=bool)
        keep[pick] = False
        lo, hi = np.concatenate([lo[keep], c_lo]), np.concatenate([hi[keep], c_hi])
        val = np.concatenate([val[keep], c_val])
        spent += 2 * k
    return float(np.max(val))
