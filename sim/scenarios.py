"""The fixed evaluation scenario list (paper 3.4.3-3.4.5), the same for every policy.

Every scenario starts with the rotor at rest, the controller freshly initialized (angle error
0), runs ``duration`` seconds and is scored from ``settle_s`` on. Speeds are references in
mechanical rpm, loads in N·m, both as sim/profiles.py strings; a steady point ramps its speed
up over 0-0.15 s and its load over 0.1-0.2 s, so the window holds the steady state only.

- steady: speeds {0, 20, 50, 100, 250, 400, 500} rpm × loads {0, 0.5, 1} T_n, each load capped
  to what the preset's voltage limit allows at that speed with the controller's V_h ceiling
  (CtrlPars.vh_max, 4 V) and 2 V of headroom (machine.load_limit_table), so the operating
  point is feasible for every policy;
- dynamic: a speed step 100 -> 400 rpm, a speed ramp 0 -> 500 rpm, a load step 0 -> T_n at
  100 rpm, a load ramp 0 -> T_n at 50 rpm (loads capped the same way), all inside the window;
- robust: R_s +15 % (the plant's; the controller keeps the nominal model) and sensor noise σ
  ×2, each at 20, 100 and 250 rpm with half load, beside their nominal twins ``twin``.
- ``thd``: the point the THD is reported at (100 rpm, nominal torque).

``quick`` is the 5-scenario subset for tests and CI (shorter run: 0.6 s, from 0.35 s).

Two more sets, apart from the suite above (its scenarios and numbers stay as they are), for
the start-up, lock-loss and handover features (CtrlPars.startup, lock_recovery, handover):
- ``start``: starts from 24 rotor angles (every 15° e) at no load and with half load on the
  shaft from t = 0 (a hanging load: the rotor rolls back until torque is built), each at rest
  for 0.1 s, then 100 rpm forward (0.4 s);
- ``range`` (2.6 s): 0 -> 2000 rpm -> 0 at no load; half load up to the voltage limit (carrier
  off) and back; a reversal +500 -> −500 rpm under half load; a load step 0 -> half at the
  middle of the handover band; a provoked lock loss (the angle estimate turned by 180° at
  1.0 s, 50 rpm, half load).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from pirlhfi.sim import profiles
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.machine import load_limit_table, voltage_margin
from pirlhfi.sim.params import SimPars

FULL_TIMING = (0.85, 0.35)  # s: duration, settle_s
QUICK_TIMING = (0.6, 0.35)
STEADY_RPM = (0.0, 20.0, 50.0, 100.0, 250.0, 400.0, 500.0)
STEADY_LOAD = (0.0, 0.5, 1.0)  # per unit of T_n
ROBUST_RPM = (20.0, 100.0, 250.0)
THD_RPM = 100.0
START_ANGLES_DEG = tuple(float(a) for a in range(0, 360, 15))
START_SPEED = "ramp:0.1:0.3:0:100"  # rest for 0.1 s, then 100 rpm forward
START_TIMING = (0.4, 0.0)
RANGE_TIMING = (2.6, 0.0)
RANGE_TOP_RPM = 2000.0  # no-load ramp top (Table 1's no-load limit is about 2,200 rpm)
LIMIT_MARGIN_V = 0.5  # V of voltage headroom left at the top of the loaded ramp
UPSET_S = 1.0  # s: the provoked lock loss


@dataclass(frozen=True)
class Scenario:
    """One evaluation run of one motor (profiles in sim/profiles.py syntax)."""

    name: str
    group: str  # steady | dynamic | robust-R | robust-noise
    speed: str  # rpm (mechanical)
    load: str  # N·m
    R_s_factor: float = 1.0  # plant R_s / nominal
    noise_factor: float = 1.0  # plant sigma_i / nominal
    V_dc_factor: float = 1.0  # plant DC-link voltage / nominal (< 1: a sagging link)
    twin: str = ""  # name of the nominal scenario a robust one is compared with
    thd: bool = False  # the THD reporting point (100 rpm, nominal torque)
    event_s: float | None = None  # s: a load or speed step whose speed response is reported
    theta0_deg: float = 0.0  # ° e, the rotor's electrical angle at the start
    upset_s: float | None = None  # s: the controller's angle estimate is turned by upset_deg
    upset_deg: float = 180.0  # ° e of that upset (a provoked lock loss)

    @property
    def upset(self) -> tuple[float, float] | None:
        """(t in s, angle in rad) of the estimate upset (sim/loop.py upset_estimate), or None."""
        return None if self.upset_s is None else (self.upset_s, math.radians(self.upset_deg))


@dataclass(frozen=True)
class ScenarioSet:
    """Scenarios run together, with their common duration and settling time (s)."""

    scenarios: tuple[Scenario, ...]
    duration: float
    settle_s: float

    @property
    def names(self) -> list[str]:
        """Scenario names in order."""
        return [s.name for s in self.scenarios]


def windows(scenario: Scenario, settle_s: float, duration: float) -> list[tuple[float, float]]:
    """The scored span [settle_s, duration] (s) cut at every breakpoint of the scenario's speed
    and load profiles inside it: the windows in which the references hold or move linearly
    (a steady scenario is one window; a step or a ramp's end starts a new one)."""
    cuts = {t for spec in (scenario.speed, scenario.load) for t in profiles.parse(spec).times}
    inner = sorted(t for t in cuts if settle_s < t < duration)
    edges = [settle_s, *inner, duration]
    return list(itertools.pairwise(edges))


def plant_pars(pars: SimPars, scenario: Scenario) -> SimPars:
    """The pars the scenario's plant runs with: its R_s, noise and DC-link factors applied (the
    controller keeps the nominal model; the metrics use these, e.g. the true R_s)."""
    m = replace(pars.motor, R_s=pars.motor.R_s * scenario.R_s_factor)
    s = replace(pars.sensors, sigma_i=pars.sensors.sigma_i * scenario.noise_factor)
    inv = replace(pars.inverter, V_dc=pars.inverter.V_dc * scenario.V_dc_factor)
    return pars.with_changes(motor=m, sensors=s, inverter=inv)


def plant_overrides(pars: SimPars, scenarios: Sequence[Scenario]) -> dict[str, np.ndarray]:
    """Plant's per-motor overrides (R_s, sigma_i, V_dc) when motor k runs scenarios[k]."""
    return {
        "R_s": np.array([pars.motor.R_s * s.R_s_factor for s in scenarios]),
        "sigma_i": np.array([pars.sensors.sigma_i * s.noise_factor for s in scenarios]),
        "V_dc": np.array([pars.inverter.V_dc * s.V_dc_factor for s in scenarios]),
    }


def load_cap(pars: SimPars, rpm: float, vh_max: float) -> float:
    """Largest load (N·m) in [0, T_n] the voltage limit allows at rpm with V_h = vh_max
    (machine.load_limit_table, with its voltage headroom)."""
    grid, top = load_limit_table(pars, max(rpm, 1.0), vh_max)
    return float(np.interp(rpm, grid, top))


def _steady(name: str, rpm: float, load: float, group: str = "steady", **kw) -> Scenario:
    speed = f"ramp:0:0.15:0:{rpm:g}" if rpm > 0 else "0"
    lp = f"ramp:0.1:0.2:0:{load:.4g}" if load > 0 else "0"
    return Scenario(name, group, speed, lp, **kw)


def _name(rpm: float, pu: float) -> str:
    return f"{rpm:g}rpm_{round(100 * pu)}%Tn"


def full(pars: SimPars, ctrl: CtrlPars | None = None) -> ScenarioSet:
    """Every scenario of the evaluation (see the module docstring); loads capped for the V_h
    ceiling of ctrl (default CtrlPars())."""
    T_n = pars.motor.T_n
    vh_max = (ctrl or CtrlPars()).vh_max

    out: list[Scenario] = []
    for rpm in STEADY_RPM:
        cap = load_cap(pars, rpm, vh_max)
        for pu in STEADY_LOAD:
            load = min(pu * T_n, cap)
            thd = rpm == THD_RPM and pu == 1.0
            name = _name(rpm, load / T_n)
            if name not in {s.name for s in out}:  # two loads capped to the same point
                out.append(_steady(name, rpm, load, thd=thd))
    half = 0.5 * T_n
    out += [
        Scenario(
            "step_100-400rpm", "dynamic", "ramp:0:0.15:0:100,step:0.5:100:400",
            f"ramp:0.1:0.2:0:{min(half, load_cap(pars, 400.0, vh_max)):.4g}", event_s=0.5,
        ),
        Scenario(
            "ramp_0-500rpm", "dynamic", "ramp:0.35:0.75:0:500",
            f"{min(0.2 * T_n, load_cap(pars, 500.0, vh_max)):.4g}",
        ),
        Scenario(
            "loadstep_100rpm", "dynamic", "ramp:0:0.15:0:100",
            f"step:0.5:0:{min(T_n, load_cap(pars, 100.0, vh_max)):.4g}", event_s=0.5,
        ),
        Scenario(
            "loadramp_50rpm", "dynamic", "ramp:0:0.1:0:50",
            f"ramp:0.4:0.7:0:{min(T_n, load_cap(pars, 50.0, vh_max)):.4g}",
        ),
    ]  # fmt: skip
    out += _robust(pars, ROBUST_RPM, vh_max)
    return ScenarioSet(tuple(out), *FULL_TIMING)


def _robust(pars: SimPars, speeds, vh_max: float) -> list[Scenario]:
    out = []
    for rpm in speeds:
        load = min(0.5 * pars.motor.T_n, load_cap(pars, rpm, vh_max))
        twin = _name(rpm, load / pars.motor.T_n)
        out.append(_steady(f"{twin}_Rs+15%", rpm, load, "robust-R", R_s_factor=1.15, twin=twin))
        out.append(
            _steady(f"{twin}_noise×2", rpm, load, "robust-noise", noise_factor=2.0, twin=twin)
        )
    return out


def quick(pars: SimPars, ctrl: CtrlPars | None = None) -> ScenarioSet:
    """The short subset: 20 and 100 rpm at half load, the THD point, and 100 rpm with R_s +15 %
    and with noise ×2 (loads capped as in ``full``)."""
    T_n = pars.motor.T_n
    vh_max = (ctrl or CtrlPars()).vh_max
    out = [
        _steady(_name(20.0, 0.5), 20.0, 0.5 * T_n),
        _steady(_name(100.0, 0.5), 100.0, 0.5 * T_n),
        _steady(_name(100.0, 1.0), 100.0, min(T_n, load_cap(pars, 100.0, vh_max)), thd=True),
    ]
    out += _robust(pars, (100.0,), vh_max)
    return ScenarioSet(tuple(out), *QUICK_TIMING)


def _rpm(pars: SimPars, v_emf: float) -> float:
    """Mechanical rpm at which the back-EMF ψ_f ω_e is v_emf (V)."""
    return v_emf / pars.motor.psi_f / pars.motor.n_p * 60.0 / (2.0 * math.pi)


def voltage_limit_rpm(pars: SimPars, load: float, margin_v: float = LIMIT_MARGIN_V) -> float:
    """Largest speed (rpm, 10 rpm grid, at most RANGE_TOP_RPM) at which the steady state at
    i_d = 0 with load (N·m) and no carrier keeps margin_v of the linear voltage limit."""
    rpm = np.arange(0.0, RANGE_TOP_RPM + 1.0, 10.0)
    ok = voltage_margin(pars, rpm, load, 0.0) >= margin_v
    return float(rpm[ok].max()) if ok.any() else 0.0


def start(pars: SimPars, ctrl: CtrlPars | None = None) -> ScenarioSet:
    """The start set (see the module docstring): 24 angles × {no load, half load}."""
    vh_max = (ctrl or CtrlPars()).vh_max
    half = min(0.5 * pars.motor.T_n, load_cap(pars, 100.0, vh_max))
    out = []
    for load in (0.0, half):
        pu = round(100 * load / pars.motor.T_n)
        for a in START_ANGLES_DEG:
            out.append(
                Scenario(f"start_{a:g}deg_{pu}%Tn", "start", START_SPEED, f"{load:.4g}",
                         theta0_deg=a)
            )  # fmt: skip
    return ScenarioSet(tuple(out), *START_TIMING)


def speed_range(pars: SimPars, ctrl: CtrlPars | None = None) -> ScenarioSet:
    """The range set (see the module docstring); the handover band of ctrl (default
    CtrlPars()) sets the load step's speed."""
    cp = ctrl or CtrlPars()
    half = 0.5 * pars.motor.T_n
    top = voltage_limit_rpm(pars, half)
    x = _rpm(pars, 0.5 * (cp.emf_v_lo + cp.emf_v_hi))
    r = RANGE_TOP_RPM
    out = [
        Scenario(f"ramp_0-{r:g}rpm", "range", f"ramp:0.1:1.1:0:{r:g},ramp:1.4:2.4:{r:g}:0", "0"),
        Scenario(
            f"ramp_0-{top:g}rpm_50%Tn", "range",
            f"ramp:0.2:1.1:0:{top:g},ramp:1.4:2.3:{top:g}:0", f"ramp:0.05:0.15:0:{half:.4g}",
        ),
        Scenario(
            "reversal_500rpm_50%Tn", "range", "ramp:0.1:0.5:0:500,ramp:0.8:1.8:500:-500",
            f"ramp:0.05:0.15:0:{half:.4g}",
        ),
        Scenario(
            f"loadstep_{x:.0f}rpm", "range", f"ramp:0.1:0.4:0:{x:.1f}",
            f"step:1:0:{half:.4g}", event_s=1.0,
        ),
        Scenario(
            "lockloss_50rpm_50%Tn", "range", "ramp:0.1:0.2:0:50",
            f"ramp:0.05:0.15:0:{half:.4g}", upset_s=UPSET_S,
        ),
    ]  # fmt: skip
    return ScenarioSet(tuple(out), *RANGE_TIMING)


SET_NAMES = ("quick", "all", "start", "range")


def select(pars: SimPars, names: list[str] | None, ctrl: CtrlPars | None = None) -> ScenarioSet:
    """Scenarios by name (from the full suite and the quick subset), or one set name
    (SET_NAMES: "quick", the default, "all", "start", "range"); the set's duration and settle
    time are the quick subset's for "quick", the start or range set's for those, else the full
    suite's. ParameterError naming the unknown ones."""
    q, f = quick(pars, ctrl), full(pars, ctrl)
    if not names or names == ["quick"]:
        return q
    if names == ["all"]:
        return f
    if names == ["start"]:
        return start(pars, ctrl)
    if names == ["range"]:
        return speed_range(pars, ctrl)
    by_name = {s.name: s for s in f.scenarios + q.scenarios}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ParameterError(
            f"unknown scenario(s) {unknown}",
            hint="names: quick, all, start, range, " + ", ".join(by_name),
        )
    return ScenarioSet(tuple(by_name[n] for n in names), f.duration, f.settle_s)
