"""The fault campaign's scenario generator: (preset, index) -> one random scenario, the same on
every run and machine (`pirlhfi campaign`).

A case is a sim/scenarios.Scenario for the plant plus the controller's model errors, drawn by
numpy's PCG64 seeded with (SEED_TAG, crc32 of the preset name, index) alone, for DURATION_S:
- speed (rpm): at rest until REST_S (the start-up pulses), then 3-7 knots, each a ramp at
  most ACCEL_PU T_n / J steep to a target and a hold of HOLD_S; every profile has a knot inside
  the handover band (the back-EMF emf_v_lo..emf_v_hi of the controller tuning), the others
  below, inside or above it; each knot reverses the direction with probability P_REVERSE; the
  magnitude is capped at the voltage limit under the scenario's largest load of either sign on
  its sagged DC link (scenarios.voltage_limit_rpm);
- load (N·m): 1-3 steps at random times in LOAD_T_S to levels uniform in ±LOAD_PU T_n;
- the rotor's start angle uniform in [0, 360) ° e;
- the controller's model (the plant keeps the preset's): R_s, L_d, L_q, ψ_f times factors
  uniform in 1 ± MODEL_ERR (R_s ±30 %, L_d and L_q ±20 %, ψ_f ±10 %);
- sensor noise σ_i times a factor uniform in NOISE;
- the DC link at a factor uniform in V_DC (a sag the controller does not know: it is tuned for
  the nominal V_dc).
An ablation draws the same case without some of the error sources (ABLATIONS: the model
errors, the extra noise, the sag), to tell which one a failure needs.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace

import numpy as np

from pirlhfi.sim import profiles
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenarios import Scenario, voltage_limit_rpm
from pirlhfi.train import overshoot_floor

__all__ = ["ABLATIONS", "DURATION_S", "Case", "case", "model_pars"]

SEED_TAG = 0x23C4  # issue 23, the campaign: separates these streams from any other use
DURATION_S = 2.0
REST_S = 0.1  # s at rest before the first knot
KNOTS = (3, 7)  # fewest and most speed knots
HOLD_S = (0.05, 0.3)  # s each knot's target is held
ACCEL_PU = 0.3  # steepest ramp: this share of T_n over J (the rest of i_max's torque is load)
P_REVERSE = 0.35  # probability that a knot reverses the direction
LOAD_STEPS = (1, 3)
LOAD_T_S = (0.15, 1.85)  # s, the window of the load steps
LOAD_PU = 0.8  # |load| up to this share of T_n
MODEL_ERR = {"R_s": 0.3, "L_d": 0.2, "L_q": 0.2, "psi_f": 0.1}  # relative, uniform ±
NOISE = (1.0, 3.0)  # sensor noise factor
V_DC = (0.85, 1.0)  # DC-link factor
ABLATIONS = ("model", "noise", "sag")  # error sources a case can be drawn without


@dataclass(frozen=True)
class Case:
    """One campaign scenario: the plant's scenario, the controller's model factors (model /
    preset value of R_s, L_d, L_q, psi_f), the speed reference's peak (rpm) and the physical
    floor of the top speed after its load steps (rpm, train/overshoot_floor.py)."""

    preset: str
    index: int
    scenario: Scenario
    model: dict[str, float]
    peak_rpm: float
    floor_rpm: float


def _rpm(pars: SimPars, v_emf: float) -> float:
    """Mechanical rpm at which the back-EMF ψ_f ω_e is v_emf (V)."""
    return v_emf / pars.motor.psi_f / pars.motor.n_p * 60.0 / (2.0 * math.pi)


def _speed(rng: np.random.Generator, pars: SimPars, cp: CtrlPars, top: float) -> str:
    """The speed profile (pwl string, rpm) of the module docstring."""
    lo, hi = _rpm(pars, cp.emf_v_lo), _rpm(pars, cp.emf_v_hi)
    accel = ACCEL_PU * pars.motor.T_n / pars.motor.J * 60.0 / (2.0 * math.pi)  # rpm/s
    n = int(rng.integers(KNOTS[0], KNOTS[1] + 1))
    kinds = rng.choice(["below", "band", "above"], size=n)
    kinds[rng.integers(n)] = "band"
    pts = [(0.0, 0.0), (REST_S, 0.0)]
    sign = 1.0 if rng.random() < 0.5 else -1.0
    t, w = REST_S, 0.0
    for kind in kinds:
        band = (min(lo, top), min(hi, top))
        span = {"below": (0.0, band[0]), "band": band, "above": (band[1], top)}[kind]
        if rng.random() < P_REVERSE:
            sign = -sign
        target = sign * float(rng.uniform(*span))
        t += max(0.02, abs(target - w) / accel)
        pts.append((t, target))
        t += float(rng.uniform(*HOLD_S))
        pts.append((t, target))
        w = target
        if t >= DURATION_S:
            break
    return "pwl:" + ":".join(f"{a:.4f}:{b:.1f}" for a, b in pts)


def _load(rng: np.random.Generator, T_n: float) -> tuple[str, float]:
    """The load profile (pwl string, N·m) and its largest magnitude."""
    n = int(rng.integers(LOAD_STEPS[0], LOAD_STEPS[1] + 1))
    times = np.sort(rng.uniform(*LOAD_T_S, size=n))
    levels = rng.uniform(-LOAD_PU, LOAD_PU, size=n) * T_n
    pts, prev = [(0.0, 0.0)], 0.0
    for t, v in zip(times, levels, strict=True):
        pts += [(float(t), prev), (float(t), float(v))]
        prev = float(v)
    return "pwl:" + ":".join(f"{a:.4f}:{b:.3f}" for a, b in pts), float(np.max(np.abs(levels)))


def case(
    pars: SimPars, cp: CtrlPars, preset: str, index: int, without: tuple[str, ...] = ()
) -> Case:
    """Scenario ``index`` (>= 0) of ``preset`` for the plant pars and the controller tuning cp
    (the handover band); see the module docstring. ``without`` (names of ABLATIONS): those
    error sources set to nominal in the same case (the same draws: the speed profile keeps the
    sagged link's limit)."""
    bad = sorted(set(without) - set(ABLATIONS))
    if bad:
        raise ParameterError(f"campaign: unknown error source(s) {bad}; known: {ABLATIONS}")
    key = [SEED_TAG, zlib.crc32(preset.encode("utf-8")), int(index)]
    rng = np.random.Generator(np.random.PCG64(key))
    model = {k: float(1.0 + rng.uniform(-e, e)) for k, e in MODEL_ERR.items()}
    noise = float(rng.uniform(*NOISE))
    v_dc = float(rng.uniform(*V_DC))
    theta0 = float(rng.uniform(0.0, 360.0))
    load, load_max = _load(rng, pars.motor.T_n)
    sag = pars.with_changes(inverter=replace(pars.inverter, V_dc=pars.inverter.V_dc * v_dc))
    top = min(voltage_limit_rpm(sag, load_max), voltage_limit_rpm(sag, -load_max))
    speed = _speed(rng, pars, cp, top)
    if "model" in without:
        model = dict.fromkeys(MODEL_ERR, 1.0)
    sc = Scenario(
        f"{preset}_{index}", "campaign", speed, load,
        noise_factor=1.0 if "noise" in without else noise,
        V_dc_factor=1.0 if "sag" in without else v_dc, theta0_deg=theta0,
    )  # fmt: skip
    t = np.arange(0.0, DURATION_S, 1e-3)
    peak = float(np.max(np.abs(profiles.parse(speed).at(t))))
    floor = overshoot_floor.floor_top_rpm(pars, cp, speed, load)
    return Case(preset, int(index), sc, model, peak, floor)


def model_pars(pars: SimPars, c: Case) -> SimPars:
    """The pars the controller of case c is tuned for: the preset's motor with the case's
    R_s, L_d, L_q, psi_f factors (the plant keeps pars)."""
    m = pars.motor
    f = c.model
    motor = replace(
        m, R_s=m.R_s * f["R_s"], L_d=m.L_d * f["L_d"], L_q=m.L_q * f["L_q"],
        psi_f=m.psi_f * f["psi_f"],
    )  # fmt: skip
    return pars.with_changes(motor=motor)
