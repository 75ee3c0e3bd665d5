"""What the carrier costs (sim/hf.py): the carrier-attributable split, copper and iron loss, the
carrier torque ripple, against hand computations and the steel's loss table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pirlhfi.sim import hf
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.metrics import carrier_ma_length
from pirlhfi.sim.params import IronLossPars, MotorPars

T_S, F_H = 100e-6, 1200.0
M = carrier_ma_length(T_S, F_H)
INC = 2 * math.pi * round(F_H * T_S * 2**32) / 2**32  # the controller's phase step, rad


def _phase(n: int, n_motors: int = 1) -> np.ndarray:
    return np.repeat((np.arange(n) * INC)[:, None], n_motors, axis=1)


def _carrier(n: int, amp: float, phase: float = 0.3) -> np.ndarray:
    t = np.arange(n) * T_S
    w = 2 * math.pi * F_H
    return amp * np.sin(w * t + phase) + 0.2 * amp * np.cos(3 * w * t)


def test_pattern_spans_whole_carrier_periods():
    assert M == 25 and abs(M * F_H * T_S - round(M * F_H * T_S)) < 1e-12


def test_carrier_hf_returns_the_carrier_and_drops_an_affine_trend():
    n = M + 10
    c = _carrier(n, 0.44)
    trend = 5.0 + 3e3 * np.arange(n) * T_S  # a 3 A/ms ramp
    x = np.stack([c + trend, c, trend], axis=1)
    out = hf.carrier_hf(x, M)
    np.testing.assert_allclose(out[:, 0], c[M:], atol=1e-9)
    np.testing.assert_allclose(out[:, 1], c[M:], atol=1e-12)
    np.testing.assert_allclose(out[:, 2], 0.0, atol=1e-9)


def test_carrier_hf_rejects_short_input():
    with pytest.raises(ParameterError, match="history"):
        hf.carrier_hf(np.zeros((M, 2)), M)
    with pytest.raises(ParameterError, match="NaN"):
        hf.carrier_hf(np.full((M + 3, 1), np.nan), M)


def test_harmonics_recover_a_carrier_of_any_phase_on_whole_windows():
    """x = Σ a_h cos(hφ + δ_h): c_h = a_h e^{jδ_h} (to the phase accumulator's 1e-6 Hz
    frequency error), on every window of 100 ticks."""
    n = 400
    ph = _phase(n, 2)
    amps, delays = (0.44, 0.05, 0.02), (0.3, -1.1, 2.0)
    x = sum(a * np.cos(h * ph + d) for h, (a, d) in enumerate(zip(amps, delays, strict=True), 1))
    ends = np.array([100, 200, 310, 400])
    c = hf.harmonics(x, ph, 3, 100, ends)
    for h in range(3):
        np.testing.assert_allclose(c[h], amps[h] * np.exp(1j * delays[h]), atol=1e-6)
    with pytest.raises(ParameterError, match="exceed"):
        hf.harmonics(x, ph, 3, 100, [50])


def test_noise_alone_is_not_attributed_to_the_carrier():
    """White noise of unit power: over 400 carrier patterns, the carrier part holds ≈ 2H/L of
    it, against about half of it (0.5) passed by the causal HF filter (mode "all" counts it)."""
    rng = np.random.default_rng(3)
    L = 400 * M
    noise = rng.standard_normal((L + M, 4))
    x_hf = hf.carrier_hf(noise, M)
    ph = _phase(L, 4)
    power = hf.mean_square(hf.harmonics(x_hf, ph, 3, L, [L]))[0]
    assert np.all(power < 10 * 6 / L)  # expectation 6 / L = 6e-4
    assert np.mean(x_hf**2) > 0.4


def test_a_pure_carrier_costs_its_analytic_copper_and_iron_loss():
    """i_d = A sin(φ + δ), i_q = 0.1 A sin(φ): copper 1.5 R (A² + 0.1²)/2; iron by hand from
    the Bertotti sum at f_h with B = B_at_psi_f ψ_h / ψ_f, ψ_h = sqrt((L_d A)² + (L_q 0.1)²)."""
    n, A, R = 200 + M, 0.44, 0.4
    motor = MotorPars()
    ph = _phase(n)
    i_d, i_q = A * np.sin(ph + 0.7), 0.1 * np.sin(ph)
    x = {k: hf.carrier_hf(v, M) for k, v in (("d", i_d), ("q", i_q))}
    c_d, c_q = (hf.harmonics(x[k], ph[M:], 3, 200, [200]) for k in ("d", "q"))
    assert hf.copper_loss(c_d, c_q, R)[0, 0] == pytest.approx(1.5 * R * (A**2 + 0.01) / 2, 1e-5)
    fe = motor.iron
    B = fe.B_at_psi_f * math.hypot(motor.L_d * A, motor.L_q * 0.1) / motor.psi_f
    f = F_H
    by_hand = fe.mass * (
        fe.k_h * f * B**fe.alpha + fe.k_e * (f * B) ** 2 + fe.k_ex * (f * B) ** 1.5
    )
    assert hf.iron_loss(c_d, c_q, motor, F_H)[0, 0] == pytest.approx(by_hand, rel=1e-4)
    no_iron = MotorPars(iron=None)
    assert hf.iron_loss(c_d, c_q, no_iron, F_H)[0, 0] == 0.0


@pytest.mark.parametrize(
    ("f", "B", "table"),
    [  # M400-50A loss table of pyleecan (W/kg), as quoted in shared/references
        (50.0, 1.0, 1.49),
        (400.0, 0.1, 0.48),
        (400.0, 1.0, 35.9),
        (1000.0, 0.1, 2.12),
        (1000.0, 0.2, 7.49),
        (1000.0, 1.0, 173.0),
        (2500.0, 0.1, 8.34),
    ],
)
def test_iron_loss_fit_is_within_its_stated_error_of_the_steel_table(f, B, table):
    """IronLossPars documents a ≤ 25 % fit to the M400-50A table for B ≤ 1 T, 50 Hz-2.5 kHz."""
    got = float(hf.iron_loss_density(f, B, IronLossPars()))
    assert abs(got / table - 1) <= 0.25


def test_carrier_torque_ripple_is_the_peak_to_peak_of_the_pattern():
    ph = _phase(M + 100)
    T = 5.0 + 0.05 * np.cos(ph[:, :1] + 0.2) + 0.01 * np.cos(2 * ph[:, :1] - 1.0)
    c = hf.harmonics(hf.carrier_hf(T, M), ph[M:], 3, 100, [100])
    tail = ph[M + 100 - M :][None]  # (1, M, 1): the window's last carrier pattern
    wave = T[-M:, 0] - 5.0
    assert hf.torque_pp(c, tail)[0, 0] == pytest.approx(np.ptp(wave), rel=1e-5)
