"""Inverter: hexagon limit, SVPWM round trip and clipping, dead-time sign and size."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pirlhfi.sim.inverter import dead_time_duty, duties_to_alphabeta, svpwm_duties

V_DC = 48.0


def line_voltages(v_alpha, v_beta):
    """Line-to-line voltages from αβ (amplitude-invariant inverse Clarke), independent of the
    inverter module."""
    v_a = v_alpha
    v_b = -0.5 * v_alpha + 0.5 * math.sqrt(3) * v_beta
    v_c = -0.5 * v_alpha - 0.5 * math.sqrt(3) * v_beta
    return v_a - v_b, v_b - v_c, v_c - v_a


def test_clamped_duties_never_leave_the_hexagon():
    """Any duties (also far outside [0, 1]), after the clamp: every line voltage |v_xy| <= V_dc,
    which is the hexagon; the corners are reached."""
    rng = np.random.default_rng(0)
    d = rng.uniform(-0.5, 1.5, (5000, 3))
    worst = 0.0
    for da, db, dc in d:
        ea, eb, ec = (dead_time_duty(x, 0.0, 0.0, 1.0) for x in (da, db, dc))
        v = duties_to_alphabeta(ea, eb, ec, V_DC)
        worst = max(worst, *(abs(x) for x in line_voltages(*v)))
    assert worst <= V_DC * (1 + 1e-12)
    assert worst > 0.999 * V_DC
    # dead time included: still inside
    for da, db, dc in d[:500]:
        ea, eb, ec = (
            dead_time_duty(x, i, 0.05, 0.5) for x, i in zip((da, db, dc), (3, -1, -2), strict=True)
        )
        v = duties_to_alphabeta(ea, eb, ec, V_DC)
        assert max(abs(x) for x in line_voltages(*v)) <= V_DC * (1 + 1e-12)


def test_svpwm_round_trip_inside_hexagon():
    """Inside the hexagon SVPWM reproduces the voltage exactly, duties in [0, 1], and the
    min-max injection centres the duties (max + min = 1)."""
    rng = np.random.default_rng(1)
    r = rng.uniform(0, V_DC / math.sqrt(3), 2000)
    ang = rng.uniform(0, 2 * math.pi, 2000)
    va, vb = r * np.cos(ang), r * np.sin(ang)
    d = svpwm_duties(va, vb, V_DC)
    assert d.shape == (2000, 3)
    assert np.all((d >= 0) & (d <= 1))
    assert np.allclose(d.max(axis=1) + d.min(axis=1), 1.0)
    back = np.array([duties_to_alphabeta(*row, V_DC) for row in d])
    assert np.allclose(back[:, 0], va, atol=1e-12)
    assert np.allclose(back[:, 1], vb, atol=1e-12)


def test_svpwm_outside_hexagon_keeps_angle_on_the_boundary():
    rng = np.random.default_rng(2)
    ang = rng.uniform(0, 2 * math.pi, 500)
    va, vb = 40.0 * np.cos(ang), 40.0 * np.sin(ang)  # beyond the 32 V corner radius
    d = svpwm_duties(va, vb, V_DC)
    back = np.array([duties_to_alphabeta(*row, V_DC) for row in d])
    got = np.arctan2(back[:, 1], back[:, 0])
    assert np.allclose(np.angle(np.exp(1j * (got - ang))), 0.0, atol=1e-12)
    spans = np.array([max(abs(x) for x in line_voltages(*v)) for v in back])
    assert np.allclose(spans, V_DC)


@pytest.mark.parametrize(
    ("i", "expected"),
    [(5.0, -1.0), (0.5, -1.0), (0.25, -0.5), (0.0, 0.0), (-0.1, 0.2), (-0.5, 1.0), (-30.0, 1.0)],
)
def test_dead_time_sign_and_size(i, expected):
    """Δd = −(t_dead / T_s) clip(i / i_dead, −1, 1): positive current loses voltage."""
    r, i_dead = 0.005, 0.5
    assert dead_time_duty(0.5, i, r, i_dead) - 0.5 == pytest.approx(expected * r, abs=1e-15)


def test_dead_time_not_at_the_rails():
    """A leg held at a rail does not switch: no dead-time error beyond the clamp."""
    assert dead_time_duty(1.0, -5.0, 0.005, 0.5) == 1.0
    assert dead_time_duty(0.0, 5.0, 0.005, 0.5) == 0.0
    assert dead_time_duty(1.2, 5.0, 0.005, 0.5) == pytest.approx(0.995)
