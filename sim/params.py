"""Physical parameters of the simulated drive, in SI units, as frozen dataclasses.

Table 1 of the paper is the default. Every value the paper leaves out is chosen here with a
one-line reason in its field comment. `SimPars.from_dict` builds a validated set from a TOML
section tree (``[motor]``, ``[inverter]``, ``[sensors]``, ``[timing]``), rejecting unknown keys,
NaN and out-of-range values with an error that names the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from pirlhfi.sim.errors import ParameterError, check_keys


@dataclass(frozen=True)
class SaturationPars:
    """Simple flux-map saturation (off by default); the form is in sim/machine.py.

    The q-axis flux saturates with the q current and (cross-saturation) with the d current:
    ``psi_q = L_q i_q / sqrt(S)``, ``S = 1 + (a_qq i_q)² + (a_qd i_d)²``; psi_d follows from
    the same co-energy, so the incremental inductance matrix is symmetric and energy is
    conserved. The plant integrates with the incremental inductances, so the HF saliency
    ``L_qq / L_dd`` falls with load. a_qq, a_qd in 1/A.
    """

    a_qq: float = 0.0065  # 1/A: at rated 55.6 A the incremental L_q falls from 0.9 to 0.75 mH
    a_qd: float = 0.004  # 1/A: weaker cross-saturation from i_d


@dataclass(frozen=True)
class DSaturationPars:
    """d-axis saturation by the magnet's bias (off by default); the form is in sim/machine.py
    (``d_magnetization``).

    The d flux follows the Fröhlich(-Kennelly) magnetization curve ψ = ψ_s i_m / (i_0 + |i_m|)
    of the magnetizing current i_m = i_d + i_f, where the magnet acts as the equivalent current
    i_f (ψ(i_f) = ψ_f) and ψ_s, i_0 follow from ψ_f, L_d and L_ratio; so ψ_d(0) = ψ_f and the
    incremental L_dd(0) = L_d exactly, L_dd falls for i_d > 0 (the stator adds to the magnet's
    flux) and rises for i_d < 0: L_dd(i_d) = L_d (i_t / (i_t + i_d))² with i_t = i_0 + i_f. This
    N/S asymmetry is what start-up polarity detection measures; a linear machine has none.

    ASSUMPTION (no motor was measured): L_ratio, the incremental d inductance at i_d = +I_n over
    L_d, is 0.75 (the q-axis of the ``saturated`` preset loses 17 % at rated current).
    """

    L_ratio: float = 0.75  # L_dd(i_d = +I_n) / L_d, in (0, 1)

    def i_t(self, i_n: float) -> float:
        """The curve's current scale i_t (A) for rated current i_n (A): L_dd(i_n) = L_ratio L_d."""
        return i_n / (1.0 / math.sqrt(self.L_ratio) - 1.0)


@dataclass(frozen=True)
class IronLossPars:
    """HF iron loss of the laminations carrying the carrier's flux (sim/hf.py ``iron_loss``):
    Bertotti p = k_h f B^α + k_e (f B)² + k_ex (f B)^1.5 in W/kg, f in Hz, B the flux-density
    amplitude in T, B = B_at_psi_f · ψ_h / ψ_f.

    ASSUMPTIONS (no motor was measured): the coefficients are a least-squares fit (≤ 25 % error,
    B ≤ 1 T, 50 Hz-2.5 kHz) to the M400-50A loss table of pyleecan (Eomys/pyleecan
    ``Data/Material/M400-50A.json``), extrapolated below 0.1 T; the mass and the tooth flux
    density of a 10 N·m, ~2 kW machine are guesses (shared/references/startup-emf-ironloss.md
    §4, which estimates 0.1-0.3 W for Table 1 at 2 V: 1.5-5× the carrier's copper loss). The
    plant's dynamics do not include it (no core-loss resistance): it is a loss account.
    """

    mass: float = 3.0  # kg, stator laminations carrying the HF d flux (2-5 kg for this size)
    B_at_psi_f: float = 1.5  # T, tooth flux density of the magnet flux ψ_f
    k_h: float = 0.023  # W/kg per Hz·T^α, hysteresis (M400-50A fit)
    alpha: float = 2.03  # hysteresis exponent (M400-50A fit)
    k_e: float = 8.6e-5  # W/kg per (Hz·T)², classical eddy current (M400-50A fit)
    k_ex: float = 1.09e-3  # W/kg per (Hz·T)^1.5, excess (M400-50A fit)


@dataclass(frozen=True)
class MotorPars:
    """Salient PMSM in the rotor (dq) frame. Table 1 of the paper plus the mechanics."""

    R_s: float = 0.4  # Ω, Table 1
    L_d: float = 0.6e-3  # H, Table 1
    L_q: float = 0.9e-3  # H, Table 1
    psi_f: float = 0.03  # Wb, Table 1
    n_p: int = 4  # pole pairs, Table 1
    T_n: float = 10.0  # N·m rated torque, Table 1 (i_q = 55.6 A at i_d = 0)
    J: float = 2.0e-3  # kg·m², not in the paper: rotor plus a small coupled load of a 10 N·m drive
    B: float = 1.0e-3  # N·m·s/rad, not in the paper: bearing friction, 0.05 N·m at 500 rpm
    saturation: SaturationPars | None = None  # None: linear magnetics (Table 1)
    d_saturation: DSaturationPars | None = None  # None: no N/S asymmetry of L_d (Table 1)
    iron: IronLossPars | None = field(default_factory=IronLossPars)  # None: no iron-loss account

    @property
    def i_n(self) -> float:
        """Rated q current at i_d = 0 (A): T_n / (1.5 n_p psi_f)."""
        return self.T_n / (1.5 * self.n_p * self.psi_f)


@dataclass(frozen=True)
class InverterPars:
    """Two-level inverter with SVPWM, the DC-bus hexagon limit and dead time."""

    V_dc: float = 48.0  # V, Table 1
    t_dead: float = 0.5e-6  # s, not in the paper: typical for 48 V MOSFET bridges
    i_dead: float = 0.5  # A, dead-time error ramps linearly in |i| < i_dead (diode conduction)
    delay_periods: int = 1  # control periods between computing and applying duties


@dataclass(frozen=True)
class SensorPars:
    """Phase-current ADC, additive Gaussian noise and first-order IIR conditioning."""

    adc_bits: int = 12  # bits, as in the open HFI simulator the issue quotes
    adc_range: float = 100.0  # A, full scale is ±adc_range
    sigma_i: float = 0.02  # A, std of the noise on i_d and i_q (isotropic, so also on αβ);
    # calibrated on the golden controller: the fixed 2 V golden controller then gives ≈ 2.9 °e RMS at 100 rpm,
    # 0.5 T_n, the paper's Table 2 figure (2.93 °e mean over 4 seeds of 1.2 s, from 0.2 s)
    sigma_w: float = 0.5  # rad/s, std of the noise on measured ω_m (logged; HFI does not use it)
    f_iir: float = 5000.0  # Hz, corner of the first-order IIR on measured currents
    sigma_vdc: float = 0.05  # V, std of the white noise on the measured DC-link voltage (its
    # divider and ADC, adc_bits over 0..2 inverter.V_dc: 2 LSB of 23 mV at 12 bits, 0.1 % of
    # 48 V; the controller's ~1 ms low-pass leaves 0.02 V)


@dataclass(frozen=True)
class TimingPars:
    """Discrete timing: current loop and carrier at T_s, speed loop and action every n_slow ticks."""

    T_s: float = 100e-6  # s, Table 1 (PWM and control rate 1/T_s = 10 kHz)
    f_h: float = 1200.0  # Hz, HF carrier, Table 1
    n_slow: int = 10  # ticks per speed-loop / RL step (1 ms)
    # RK4 substeps per T_s. 2: 1.1e-7 A from solve_ivp at 500 rpm, 1.1e-5 A at 3000 rpm (4: 7e-9,
    # 7e-7; 1: 2e-6, 2e-4), below 1/4000 of an ADC LSB and 1/1800 of sigma_i, 30 % faster than 4
    n_substeps: int = 2


@dataclass(frozen=True)
class SimPars:
    """Everything the plant needs: motor, inverter, sensors, timing."""

    motor: MotorPars = field(default_factory=MotorPars)
    inverter: InverterPars = field(default_factory=InverterPars)
    sensors: SensorPars = field(default_factory=SensorPars)
    timing: TimingPars = field(default_factory=TimingPars)

    SECTIONS = ("motor", "inverter", "sensors", "timing")

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimPars:
        """Build from a parsed config: reads the sections in SECTIONS, ignores the others
        (they belong to other layers); an unknown key inside a section is an error."""
        sections = {"motor": MotorPars, "inverter": InverterPars}
        sections |= {"sensors": SensorPars, "timing": TimingPars}
        kwargs = {}
        for name, klass in sections.items():
            sub = dict(d.get(name, {}))
            for key, sub_klass in (
                ("saturation", SaturationPars),
                ("d_saturation", DSaturationPars),
                ("iron", IronLossPars),
            ):
                if name == "motor" and key in sub:
                    v = sub.pop(key)
                    off = v is False or v is None  # false in TOML, None from asdict
                    sub[key] = None if off else _build(sub_klass, v, f"motor.{key}")
            kwargs[name] = _build(klass, sub, name)
        return cls(**kwargs)

    def with_changes(self, **sections: Any) -> SimPars:
        """Copy with whole sections replaced, e.g. ``pars.with_changes(motor=new_motor)``."""
        return replace(self, **sections)


def _build(klass: type, d: dict[str, Any], where: str) -> Any:
    check_keys(d, (f.name for f in fields(klass)), where)
    return klass(**d)


def _check(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise ParameterError(f"{where}: {what}")


def _finite_fields(obj: Any, where: str) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, bool) or v is None:
            continue
        if isinstance(v, int | float):
            _check(math.isfinite(v), f"{where}.{f.name}", f"must be finite, got {v!r}")
        elif hasattr(v, "__dataclass_fields__"):
            _finite_fields(v, f"{where}.{f.name}")


def validate(p: SimPars) -> None:
    """Raise ParameterError naming the first field that is not finite or out of range."""
    _finite_fields(p, "pars")
    m, inv, s, t = p.motor, p.inverter, p.sensors, p.timing
    _check(t.T_s > 0, "timing.T_s", f"must be > 0, got {t.T_s}")  # other checks divide by it
    for name in ("R_s", "L_d", "L_q", "psi_f", "T_n", "J"):
        _check(getattr(m, name) > 0, f"motor.{name}", f"must be > 0, got {getattr(m, name)}")
    _check(m.B >= 0, "motor.B", f"must be >= 0, got {m.B}")
    _check(
        isinstance(m.n_p, int) and m.n_p >= 1, "motor.n_p", f"must be an integer >= 1, got {m.n_p}"
    )
    _check(
        m.L_d != m.L_q,
        "motor.L_d/L_q",
        "L_d == L_q: no saliency, so HF injection cannot see the rotor angle",
    )
    if m.saturation is not None:
        for name in ("a_qq", "a_qd"):
            v = getattr(m.saturation, name)
            _check(0 <= v < 0.1, f"motor.saturation.{name}", f"must be in [0, 0.1) 1/A, got {v}")
    if m.d_saturation is not None:
        v = m.d_saturation.L_ratio
        _check(0 < v < 1, "motor.d_saturation.L_ratio", f"must be in (0, 1), got {v}")
    if m.iron is not None:
        for name in ("mass", "B_at_psi_f", "alpha"):
            v = getattr(m.iron, name)
            _check(v > 0, f"motor.iron.{name}", f"must be > 0, got {v}")
        for name in ("k_h", "k_e", "k_ex"):
            v = getattr(m.iron, name)
            _check(v >= 0, f"motor.iron.{name}", f"must be >= 0, got {v}")
    _check(inv.V_dc > 0, "inverter.V_dc", f"must be > 0, got {inv.V_dc}")
    _check(inv.t_dead >= 0, "inverter.t_dead", f"must be >= 0, got {inv.t_dead}")
    _check(inv.t_dead < 0.1 * t.T_s, "inverter.t_dead", f"must be < 0.1 T_s, got {inv.t_dead}")
    _check(inv.i_dead > 0, "inverter.i_dead", f"must be > 0, got {inv.i_dead}")
    _check(
        inv.delay_periods in (0, 1),
        "inverter.delay_periods",
        f"must be 0 or 1, got {inv.delay_periods}",
    )
    _check(8 <= s.adc_bits <= 16, "sensors.adc_bits", f"must be in 8..16, got {s.adc_bits}")
    _check(s.adc_range > 0, "sensors.adc_range", f"must be > 0, got {s.adc_range}")
    _check(s.sigma_i >= 0, "sensors.sigma_i", f"must be >= 0, got {s.sigma_i}")
    _check(s.sigma_w >= 0, "sensors.sigma_w", f"must be >= 0, got {s.sigma_w}")
    _check(s.sigma_vdc >= 0, "sensors.sigma_vdc", f"must be >= 0, got {s.sigma_vdc}")
    _check(
        0 < s.f_iir,
        "sensors.f_iir",
        f"must be > 0, got {s.f_iir}",
    )
    _check(0 < t.f_h < 0.5 / t.T_s, "timing.f_h", f"must be in (0, 1/(2 T_s)), got {t.f_h}")
    _check(
        isinstance(t.n_slow, int) and t.n_slow >= 1,
        "timing.n_slow",
        f"must be an integer >= 1, got {t.n_slow}",
    )
    _check(
        isinstance(t.n_substeps, int) and 1 <= t.n_substeps <= 64,
        "timing.n_substeps",
        f"must be an integer in 1..64, got {t.n_substeps}",
    )
