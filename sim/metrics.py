"""Evaluation metrics on simulation traces sampled at T_s: eqs. (11), (12), HF loss, THD, lock.

Pure numpy. Inputs are trace arrays in SI units (rad, N·m, A, V, rad/s), either 1-D (time) for
one motor or 2-D (time, motor) with time along axis 0; a metric over time then returns one value
per motor. Every metric is computed over *all samples it is given*: cut the settling time off
first with `settled`. `summarize` does that and computes every metric of one run (the content of
metrics.json).

Bad input raises `ParameterError` (a ValueError) naming the array and the reason: an empty or
too-short window, NaN/inf, the wrong number of dimensions, mismatched shapes.

Separating the HF (carrier) part: `x_hf = x - MA(x)`, a centred moving average over M samples
with M·f_h·T_s an integer, which nulls the carrier and all its harmonics exactly (at T_s = 100 µs,
f_h = 1.2 kHz: M = 25 samples = 3 carrier periods). The MA is computed only where its whole
window lies inside the data, so `hf_components` returns len(x) - 2h samples, h = M // 2, output
sample j belonging to input sample j + h.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars

RAD2DEG = 180.0 / math.pi

# A moving average longer than this many carrier periods is not searched for an exact null.
_MAX_CARRIER_PERIODS = 10
_INTEGER_TOL = 1e-9

Metric = float | np.ndarray


def _trace(x: Any, name: str) -> np.ndarray:
    """Check one trace array: 1-D or 2-D, non-empty, finite; return it as float64."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim not in (1, 2):
        raise ParameterError(
            f"{name}: expected a 1-D (time) or 2-D (time, motor) array, got shape {a.shape}"
        )
    if a.shape[0] == 0:
        raise ParameterError(f"{name}: empty window (no samples)")
    bad = ~np.isfinite(a)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ParameterError(
            f"{name}: {int(bad.sum())} non-finite value(s) (NaN/inf), the first at index {where}"
        )
    return a


def _same_shape(a: np.ndarray, b: np.ndarray, names: str) -> None:
    if a.shape != b.shape:
        raise ParameterError(f"{names}: shapes differ, {a.shape} vs {b.shape}")


def _positive(v: float, name: str) -> float:
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name}: must be finite and > 0, got {v!r}")
    return float(v)


def _out(v: np.ndarray) -> Metric:
    """A 0-d result as a Python float, a per-motor result as an array."""
    return float(v) if np.ndim(v) == 0 else v


def settle_index(T_s: float, settle_s: float) -> int:
    """Index of the first sample at or after ``settle_s`` seconds from the start (T_s in s)."""
    _positive(T_s, "T_s")
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise ParameterError(f"settle_s: must be finite and >= 0, got {settle_s!r}")
    return math.ceil(settle_s / T_s - _INTEGER_TOL)


def settled(x: Any, T_s: float, settle_s: float, name: str = "x") -> np.ndarray:
    """The samples of ``x`` from ``settle_s`` (s) on, i.e. x[settle_index(T_s, settle_s):].

    Raises ParameterError if nothing is left (the window would be empty) or x is not finite.
    """
    a = _trace(x, name)
    n0 = settle_index(T_s, settle_s)
    if n0 >= a.shape[0]:
        raise ParameterError(
            f"{name}: empty window: {a.shape[0]} samples at T_s = {T_s} s "
            f"({a.shape[0] * T_s:.6g} s) leave none after settle_s = {settle_s} s"
        )
    return a[n0:]


def position_error(theta_e: Any, theta_e_hat: Any) -> np.ndarray:
    """Electrical position error θ_e − θ̂_e (rad), wrapped to (−π, π].

    No π ambiguity is removed: an HFI observer of a salient machine can also lock at θ_e + π,
    which shows here as an error near ±π (a lock loss). Start-up is within ±45° e of the true
    angle, so a correct lock is the one near 0. Inputs may be wrapped or unwrapped angles.
    """
    th = _trace(theta_e, "theta_e")
    th_hat = _trace(theta_e_hat, "theta_e_hat")
    _same_shape(th, th_hat, "theta_e/theta_e_hat")
    err = np.pi - np.mod(np.pi - (th - th_hat), 2.0 * np.pi)
    return np.where(err <= -np.pi, err + 2.0 * np.pi, err)


def rms_position_error_deg(theta_e: Any, theta_e_hat: Any) -> Metric:
    """Eq. (11): RMS of the wrapped position error over all given samples, in electrical degrees.

    With samples at a fixed T_s the time integral of eq. (11) is the mean over the samples.
    """
    err = position_error(theta_e, theta_e_hat)
    return _out(RAD2DEG * np.sqrt(np.mean(err**2, axis=0)))


def torque_ripple_pct(T_e: Any, T_floor: float) -> Metric:
    """Eq. (12): TR = (T_max − T_min) / max(|T_avg|, T_floor) × 100 % over all given samples.

    T_e in N·m, at T_s (no down-sampling). T_floor (N·m, > 0, chosen by the caller, e.g. a
    fraction of T_n) keeps the ratio finite near zero load: where |T_avg| >= T_floor this is
    exactly eq. (12); below, the peak-to-peak ripple is stated relative to T_floor instead.
    """
    T = _trace(T_e, "T_e")
    floor = _positive(T_floor, "T_floor")
    pp = np.max(T, axis=0) - np.min(T, axis=0)
    return _out(100.0 * pp / np.maximum(np.abs(np.mean(T, axis=0)), floor))


def carrier_ma_length(T_s: float, f_h: float) -> int:
    """Length M (samples) of the moving average that removes the carrier of f_h (Hz) at T_s (s).

    The smallest M with M·f_h·T_s an integer (M samples span a whole number of carrier periods,
    so the average nulls the carrier and all its harmonics exactly), searched up to
    10 carrier periods. If there is none, the M in 1..10 periods whose span is nearest to a
    whole number of periods, with a RuntimeWarning giving the carrier gain left in the average.
    """
    r = _positive(T_s, "T_s") * _positive(f_h, "f_h")
    if r >= 0.5:
        raise ParameterError(f"f_h * T_s: must be < 0.5 (carrier below Nyquist), got {r}")
    m_max = math.ceil(_MAX_CARRIER_PERIODS / r)
    candidates = np.arange(math.ceil(1.0 / r - _INTEGER_TOL), m_max + 1)
    miss = np.abs(candidates * r - np.round(candidates * r))
    exact = candidates[miss < _INTEGER_TOL]
    if exact.size:
        return int(exact[0])
    m = int(candidates[np.argmin(miss)])
    gain = abs(math.sin(math.pi * m * r) / (m * math.sin(math.pi * r)))
    warnings.warn(
        f"no moving average of <= {m_max} samples spans a whole number of carrier periods "
        f"(f_h * T_s = {r}); using M = {m}, which leaves {100 * gain:.3g} % of the carrier "
        f"in the average",
        RuntimeWarning,
        stacklevel=2,
    )
    return m


def hf_components(x: Any, T_s: float, f_h: float) -> np.ndarray:
    """HF (carrier) part of a signal: x_hf = x − MA_M(x), M = carrier_ma_length(T_s, f_h).

    MA_M is a centred moving average: M taps of 1/M for odd M; for even M, M + 1 taps
    [1/2, 1, …, 1, 1/2] / M (the mean of two neighbouring M-sample averages, so still centred on
    a sample and with the same nulls). Either way 2h + 1 taps, h = M // 2. The result covers
    input samples h … len(x) − h − 1 (where the whole average lies inside the data), so it has
    len(x) − 2h samples along axis 0. Frequency response of x → x_hf at T_s = 100 µs, f_h =
    1.2 kHz (M = 25): 1 at every multiple of 400 Hz (the carrier and its harmonics), between
    0.78 and 1.22 above 400 Hz, 0.5 at 240 Hz, 0.1 at 100 Hz, 0.025 at 50 Hz, 0 at DC.
    """
    a = _trace(x, "x")
    m = carrier_ma_length(T_s, f_h)
    h = m // 2
    if a.shape[0] < 2 * h + 1:
        raise ParameterError(
            f"x: {a.shape[0]} samples are too few for the {2 * h + 1}-tap carrier average "
            f"(T_s = {T_s} s, f_h = {f_h} Hz)"
        )
    ma = np.lib.stride_tricks.sliding_window_view(a, m, axis=0).mean(axis=-1)
    if m % 2 == 0:
        ma = 0.5 * (ma[:-1] + ma[1:])
    return a[h : a.shape[0] - h] - ma


def hf_loss_w(i_d: Any, i_q: Any, R_s: float, T_s: float, f_h: float) -> Metric:
    """Added HF copper loss P = 1.5 R_s mean(i_dh² + i_qh²) in W over the given samples.

    i_d, i_q: true rotor-frame currents (A); i_dh, i_qh = hf_components(·, T_s, f_h), so the mean
    runs over the len − 2h samples where they are defined. R_s in Ω; 1.5 because the Park
    transform is amplitude-invariant. This counts all current content above the moving
    average's pass band (see hf_components: the carrier and its harmonics fully, current-loop
    noise response and fast transients too); at steady state it is dominated by the carrier.
    """
    R = _positive(R_s, "R_s")
    d = _trace(i_d, "i_d")
    q = _trace(i_q, "i_q")
    _same_shape(d, q, "i_d/i_q")
    d_h = hf_components(d, T_s, f_h)
    q_h = hf_components(q, T_s, f_h)
    return _out(1.5 * R * np.mean(d_h**2 + q_h**2, axis=0))


def hf_torque_ripple(T_e: Any, T_s: float, f_h: float) -> Metric:
    """ΔT_hf of eq. (5): peak-to-peak (N·m) of the HF torque component hf_components(T_e).

    The peak-to-peak runs over the len − 2h samples where the HF part is defined (h = M // 2,
    12 at the defaults): to get it for one 1 ms step, pass that step's samples with h samples
    of context on each side.
    """
    T_hf = hf_components(T_e, T_s, f_h)
    return _out(np.max(T_hf, axis=0) - np.min(T_hf, axis=0))


def phase_current_a(i_d: Any, i_q: Any, theta_e: Any) -> np.ndarray:
    """Phase-a current (A) from rotor-frame currents and the true angle (rad), amplitude-invariant
    inverse Park + Clarke: i_a = i_α = i_d cos θ_e − i_q sin θ_e."""
    d = _trace(i_d, "i_d")
    q = _trace(i_q, "i_q")
    th = _trace(theta_e, "theta_e")
    _same_shape(d, q, "i_d/i_q")
    _same_shape(d, th, "i_d/theta_e")
    return d * np.cos(th) - q * np.sin(th)


def thd_window(n_samples: int, T_s: float, f_e: float) -> tuple[int, int]:
    """The largest whole number P of electrical periods (f_e in Hz) that fits in n_samples at
    T_s, and its length L = round(P / (f_e T_s)) samples; P = 0 if not one period fits."""
    f = abs(float(f_e))
    if not math.isfinite(f):
        raise ParameterError(f"f_e: must be finite, got {f_e!r}")
    p = math.floor(n_samples * f * _positive(T_s, "T_s") + _INTEGER_TOL)
    return p, min(n_samples, round(p / (f * T_s))) if p else 0


@dataclass(frozen=True)
class Spectrum:
    """Single-sided amplitude spectrum of the THD window, for Fig. 8.

    freq_hz: bin frequencies (Hz), k / (L T_s), k = 0 … L // 2. amplitude_a: peak amplitude (A)
    per bin (|X_k|·2/L; DC and, for even L, the Nyquist bin |X_k|/L), shape (L//2 + 1,) or
    (L//2 + 1, motors). fundamental_bin = P, the number of electrical periods in the window.
    thd_pct as in `spectrum`.
    """

    freq_hz: np.ndarray
    amplitude_a: np.ndarray
    fundamental_bin: int
    thd_pct: Metric


def spectrum(i_phase: Any, T_s: float, f_e: float) -> Spectrum:
    """FFT of a phase current (A) over its last L samples, L spanning the largest whole number P
    of electrical periods of f_e (Hz) in the data (`thd_window`), and the THD from it:

    THD = sqrt(Σ_{k ∉ {0, P}} |I_k|²) / |I_P| × 100 %, over all bins up to Nyquist except DC
    and the fundamental's (so it includes inter-harmonics, the carrier and noise: THD+N).
    Rectangular window, no other leakage handling: with a whole number of periods the
    fundamental falls on bin P. L is rounded to whole samples, which leaves the fundamental off
    its bin by at most f_e T_s / 2 bins; its leakage then adds at most about
    0.9 f_e T_s × 100 % to the THD (< 0.3 % up to 500 rpm with p = 4 at 10 kHz).
    The speed must be constant over the window for this to mean anything.
    """
    x = _trace(i_phase, "i_phase")
    p, n = thd_window(x.shape[0], T_s, f_e)
    if p < 1:
        raise ParameterError(
            f"i_phase: {x.shape[0]} samples at T_s = {T_s} s do not hold one electrical period "
            f"of f_e = {f_e} Hz"
        )
    amp = np.abs(np.fft.rfft(x[x.shape[0] - n :], axis=0)) * (2.0 / n)
    amp[0] /= 2.0
    if n % 2 == 0:
        amp[-1] /= 2.0
    fund = amp[p]
    if np.any(fund <= 0):
        raise ParameterError("i_phase: the fundamental amplitude is zero, THD is undefined")
    rest = np.sum(amp[1:] ** 2, axis=0) - fund**2
    thd = 100.0 * np.sqrt(np.maximum(rest, 0.0)) / fund
    freq = np.fft.rfftfreq(n, d=T_s)
    return Spectrum(freq_hz=freq, amplitude_a=amp, fundamental_bin=p, thd_pct=_out(thd))


def thd_pct(i_phase: Any, T_s: float, f_e: float) -> Metric:
    """Phase-current THD (%) as defined in `spectrum` (which also returns the spectrum)."""
    return spectrum(i_phase, T_s, f_e).thd_pct


def lock_losses(theta_err: Any, threshold_deg: float = 45.0) -> tuple[Any, Metric]:
    """Lock losses in a wrapped position error (rad): (entries, fraction of time out of lock).

    Out of lock means |θ_err| > threshold_deg (electrical degrees, in (0, 180)). entries counts
    the rising edges of that condition over the given samples, taking the state before the
    first sample as in lock (a window that starts out of lock counts one entry); no hysteresis.
    fraction is the share of samples out of lock. Per motor for 2-D input.
    """
    err = _trace(theta_err, "theta_err")
    if not (0.0 < threshold_deg < 180.0):
        raise ParameterError(f"threshold_deg: must be in (0, 180), got {threshold_deg!r}")
    out = np.abs(err) > math.radians(threshold_deg)
    before = np.zeros((1, *out.shape[1:]), dtype=bool)
    entries = np.sum(out & ~np.concatenate([before, out[:-1]]), axis=0)
    n = int(entries) if entries.ndim == 0 else entries
    return n, _out(np.mean(out, axis=0))


def event_response(
    w_m: Any, w_ref_e: Any, n_p: int, T_s: float, event_s: float, band_rpm: float = 5.0
) -> tuple[float, float | None]:
    """Speed response to a load or speed step at event_s (s): the largest |reference − speed|
    after it (mechanical rpm) and the time (s) from the step until the speed stays within
    band_rpm of the reference to the end of the trace (None if it never does). w_m: true
    mechanical speed (rad/s); w_ref_e: the electrical speed reference (rad/s, the trace's
    w_ref); one motor's 1-D arrays from t = 0."""
    k0 = settle_index(T_s, event_s)
    rpm = 60.0 / (2.0 * math.pi)
    err = np.abs(_trace(w_ref_e, "w_ref")[k0:] / n_p - _trace(w_m, "w_m")[k0:]) * rpm
    if err.size == 0:
        raise ParameterError(f"event_response: no samples after {event_s} s")
    outside = np.flatnonzero(err > band_rpm)
    if outside.size == 0:
        return float(err.max()), 0.0
    last = int(outside[-1])
    return float(err.max()), (None if last == err.size - 1 else (last + 1) * T_s)


def time_to_lock(theta_err: Any, T_s: float, tol_deg: float = 20.0, t0: float = 0.0):
    """Time (s) from t0 until the position error (rad, one motor, 1-D from t = 0) stays within
    ±tol_deg electrical degrees to the end of the trace; None if it never does."""
    k0 = settle_index(T_s, t0)
    err = np.abs(_trace(theta_err, "theta_err")[k0:])
    if err.size == 0:
        raise ParameterError(f"time_to_lock: no samples after {t0} s")
    outside = np.flatnonzero(err > math.radians(tol_deg))
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    return None if last == err.size - 1 else (last + 1) * T_s


def wrong_way_deg(theta_e: Any, direction: float = 1.0) -> float:
    """The largest rotation against ``direction`` (+1 forward, −1 backward) from the first
    sample, electrical degrees (0 if the rotor never turned the wrong way); theta_e the true
    angle (rad, one motor, wrapped, sampled fast enough to unwrap: < π per sample)."""
    th = np.unwrap(_trace(theta_e, "theta_e"))
    return float(max(0.0, -np.min(np.sign(direction) * (th - th[0]))) * 180.0 / math.pi)


def band_rms_deg(theta_err: Any, w_e: Any, edges_rad_s) -> list[tuple[float, int]]:
    """RMS position error (electrical degrees) in bands of |w_e| (rad/s): for band j the
    samples with edges[j] <= |w_e| < edges[j+1]; (RMS or NaN when empty, sample count) per
    band. theta_err (rad) and w_e of one or more motors, same shape."""
    err = _trace(theta_err, "theta_err")
    w = np.abs(_trace(w_e, "w_e"))
    _same_shape(err, w, "theta_err, w_e")
    out = []
    for lo, hi in itertools.pairwise(edges_rad_s):
        sel = (w >= lo) & (w < hi)
        n = int(np.count_nonzero(sel))
        rms = float(np.degrees(np.sqrt(np.mean(err[sel] ** 2)))) if n else float("nan")
        out.append((rms, n))
    return out


def vh_stats(V_h: Any) -> tuple[Metric, Metric, Metric]:
    """Mean, minimum and maximum of the carrier amplitude V_h (V) over the given samples."""
    v = _trace(V_h, "V_h")
    return _out(np.mean(v, axis=0)), _out(np.min(v, axis=0)), _out(np.max(v, axis=0))


def summarize(
    trace: dict[str, Any],
    pars: SimPars,
    settle_s: float,
    *,
    ripple_floor_frac: float = 0.1,
    lock_threshold_deg: float = 45.0,
    thd_max_speed_spread: float = 0.1,
) -> dict[str, Any]:
    """Every metric of one motor's run over the window from settle_s (s) to the end.

    trace: 1-D arrays at pars.timing.T_s with keys theta_e, theta_e_hat (rad), T_e (N·m),
    i_d, i_q (true rotor frame, A), w_e (rad/s), V_h (V); 't' (s), if present, is checked
    against T_s. R_s, T_n, n_p, f_h are taken from pars (pass the plant's pars, e.g. with the
    +15 % R_s, so the loss uses the resistance that dissipates it).

    Keys: rms_pos_err_deg (eq. 11), mean_pos_err_deg, max_abs_pos_err_deg; torque_ripple_pct
    (eq. 12 with T_floor = ripple_floor_frac·T_n), torque_mean_nm, torque_ripple_floor_nm;
    hf_torque_pp_nm (hf_torque_ripple over the window); hf_loss_w; thd_pct of the phase-a current
    from true currents and angle at f_e = |mean(w_e)| / 2π (None if not one electrical period
    fits, or the speed is not steady: (max − min) / |mean| of w_e over the window above
    thd_max_speed_spread), thd_f_e_hz, thd_periods; lock_losses, lock_lost_fraction
    (|θ_err| > lock_threshold_deg); vh_mean, vh_min, vh_max (V); speed_mean_rpm (mechanical);
    window_s, settle_s, n_samples. All values are plain Python numbers (JSON-able).
    """
    T_s, f_h = pars.timing.T_s, pars.timing.f_h
    m = pars.motor
    keys = ("theta_e", "theta_e_hat", "T_e", "i_d", "i_q", "w_e", "V_h")
    missing = [k for k in keys if k not in trace]
    if missing:
        raise ParameterError(f"trace: missing key(s) {missing}; summarize needs {list(keys)}")
    w = {k: settled(trace[k], T_s, settle_s, name=k) for k in keys}
    n = w["theta_e"].shape[0]
    for k, a in w.items():
        if a.shape != (n,):
            raise ParameterError(
                f"trace[{k!r}]: summarize takes one motor's 1-D trace of the same length as "
                f"theta_e, got shape {np.shape(trace[k])}"
            )
    if "t" in trace:
        t = _trace(trace["t"], "t")
        if t.shape[0] > 1 and not np.allclose(np.diff(t), T_s, rtol=1e-6, atol=0.0):
            raise ParameterError(f"trace['t']: sample spacing is not pars.timing.T_s = {T_s} s")

    err = position_error(w["theta_e"], w["theta_e_hat"])
    floor = ripple_floor_frac * m.T_n
    entries, lost = lock_losses(err, lock_threshold_deg)
    vh_mean, vh_min, vh_max = vh_stats(w["V_h"])

    we = w["w_e"]
    f_e = abs(float(np.mean(we))) / (2.0 * math.pi)
    periods, _ = thd_window(n, T_s, f_e)
    steady = np.ptp(we) <= thd_max_speed_spread * abs(float(np.mean(we)))
    thd = None
    if periods >= 1 and steady:
        thd = thd_pct(phase_current_a(w["i_d"], w["i_q"], w["theta_e"]), T_s, f_e)

    return {
        "rms_pos_err_deg": rms_position_error_deg(w["theta_e"], w["theta_e_hat"]),
        "mean_pos_err_deg": RAD2DEG * float(np.mean(err)),
        "max_abs_pos_err_deg": RAD2DEG * float(np.max(np.abs(err))),
        "torque_ripple_pct": torque_ripple_pct(w["T_e"], floor),
        "torque_mean_nm": float(np.mean(w["T_e"])),
        "torque_ripple_floor_nm": floor,
        "hf_torque_pp_nm": hf_torque_ripple(w["T_e"], T_s, f_h),
        "hf_loss_w": hf_loss_w(w["i_d"], w["i_q"], m.R_s, T_s, f_h),
        "thd_pct": thd,
        "thd_f_e_hz": f_e,
        "thd_periods": periods,
        "lock_losses": entries,
        "lock_lost_fraction": lost,
        "vh_mean": vh_mean,
        "vh_min": vh_min,
        "vh_max": vh_max,
        "speed_mean_rpm": float(np.mean(we)) / m.n_p * 60.0 / (2.0 * math.pi),
        "window_s": n * T_s,
        "settle_s": float(settle_s),
        "n_samples": n,
    }
