"""The plant against independent computations: scipy solve_ivp of the coupled dq + mechanical
equations under the same held stationary-frame voltages, HF-current analytics, steady state,
energy balance, delay, determinism and bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pirlhfi.sim import machine, presets
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.inverter import svpwm_duties
from pirlhfi.sim.params import DSaturationPars, SaturationPars, SimPars
from pirlhfi.sim.plant import COS_E, SIN_E, Plant

RPM = 2.0 * math.pi / 60.0


def quiet(pars: SimPars, **inverter) -> SimPars:
    """No sensor noise; inverter fields overridden."""
    return replace(
        pars,
        sensors=replace(pars.sensors, sigma_i=0.0, sigma_w=0.0),
        inverter=replace(pars.inverter, **inverter),
    )


def ode_linear(pars: SimPars, v_alpha: float, v_beta: float, T_L: float):
    """The machine equations of DESIGN.md written out afresh, with the stationary-frame voltage
    turned into the rotor frame by the exact angle at every instant."""
    m = pars.motor

    def f(_t, x):
        i_d, i_q, w_m, th_m = x
        th_e = m.n_p * th_m
        v_d = v_alpha * math.cos(th_e) + v_beta * math.sin(th_e)
        v_q = -v_alpha * math.sin(th_e) + v_beta * math.cos(th_e)
        w_e = m.n_p * w_m
        did = (v_d - m.R_s * i_d + w_e * m.L_q * i_q) / m.L_d
        diq = (v_q - m.R_s * i_q - w_e * (m.L_d * i_d + m.psi_f)) / m.L_q
        T_e = 1.5 * m.n_p * (m.psi_f * i_q + (m.L_d - m.L_q) * i_d * i_q)
        return [did, diq, (T_e - T_L - m.B * w_m) / m.J, w_m]

    return f


def ode_flux_map(pars: SimPars, v_alpha: float, v_beta: float, T_L: float):
    """Saturated machine from the flux map alone (machine.flux), with the incremental
    inductances by central differences: independent of machine.inductance_sat."""
    m = pars.motor

    def f(_t, x):
        i_d, i_q, w_m, th_m = x
        th_e = m.n_p * th_m
        v_d = v_alpha * math.cos(th_e) + v_beta * math.sin(th_e)
        v_q = -v_alpha * math.sin(th_e) + v_beta * math.cos(th_e)
        psi_d, psi_q = (float(a) for a in machine.flux(pars, i_d, i_q))
        e = 1e-4
        pd_p, pq_p = machine.flux(pars, i_d + e, i_q)
        pd_m, pq_m = machine.flux(pars, i_d - e, i_q)
        qd_p, qq_p = machine.flux(pars, i_d, i_q + e)
        qd_m, qq_m = machine.flux(pars, i_d, i_q - e)
        L = np.array([[pd_p - pd_m, qd_p - qd_m], [pq_p - pq_m, qq_p - qq_m]], float) / (2 * e)
        w_e = m.n_p * w_m
        dpsi = [v_d - m.R_s * i_d + w_e * psi_q, v_q - m.R_s * i_q - w_e * psi_d]
        did, diq = np.linalg.solve(L, dpsi)
        T_e = 1.5 * m.n_p * (psi_d * i_q - psi_q * i_d)
        return [did, diq, (T_e - T_L - m.B * w_m) / m.J, w_m]

    return f


def open_loop_duties(pars: SimPars, k: int, rpm: float, T_L: float, V_h: float) -> np.ndarray:
    """Steady-state i_d = 0 voltage for (rpm, T_L) plus a d-axis carrier V_h sin(ω_h t), rotated
    by the rotor angle at mid-period, as SVPWM duties (1, 3)."""
    T_s = pars.timing.T_s
    v_d, v_q = machine.steady_state_voltage(pars, rpm, T_L)
    v_d = v_d + V_h * math.sin(2 * math.pi * pars.timing.f_h * k * T_s)
    th = pars.motor.n_p * rpm * RPM * (k + 0.5) * T_s
    v_a = v_d * math.cos(th) - v_q * math.sin(th)
    v_b = v_d * math.sin(th) + v_q * math.cos(th)
    return svpwm_duties(v_a, v_b, pars.inverter.V_dc).reshape(1, 3)


def max_error_vs_solve_ivp(pars, rpm, T_L, n_ticks, ode=ode_linear):
    """Largest current (A) and speed (rad/s) differences between the plant and solve_ivp over
    n_ticks periods."""
    T_s = pars.timing.T_s
    m = pars.motor
    i_q0 = (T_L + m.B * rpm * RPM) / (1.5 * m.n_p * m.psi_f)
    plant = Plant(pars, 1, seed=0)
    plant.reset(i_d=0.0, i_q=i_q0, w_m=rpm * RPM, theta_m=0.0)
    x = np.array([0.0, i_q0, rpm * RPM, 0.0])
    err = err_w = 0.0
    for k in range(n_ticks):
        plant.step(open_loop_duties(pars, k, rpm, T_L, V_h=2.0), T_L)
        f = ode(pars, float(plant.v_alpha[0]), float(plant.v_beta[0]), T_L)
        x = solve_ivp(f, (0.0, T_s), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        err = max(err, abs(plant.i_d[0] - x[0]), abs(plant.i_q[0] - x[1]))
        err_w = max(err_w, abs(plant.w_m[0] - x[2]))
    return err, err_w


@pytest.mark.parametrize("preset", ["table1", "lowR"])
@pytest.mark.parametrize(("rpm", "load"), [(0.0, 0.2), (500.0, 0.5)])
def test_matches_solve_ivp(preset, rpm, load):
    """Default 4 substeps: < 1e-6 A and < 1e-9 of rated current (measured on Table 1 at 500 rpm,
    half load: 1 substep 1.8e-6 A, 2: 1.1e-7, 3: 2.2e-8, 4: 6.9e-9, 8: 4.3e-10)."""
    pars = quiet(SimPars.from_dict(presets.load(preset)))
    err, err_w = max_error_vs_solve_ivp(pars, rpm, load * pars.motor.T_n, n_ticks=150)
    assert err < 1e-6, f"{preset} {rpm} rpm: max current error {err:.2e} A"
    assert err < 1e-9 * pars.motor.i_n
    assert err_w < 1e-6


def test_matches_solve_ivp_saturated():
    sat = SimPars(motor=replace(SimPars().motor, saturation=SaturationPars()))
    pars = quiet(sat)
    err, err_w = max_error_vs_solve_ivp(pars, 500.0, 0.5 * pars.motor.T_n, 60, ode=ode_flux_map)
    assert err < 1e-6
    assert err_w < 1e-6


def test_fewer_substeps_are_less_accurate():
    """The substep count matters: one substep misses 1e-6 A where the default meets it."""
    pars = quiet(SimPars())
    one = replace(pars, timing=replace(pars.timing, n_substeps=1))
    e1 = max_error_vs_solve_ivp(one, 500.0, 5.0, 60)[0]
    e4 = max_error_vs_solve_ivp(pars, 500.0, 5.0, 60)[0]
    assert e4 < e1 / 50


def run_injection(pars, V_h, offset, i_q_dc=0.0, n_settle=None, n_periods=30):
    """Standstill at theta = 0, DC q current i_q_dc held by v_q = R_s i_q_dc with the torque
    balanced by the load, plus V_h sin(ω_h t) along the axis at `offset` rad from d. Returns
    the complex amplitude (A) of the HF current along and across the injection axis, from the
    true currents at the sample instants over n_periods whole carrier periods."""
    T_s, f_h = pars.timing.T_s, pars.timing.f_h
    m = pars.motor
    n_win = round(n_periods / (f_h * T_s))
    assert abs(n_win * f_h * T_s - n_periods) < 1e-9, "window must be a whole number of ticks"
    n_settle = n_settle if n_settle is not None else int(0.03 / T_s)
    plant = Plant(pars, 1, seed=0)
    T_L = float(machine.torque(pars, 0.0, i_q_dc))
    plant.reset(i_q=i_q_dc)
    along, across = [], []
    n = n_settle + n_win
    for k in range(n):
        c = V_h * math.sin(2 * math.pi * f_h * k * T_s)
        v_d = c * math.cos(offset)
        v_q = m.R_s * i_q_dc + c * math.sin(offset)
        plant.step(svpwm_duties(v_d, v_q, pars.inverter.V_dc).reshape(1, 3), T_L)
        if k >= n_settle - 1 and len(along) < n_win:
            i_d, i_q = plant.i_d[0], plant.i_q[0] - i_q_dc
            along.append(i_d * math.cos(offset) + i_q * math.sin(offset))
            across.append(-i_d * math.sin(offset) + i_q * math.cos(offset))
    t = (n_settle + np.arange(len(along))) * T_s
    ref = np.exp(-1j * 2 * math.pi * f_h * t)
    return 2 * np.mean(np.array(along) * ref), 2 * np.mean(np.array(across) * ref)


def locked(pars: SimPars) -> SimPars:
    """Locked rotor (huge inertia): the start-up transient of the carrier would otherwise turn
    the rotor by ~1 °e and skew the across-axis signal. No dead time, no delay, no noise."""
    return replace(quiet(pars, t_dead=0.0, delay_periods=0), motor=replace(pars.motor, J=1e6))


def fine_timing(pars: SimPars, T_s: float = 1e-5) -> SimPars:
    """Locked rotor, and a shorter period so the zero-order hold of the carrier is negligible
    (sinc(ω_h T_s / 2) = 0.9991)."""
    return replace(locked(pars), timing=replace(pars.timing, T_s=T_s))


def test_hf_amplitude_standstill():
    """|i_h| = V_h / |R_s + jω_h L_d| within 1 % (fine timing: ZOH negligible)."""
    pars = fine_timing(SimPars())
    m = pars.motor
    along, across = run_injection(pars, 2.0, 0.0)
    expected = 2.0 / abs(m.R_s + 1j * 2 * math.pi * pars.timing.f_h * m.L_d)
    assert abs(abs(along) / expected - 1.0) < 0.01
    assert abs(across) < 1e-3 * expected


def test_hf_amplitude_table1_sampling_is_zoh_exact():
    """At Table 1 timing the sampled carrier current is that of the zero-order-hold discrete
    model i[k+1] = e^{−aT} i[k] + (1 − e^{−aT}) v[k] / R_s (a = R_s / L_d), to 1e-6; it is
    2.4 % above the continuous V_h/|Z| because of the hold (documented, not an error)."""
    pars = locked(SimPars())
    m, T_s, w_h = pars.motor, pars.timing.T_s, 2 * math.pi * pars.timing.f_h
    along, _ = run_injection(pars, 2.0, 0.0)
    e = math.exp(-m.R_s / m.L_d * T_s)
    z = np.exp(1j * w_h * T_s)
    g_zoh = (1 - e) / m.R_s / (z - e)
    # the sample at the end of tick k carries v[k] one tick later: along = g_zoh * V_h * z
    # relative to sin(ω_h t_k), and the reference sums over t_k + T_s.
    assert abs(abs(along) / (2.0 * abs(g_zoh)) - 1.0) < 1e-6


@pytest.mark.parametrize("offset_deg", [10.0, 22.5, 45.0, 70.0])
def test_hf_saliency_across_axis(offset_deg):
    """Across the injection axis: |i| = (L_q − L_d) / (2 ω_h L_d L_q) V_h |sin 2Δθ| within 2 %."""
    pars = fine_timing(SimPars())
    m = pars.motor
    off = math.radians(offset_deg)
    _, across = run_injection(pars, 2.0, off)
    w_h = 2 * math.pi * pars.timing.f_h
    expected = (m.L_q - m.L_d) / (2 * w_h * m.L_d * m.L_q) * 2.0 * abs(math.sin(2 * off))
    assert abs(abs(across) / expected - 1.0) < 0.02


def test_saturated_hf_response_follows_incremental_inductance():
    """Under load the saturated plant's HF response is that of its incremental inductance
    matrix at the operating point (Y = (R_s + jω_h L_inc)⁻¹) within 1 %, and its across-axis
    signal (the HFI error) is smaller than the linear machine's."""
    sat = replace(SimPars(), motor=replace(SimPars().motor, saturation=SaturationPars()))
    pars = fine_timing(sat)
    m, w_h = pars.motor, 2 * math.pi * pars.timing.f_h
    i_q = m.i_n
    off = math.radians(30.0)
    along, across = run_injection(pars, 2.0, off, i_q_dc=i_q)
    L_dd, L_dq, L_qq = machine.inductance_sat(
        0.0, i_q, m.L_d, m.L_q, m.saturation.a_qq, m.saturation.a_qd
    )
    L = np.array([[L_dd, L_dq], [L_dq, L_qq]])
    Y = np.linalg.inv(m.R_s * np.eye(2) + 1j * w_h * L)
    e = np.array([math.cos(off), math.sin(off)])
    n = np.array([-math.sin(off), math.cos(off)])
    i_hf = Y @ e * 2.0
    # phase: sample at t_k + T_s against a carrier sampled at t_k; compare magnitudes
    assert abs(abs(along) / abs(e @ i_hf) - 1.0) < 0.01
    assert abs(abs(across) / abs(n @ i_hf) - 1.0) < 0.01
    _, across_lin = run_injection(fine_timing(SimPars()), 2.0, off, i_q_dc=i_q)
    assert abs(across) < 0.8 * abs(across_lin)  # measured 0.70 at rated current


@pytest.mark.parametrize("preset", ["table1", "lowR", "saturated"])
def test_steady_state_torque_and_voltage(preset):
    """Voltage locked to the true rotor angle at v_d = −ω_e L_q i_q, v_q = R_s i_q + ω_e ψ_f
    (i_d = 0, written out here) with T_L = 1.5 n_p ψ_f i_q − B ω_m holds the operating point:
    current, speed and torque stay there to 1e-3."""
    pars = quiet(SimPars.from_dict(presets.load(preset)), t_dead=0.0, delay_periods=0)
    m, T_s = pars.motor, pars.timing.T_s
    w_m, i_q = 300 * RPM, 0.5 * m.i_n
    w_e = m.n_p * w_m
    psi_q = float(machine.flux(pars, 0.0, i_q)[1])
    v_d, v_q = -w_e * psi_q, m.R_s * i_q + w_e * m.psi_f
    T_e = 1.5 * m.n_p * m.psi_f * i_q
    T_L = T_e - m.B * w_m
    assert np.allclose(machine.steady_state_voltage(pars, 300.0, T_L), (v_d, v_q), rtol=1e-12)
    plant = Plant(pars, 1, seed=0)
    plant.reset(i_q=i_q, w_m=w_m)
    for _ in range(500):
        th = plant.theta_e[0] + w_e * T_s / 2
        v_a = v_d * math.cos(th) - v_q * math.sin(th)
        v_b = v_d * math.sin(th) + v_q * math.cos(th)
        plant.step(svpwm_duties(v_a, v_b, pars.inverter.V_dc).reshape(1, 3), T_L)
    assert abs(plant.i_d[0]) < 1e-3 * i_q
    assert abs(plant.i_q[0] / i_q - 1) < 1e-3
    assert abs(plant.w_m[0] / w_m - 1) < 1e-3
    assert abs(plant.T_e[0] / T_e - 1) < 1e-3


def energy_balance(pars: SimPars, n_ticks: int, hold: int, seed: int):
    """Energy in (∫1.5 v·i over the applied αβ voltages), copper loss, mechanical work
    ∫T_e ω_m and the change of magnetic energy 1.5 (ψ·i − W'), from the plant's samples by the
    trapezoidal rule (the voltage is constant between samples). T_e and W' are computed here
    from the flux map. Random duties held for `hold` ticks."""
    m = pars.motor
    rng = np.random.default_rng(seed)
    plant = Plant(pars, 1, seed=0)
    plant.reset(i_d=-5.0, i_q=20.0, w_m=200 * RPM, theta_m=0.3)

    def sample():
        i_d, i_q, th = plant.i_d[0], plant.i_q[0], plant.theta_e[0]
        psi_d, psi_q = (float(a) for a in machine.flux(pars, i_d, i_q))
        sat = m.saturation
        a_qq, a_qd = (0.0, 0.0) if sat is None else (sat.a_qq, sat.a_qd)
        s0 = 1 + (a_qd * i_d) ** 2
        s = s0 + (a_qq * i_q) ** 2
        co = m.psi_f * i_d + 0.5 * m.L_d * i_d**2 + m.L_q * i_q**2 / (math.sqrt(s) + math.sqrt(s0))
        return dict(
            i_a=i_d * math.cos(th) - i_q * math.sin(th),
            i_b=i_d * math.sin(th) + i_q * math.cos(th),
            cu=1.5 * m.R_s * (i_d**2 + i_q**2),
            mech=1.5 * m.n_p * (psi_d * i_q - psi_q * i_d) * plant.w_m[0],
            W=1.5 * (psi_d * i_d + psi_q * i_q - co),
        )

    s0 = prev = sample()
    e_in = e_cu = e_mech = 0.0
    T_s = pars.timing.T_s
    for k in range(n_ticks):
        if k % hold == 0:
            duty = rng.uniform(0.3, 0.7, (1, 3))
        plant.step(duty, 2.0)
        cur = sample()
        v_a, v_b = plant.v_alpha[0], plant.v_beta[0]
        e_in += (
            1.5 * T_s * (v_a * (prev["i_a"] + cur["i_a"]) + v_b * (prev["i_b"] + cur["i_b"])) / 2
        )
        e_cu += T_s * (prev["cu"] + cur["cu"]) / 2
        e_mech += T_s * (prev["mech"] + cur["mech"]) / 2
        prev = cur
    return e_in, e_cu, e_mech, cur["W"] - s0["W"]


@pytest.mark.parametrize("preset", ["table1", "saturated"])
def test_energy_balance(preset):
    """Energy in = copper + mechanical + Δ magnetic within 0.1 % of the energy in (20 ms at a
    5 µs sample period so the trapezoidal rule is exact enough; duties held 100 µs)."""
    base = quiet(SimPars.from_dict(presets.load(preset)), t_dead=0.0)
    pars = replace(base, timing=replace(base.timing, T_s=5e-6, n_substeps=1))
    e_in, e_cu, e_mech, dW = energy_balance(pars, 4000, 20, seed=1)
    assert abs(e_in) > 0.1
    assert abs(e_in - (e_cu + e_mech + dW)) < 1e-3 * abs(e_in), (e_in, e_cu, e_mech, dW)


def test_delay_one_period():
    """With delay_periods = 1 a duty acts one step later; with 0 at once."""
    d1 = np.array([[0.7, 0.4, 0.4]])
    for delay, first_moves in ((1, False), (0, True)):
        pars = quiet(SimPars(), t_dead=0.0, delay_periods=delay)
        plant = Plant(pars, 1, seed=0)
        plant.step(d1, 0.0)
        assert bool(abs(plant.v_alpha[0]) > 1.0) is first_moves
        plant.step(np.full((1, 3), 0.5), 0.0)
        assert bool(abs(plant.v_alpha[0]) > 1.0) is not first_moves


def test_dead_time_in_plant():
    """i_a = 10 A, i_b = i_c = −5 A (> i_dead): duties shift by (−r, +r, +r), r = t_dead/T_s,
    so v_alpha drops by 4/3 r V_dc and v_beta is unchanged."""
    pars = quiet(SimPars(), delay_periods=0)
    inv, T_s = pars.inverter, pars.timing.T_s
    plant = Plant(pars, 1, seed=0)
    plant.reset(i_d=10.0)
    plant.step(np.full((1, 3), 0.5), 0.0)
    r = inv.t_dead / T_s
    assert plant.v_alpha[0] == pytest.approx(-4.0 / 3.0 * r * inv.V_dc, rel=1e-12)
    assert abs(plant.v_beta[0]) < 1e-12


def run_adc(pars: SimPars, n: int, seed: int, n_ticks: int = 300, **per_motor) -> np.ndarray:
    """ADC codes (n_ticks + 1, n, 3) of n motors under the same open-loop duties."""
    return drive(Plant(pars, n, seed, **per_motor), n_ticks)


def drive(plant: Plant, n_ticks: int) -> np.ndarray:
    """ADC codes (n_ticks + 1, n, 3) from reset(i_q = 5 A) under fixed random duties."""
    n = plant.n
    out = [plant.reset(i_q=5.0).adc.copy()]
    rng = np.random.default_rng(123)
    duties = rng.uniform(0.45, 0.55, (n_ticks, 1, 3))
    for k in range(n_ticks):
        out.append(plant.step(np.repeat(duties[k], n, axis=0), 0.1).adc.copy())
    return np.array(out)


def test_noise_stream_per_motor_independent_of_batch():
    """Motor k of a batch of 16 sees exactly what motor k of a batch of 5 sees (k < 5), and
    motor 0 exactly what a plant of one motor sees: noise depends on (seed, k) only.
    300 ticks cross a refill of the pre-drawn chunk."""
    pars = SimPars()
    a16, a5, a1 = run_adc(pars, 16, 7), run_adc(pars, 5, 7), run_adc(pars, 1, 7)
    assert np.array_equal(a16[:, :5], a5)
    assert np.array_equal(a16[:, :1], a1)
    assert not np.array_equal(a16[:, 0], a16[:, 1])  # motors differ (same inputs, own noise)
    assert not np.array_equal(run_adc(pars, 1, 8), a1)  # the seed matters


def test_per_motor_overrides_match_changed_pars():
    """Motor 1 with R_s +15 % and doubled sigma_i behaves exactly as a plant built from pars with
    those values."""
    pars = SimPars()
    m, s = pars.motor, pars.sensors
    batch = run_adc(pars, 2, 3, R_s=[m.R_s, 1.15 * m.R_s], sigma_i=[s.sigma_i, 2 * s.sigma_i])
    changed = replace(
        pars, motor=replace(m, R_s=1.15 * m.R_s), sensors=replace(s, sigma_i=2 * s.sigma_i)
    )
    single = run_adc(changed, 2, 3)
    assert np.array_equal(batch[:, 1], single[:, 1])
    assert not np.array_equal(batch[:, 0], single[:, 0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(R_s=[0.4, -0.1]), "R_s"),
        (dict(L_d=[0.6e-3]), "shape"),
        (dict(L_q=[0.6e-3, 0.9e-3]), "saliency"),
        (dict(sigma_i=[np.nan, 0.1]), "finite"),
    ],
)
def test_bad_per_motor_values(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Plant(SimPars(), 2, 0, **kwargs)


def test_bad_step_input():
    plant = Plant(SimPars(), 2, 0)
    with pytest.raises(ParameterError, match="shape"):
        plant.step(np.full((3, 3), 0.5), 0.0)
    with pytest.raises(ParameterError, match="non-finite"):
        plant.step(np.array([[0.5, np.nan, 0.5], [0.5, 0.5, 0.5]]), 0.0)
    with pytest.raises(ParameterError, match="non-finite"):
        plant.step(np.full((2, 3), 0.5), np.array([0.0, np.inf]))
    with pytest.raises(ParameterError, match="finite"):
        plant.reset(i_d=np.nan)
    with pytest.raises(ParameterError, match="n must"):
        Plant(SimPars(), 0, 0)
    assert plant.t == 0.0  # nothing advanced


def test_cached_angle_stays_exact_at_speed():
    """The cos/sin cache turned step by step matches cos/sin(n_p theta_m) at 3000 rpm over
    600 steps (crossing the periodic exact recompute)."""
    pars = quiet(SimPars())
    plant = Plant(pars, 3, seed=0)
    plant.reset(w_m=np.array([3000.0, -1500.0, 10.0]) * RPM, theta_m=np.array([0.0, 1.0, 2.0]))
    worst = 0.0
    for _ in range(600):
        plant.step(np.full((3, 3), 0.5), 0.0)
        th = pars.motor.n_p * plant.theta_m
        worst = max(worst, np.abs(plant._st[COS_E] - np.cos(th)).max())
        worst = max(worst, np.abs(plant._st[SIN_E] - np.sin(th)).max())
    assert worst < 1e-11


def test_get_set_state_continues_exactly():
    pars = SimPars()
    a = Plant(pars, 4, seed=2)
    a.reset(i_q=3.0)
    duty = np.tile([0.52, 0.49, 0.49], (4, 1))
    for _ in range(250):
        a.step(duty, 0.2)
    snap = a.get_state()
    first = [a.step(duty, 0.2).adc.copy() for _ in range(20)]
    b = Plant(pars, 4, seed=99)
    b.set_state(snap)
    second = [b.step(duty, 0.2).adc.copy() for _ in range(20)]
    assert np.array_equal(np.array(first), np.array(second))
    assert b.t == a.t
    with pytest.raises(ParameterError, match="shape"):
        Plant(pars, 3, seed=0).set_state(snap)


def test_set_motor_pars_matches_constructor():
    pars = SimPars()
    m = pars.motor
    a = run_adc(pars, 3, 5, R_s=[m.R_s, 0.5, m.R_s], L_q=[m.L_q, m.L_q, 1.1e-3])
    plant = Plant(pars, 3, 5)
    plant.set_motor_pars(np.array([False, True, False]), R_s=0.5)
    plant.set_motor_pars([2], L_q=[1.1e-3])
    assert plant.R_s[1] == 0.5 and plant.L_q[2] == 1.1e-3
    with pytest.raises(ParameterError, match="L_d"):
        plant.set_motor_pars([0], L_d=-1.0)
    with pytest.raises(ParameterError, match="saliency"):
        plant.set_motor_pars([0], L_d=m.L_q)
    assert plant.L_d[0] == m.L_d  # a rejected change leaves the plant as it was
    assert np.array_equal(drive(plant, 300), a)


def test_matches_solve_ivp_d_saturation_pulses():
    """d-axis saturation: ±20 V pulse pairs along d at standstill (currents to ±20 A, where
    the N/S asymmetry shows) against solve_ivp of the flux map; the +d pulse draws more current
    than the −d pulse (current rise over the pulse, from where it started)."""
    pars = quiet(
        SimPars(motor=replace(SimPars().motor, d_saturation=DSaturationPars())),
        delay_periods=0,
    )
    T_s = pars.timing.T_s
    plant = Plant(pars, 1, seed=0)
    plant.reset()
    x = np.zeros(4)
    err, peaks = 0.0, []
    for sign in (1.0, -1.0):
        start = plant.i_d[0]
        for k in range(16):
            v = sign * 20.0 * (1.0 if k < 6 else -1.0 if k < 12 else 0.0)
            plant.step(svpwm_duties(v, 0.0, pars.inverter.V_dc).reshape(1, 3), 0.0)
            f = ode_flux_map(pars, float(plant.v_alpha[0]), float(plant.v_beta[0]), 0.0)
            x = solve_ivp(f, (0.0, T_s), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
            err = max(err, abs(plant.i_d[0] - x[0]), abs(plant.i_q[0] - x[1]))
            if k == 5:
                peaks.append(plant.i_d[0] - start)
    assert err < 1e-6
    assert peaks[0] > 10.0 and -peaks[1] > 10.0
    assert peaks[0] > 1.05 * -peaks[1]
