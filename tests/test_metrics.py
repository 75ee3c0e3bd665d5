"""Metrics against analytic values of synthetic signals and independent computations."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

from pirlhfi.sim import metrics
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars

T_S = 100e-6
F_H = 1200.0
PARS = SimPars()


def _t(n: int) -> np.ndarray:
    return np.arange(n) * T_S


# --- windows and input checks -------------------------------------------------------------


def test_settle_index_counts_whole_samples():
    assert metrics.settle_index(T_S, 0.0) == 0
    assert metrics.settle_index(T_S, 0.1) == 1000  # 0.1 / 1e-4 is 999.999... in floating point
    assert metrics.settle_index(T_S, 0.10005) == 1001
    x = np.arange(2000.0)
    assert metrics.settled(x, T_S, 0.1)[0] == 1000.0


@pytest.mark.parametrize(
    "call",
    [
        lambda x: metrics.settled(x, T_S, 0.0),
        lambda x: metrics.rms_position_error_deg(x, x),
        lambda x: metrics.torque_ripple_pct(x, 1.0),
        lambda x: metrics.hf_components(x, T_S, F_H),
        lambda x: metrics.hf_loss_w(x, x, 0.4, T_S, F_H),
        lambda x: metrics.thd_pct(x, T_S, 50.0),
        lambda x: metrics.lock_losses(x),
        lambda x: metrics.vh_stats(x),
    ],
)
def test_nan_and_empty_inputs_raise_a_clear_error(call):
    x = np.ones(3000)
    x[1234] = np.nan
    with pytest.raises(ParameterError, match=r"non-finite.*1234"):
        call(x)
    with pytest.raises(ValueError, match="empty"):
        call(np.zeros(0))


def test_settling_longer_than_the_trace_is_an_empty_window():
    with pytest.raises(ValueError, match="empty window"):
        metrics.settled(np.zeros(100), T_S, 0.01)


def test_wrong_dimensions_and_shapes_raise():
    with pytest.raises(ParameterError, match=r"1-D .* or 2-D"):
        metrics.vh_stats(np.zeros((2, 2, 2)))
    with pytest.raises(ParameterError, match="shapes differ"):
        metrics.position_error(np.zeros(10), np.zeros(11))
    with pytest.raises(ParameterError, match="T_floor"):
        metrics.torque_ripple_pct(np.ones(10), 0.0)
    with pytest.raises(ParameterError, match="threshold_deg"):
        metrics.lock_losses(np.zeros(10), threshold_deg=180.0)


# --- position error --------------------------------------------------------------------------


def test_position_error_wraps_to_half_open_interval_like_complex_angle():
    rng = np.random.default_rng(1)
    th = rng.uniform(-50, 50, 10_000)
    th_hat = rng.uniform(-50, 50, 10_000)
    err = metrics.position_error(th, th_hat)
    assert np.all(err > -np.pi) and np.all(err <= np.pi)
    np.testing.assert_allclose(err, np.angle(np.exp(1j * (th - th_hat))), atol=1e-9)
    # ±π map to +π, never to -π; just above π, np.mod rounds to 2π and would give -π
    edges = np.array([np.pi, -np.pi, 3 * np.pi, np.nextafter(np.pi, 4.0)])
    wrapped = metrics.position_error(edges, np.zeros(4))
    assert np.all(wrapped > -np.pi)
    np.testing.assert_allclose(wrapped, np.pi)


def test_rms_position_error_of_offset_plus_sine_over_whole_periods():
    n = 10_000
    t = _t(n)
    th = 2 * np.pi * 20.0 * t + 7 * 2 * np.pi  # unwrapped angle, whole turns added
    bias, amp = np.radians(3.0), np.radians(4.0)
    th_hat = th - bias - amp * np.sin(2 * np.pi * 50.0 * t)  # 50 Hz: 200 samples per period
    expect = math.sqrt(3.0**2 + 4.0**2 / 2)
    assert metrics.rms_position_error_deg(th, th_hat) == pytest.approx(expect, rel=1e-9)
    per_motor = metrics.rms_position_error_deg(np.stack([th, th], 1), np.stack([th_hat, th], 1))
    np.testing.assert_allclose(per_motor, [expect, 0.0], atol=1e-9)


# --- torque ripple ---------------------------------------------------------------------------


def test_torque_ripple_is_eq12_and_uses_the_floor_near_zero_load():
    t = _t(4000)
    wave = 0.2 * np.sin(2 * np.pi * 250.0 * t)  # 40 samples per period: peaks are sampled
    assert metrics.torque_ripple_pct(5.0 + wave, 1.0) == pytest.approx(0.4 / 5.0 * 100, rel=1e-9)
    assert metrics.torque_ripple_pct(-5.0 + wave, 1.0) == pytest.approx(8.0, rel=1e-9)
    assert metrics.torque_ripple_pct(wave, 1.0) == pytest.approx(0.4 / 1.0 * 100, rel=1e-9)
    both = metrics.torque_ripple_pct(np.stack([5.0 + wave, 0.5 + wave], 1), 1.0)
    np.testing.assert_allclose(both, [8.0, 40.0], rtol=1e-9)


# --- carrier separation ----------------------------------------------------------------------


@pytest.mark.parametrize("f_h", [1200.0, 1000.0, 2000.0, 625.0, 1500.0])
def test_carrier_ma_length_is_the_smallest_whole_period_span(f_h):
    frac = Fraction(f_h * T_S).limit_denominator(10_000)  # M r integer <=> denominator | M
    assert metrics.carrier_ma_length(T_S, f_h) == frac.denominator


def test_carrier_ma_length_falls_back_with_a_warning():
    with pytest.warns(RuntimeWarning, match="leaves"):
        m = metrics.carrier_ma_length(T_S, 1234.5678)
    r = 1234.5678 * T_S
    assert 1 / r <= m <= math.ceil(10 / r)
    assert abs(m * r - round(m * r)) < 0.1
    with pytest.raises(ParameterError, match="Nyquist"):
        metrics.carrier_ma_length(T_S, 5000.0)


@pytest.mark.parametrize("f_h", [1200.0, 1000.0])  # odd M = 25, even M = 10
def test_hf_components_returns_carrier_and_harmonics_exactly_on_a_linear_trend(f_h):
    n = 3000
    t = _t(n)
    w = 2 * np.pi * f_h
    carrier = 0.44 * np.sin(w * t + 0.3) + 0.05 * np.cos(3 * w * t) + 0.02 * np.sin(2 * w * t)
    x = 12.0 + 800.0 * t + carrier  # DC and a ramp pass through a symmetric average
    h = metrics.carrier_ma_length(T_S, f_h) // 2
    hf = metrics.hf_components(x, T_S, f_h)
    assert hf.shape == (n - 2 * h,)
    np.testing.assert_allclose(hf, carrier[h : n - h], atol=1e-10)
    hf2 = metrics.hf_components(np.stack([x, carrier], 1), T_S, f_h)
    np.testing.assert_allclose(hf2[:, 0], hf2[:, 1], atol=1e-10)


def test_hf_components_low_frequency_gain_matches_the_moving_average_response():
    n, f = 20_000, 100.0  # 100 Hz: 100 samples per period
    x = np.sin(2 * np.pi * f * _t(n))
    m = 25
    h_ma = math.sin(math.pi * f * m * T_S) / (m * math.sin(math.pi * f * T_S))
    hf = metrics.hf_components(x, T_S, F_H)
    assert np.max(np.abs(hf)) == pytest.approx(abs(1 - h_ma), rel=1e-3)


def test_even_length_average_matches_an_independent_convolution():
    rng = np.random.default_rng(2)
    x = rng.normal(size=500)
    m = 10  # f_h = 1 kHz
    taps = np.r_[0.5, np.ones(m - 1), 0.5] / m
    expect = x[m // 2 : -(m // 2)] - np.convolve(x, taps, mode="valid")
    np.testing.assert_allclose(metrics.hf_components(x, T_S, 1000.0), expect, atol=1e-12)
    with pytest.raises(ParameterError, match="too few"):
        metrics.hf_components(x[:10], T_S, 1000.0)


# --- HF loss and HF torque ripple ------------------------------------------------------------


def test_hf_loss_of_a_pure_carrier_is_its_copper_loss():
    n = 3000  # 0.3 s
    t = _t(n)
    amp, R_s = 0.44, 0.4
    i_d = amp * np.sin(2 * np.pi * F_H * t + 0.7)
    i_q = np.full(n, 27.8)
    expect = 1.5 * R_s * amp**2 / 2
    assert metrics.hf_loss_w(i_d, i_q, R_s, T_S, F_H) == pytest.approx(expect, rel=0.01)
    # carrier on both axes plus its third harmonic: the powers add
    i_q2 = 27.8 + 0.1 * np.cos(2 * np.pi * F_H * t) + 0.05 * np.sin(6 * np.pi * F_H * t)
    expect2 = 1.5 * R_s * (amp**2 + 0.1**2 + 0.05**2) / 2
    assert metrics.hf_loss_w(i_d, i_q2, R_s, T_S, F_H) == pytest.approx(expect2, rel=0.01)


def test_hf_torque_ripple_is_peak_to_peak_of_the_sampled_carrier():
    n, amp, phi = 2000, 0.05, 0.4
    t = _t(n)
    T_e = 5.0 - 3.0 * t + amp * np.sin(2 * np.pi * F_H * t + phi)
    # 25 samples hold 3 carrier periods, so the sampled phases are the 25 points k/25 of a turn
    phases = np.sin(2 * np.pi * np.arange(25) / 25 + phi)
    expect = amp * (phases.max() - phases.min())
    assert metrics.hf_torque_ripple(T_e, T_S, F_H) == pytest.approx(expect, rel=1e-9)


# --- phase current, spectrum and THD ---------------------------------------------------------


def test_phase_current_a_is_the_real_part_of_the_rotated_dq_vector():
    rng = np.random.default_rng(3)
    d, q, th = rng.normal(size=(3, 100))
    expect = np.real((d + 1j * q) * np.exp(1j * th))
    np.testing.assert_allclose(metrics.phase_current_a(d, q, th), expect, atol=1e-12)


def test_thd_of_known_harmonics_and_carrier():
    f_e = 100 / 60 * 4  # 100 rpm, p = 4: 1500 samples per electrical period
    n = 3 * 1500 + 700  # three whole periods and a remainder that must be skipped
    t = _t(n)
    amps = {1: 20.0, 5: 0.6, 7: 0.4}
    x = sum(a * np.sin(2 * np.pi * k * f_e * t + 0.1 * k) for k, a in amps.items())
    x = x + 0.44 * np.sin(2 * np.pi * F_H * t) + 1.5  # carrier and a DC offset
    expect = 100 * math.sqrt(0.6**2 + 0.4**2 + 0.44**2) / 20.0
    spec = metrics.spectrum(x, T_S, f_e)
    assert spec.fundamental_bin == 3
    assert spec.freq_hz[3] == pytest.approx(f_e, rel=1e-9)
    assert spec.amplitude_a[3] == pytest.approx(20.0, rel=1e-9)
    assert spec.amplitude_a[0] == pytest.approx(1.5, rel=1e-9)
    assert spec.amplitude_a[15] == pytest.approx(0.6, rel=1e-9)
    assert spec.thd_pct == pytest.approx(expect, rel=1e-6)
    assert metrics.thd_pct(x, T_S, f_e) == pytest.approx(expect, rel=1e-6)
    both = metrics.thd_pct(np.stack([x, 20.0 * np.sin(2 * np.pi * f_e * t)], 1), T_S, f_e)
    np.testing.assert_allclose(both, [expect, 0.0], atol=1e-6)


def test_thd_leakage_of_a_pure_sine_stays_within_the_stated_bound():
    f_e = 7.0  # 1428.57 samples per period: the window is rounded to whole samples
    x = np.sin(2 * np.pi * f_e * _t(6000) + 0.2)
    assert metrics.thd_pct(x, T_S, f_e) <= 0.9 * f_e * T_S * 100
    with pytest.raises(ParameterError, match="one electrical period"):
        metrics.thd_pct(x[:1000], T_S, f_e)


# --- lock losses, V_h ------------------------------------------------------------------------


def _edges_by_loop(err_deg, thr):
    count, prev = 0, False
    for e in err_deg:
        out = abs(e) > thr
        count += out and not prev
        prev = out
    return count


def test_lock_losses_counts_entries_and_time_out_of_lock():
    rng = np.random.default_rng(4)
    err_deg = rng.normal(0, 30, 5000)
    expect_n = _edges_by_loop(err_deg, 45.0)
    expect_frac = np.mean(np.abs(err_deg) > 45.0)
    n, frac = metrics.lock_losses(np.radians(err_deg))
    assert (n, frac) == (expect_n, pytest.approx(expect_frac))
    starts_out = np.radians(np.r_[170.0, 170.0, 0.0, -60.0, 0.0])
    assert metrics.lock_losses(starts_out) == (2, pytest.approx(0.6))
    n2, frac2 = metrics.lock_losses(np.radians(np.stack([err_deg, np.zeros(5000)], 1)))
    assert list(n2) == [expect_n, 0] and frac2[1] == 0.0


def test_vh_stats():
    v = np.r_[np.full(10, 2.0), np.linspace(0.5, 4.0, 11)]
    assert metrics.vh_stats(v) == (pytest.approx(sum(v) / len(v)), 0.5, 4.0)


# --- summarize -------------------------------------------------------------------------------


def _synthetic_trace(n=6000, err_amp_deg=2.0):
    """100 rpm, 0.5 T_n, a 0.44 A d-axis carrier, a sinusoidal angle error."""
    t = _t(n)
    w_e = 2 * np.pi * 100 / 60 * 4
    theta = w_e * t
    carrier = 0.44 * np.sin(2 * np.pi * F_H * t)
    return {
        "t": t,
        "theta_e": theta,
        "theta_e_hat": theta - np.radians(err_amp_deg) * np.sin(2 * np.pi * 50 * t),
        "T_e": 5.0 + 0.02 * carrier,
        "i_d": carrier,
        "i_q": np.full(n, 27.8),
        "w_e": np.full(n, w_e),
        "V_h": np.full(n, 2.0),
    }


def test_summarize_matches_analytic_values_and_is_json():
    s = metrics.summarize(_synthetic_trace(), PARS, settle_s=0.1)
    json.dumps(s, allow_nan=False)
    assert s["n_samples"] == 5000 and s["window_s"] == pytest.approx(0.5)
    assert s["rms_pos_err_deg"] == pytest.approx(2.0 / math.sqrt(2), rel=1e-6)
    assert s["max_abs_pos_err_deg"] == pytest.approx(2.0, rel=1e-6)
    assert s["hf_loss_w"] == pytest.approx(1.5 * 0.4 * 0.44**2 / 2, rel=0.01)
    assert s["torque_mean_nm"] == pytest.approx(5.0, rel=1e-4)
    assert 0 < s["torque_ripple_pct"] <= 100 * 2 * 0.02 * 0.44 / 5.0
    assert s["thd_periods"] == 3
    # phase current: a 27.8 A fundamental; the d carrier splits into two sidebands f_h ± f_e
    # of 0.22 A each, whose root-sum-square is 0.44 / sqrt(2)
    assert s["thd_pct"] == pytest.approx(100 * 0.44 / math.sqrt(2) / 27.8, rel=1e-3)
    assert (s["lock_losses"], s["lock_lost_fraction"]) == (0, 0.0)
    assert (s["vh_mean"], s["vh_min"], s["vh_max"]) == (2.0, 2.0, 2.0)
    assert s["speed_mean_rpm"] == pytest.approx(100.0)


def test_summarize_skips_thd_at_standstill_or_unsteady_speed():
    tr = _synthetic_trace()
    tr["w_e"] = np.zeros(6000)
    assert metrics.summarize(tr, PARS, settle_s=0.0)["thd_pct"] is None
    tr["w_e"] = np.linspace(10.0, 60.0, 6000)
    assert metrics.summarize(tr, PARS, settle_s=0.0)["thd_pct"] is None


def test_summarize_rejects_bad_traces():
    tr = _synthetic_trace()
    with pytest.raises(ParameterError, match=r"missing key.*V_h"):
        metrics.summarize({k: v for k, v in tr.items() if k != "V_h"}, PARS, 0.0)
    with pytest.raises(ParameterError, match="sample spacing"):
        metrics.summarize(tr | {"t": 2 * tr["t"]}, PARS, 0.0)
    with pytest.raises(ParameterError, match="one motor"):
        metrics.summarize(tr | {"V_h": np.ones((6000, 2))}, PARS, 0.0)
    with pytest.raises(ParameterError, match=r"T_e: .*non-finite"):
        metrics.summarize(tr | {"T_e": np.where(tr["t"] > 0.2, np.inf, 5.0)}, PARS, 0.0)
    with pytest.raises(ValueError, match="empty window"):
        metrics.summarize(tr, PARS, settle_s=1.0)


def test_event_response_by_hand():
    """A speed that dips 30 rpm below a 100 rpm reference after a step at 0.1 s and is back
    within 5 rpm from 0.15 s on: deviation 30 rpm, recovery 50 ms; never back: None."""
    T_s, n_p = 1e-4, 4
    t = np.arange(3000) * T_s
    rpm = np.full(t.shape, 100.0)
    dip = (t >= 0.1) & (t < 0.15)
    rpm[dip] = 100.0 - 30.0 * np.sin(np.pi * (t[dip] - 0.1) / 0.05) - 6.0
    w_m = rpm * 2 * np.pi / 60
    w_ref = np.full(t.shape, 100.0 * 2 * np.pi / 60 * n_p)
    dev, rec = metrics.event_response(w_m, w_ref, n_p, T_s, 0.1)
    assert dev == pytest.approx(36.0, rel=1e-3)
    assert rec == pytest.approx(0.05, abs=2 * T_s)
    w_m[-1] = 0.0
    assert metrics.event_response(w_m, w_ref, n_p, T_s, 0.1)[1] is None
