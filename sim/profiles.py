"""Reference and load profiles of time: constant, step, ramp and sequences of them.

A profile is a list of breakpoints (t_i, v_i) with t non-decreasing, linear between
breakpoints, held before the first and after the last; two breakpoints at the same time are a
jump (from that instant on the later value holds). Units are the caller's: speed references in
rpm (mechanical), load torques in N·m, times in s.

String syntax (``parse``), for the CLI:
- ``"8"``                    constant 8
- ``"step:T0:A:B"``          A before T0, B from T0 on             e.g. ``step:0.1:0:8``
- ``"ramp:T0:T1:A:B"``       A until T0, linear to B at T1, then B e.g. ``ramp:0.05:0.25:0:10``
- ``"pwl:T0:V0:T1:V1:..."``  the breakpoints themselves
- a sequence: steps and ramps joined by ``,``, later ones starting at or after the previous
  one's end; each part starts from its own A at its T0 (a jump if that differs from where the
  previous part ended), e.g. ``ramp:0:0.1:0:300,step:0.2:300:100,ramp:0.25:0.3:100:500``.
``Profile.spec()`` gives the ``pwl:`` form, which ``parse`` reads back to the same profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pirlhfi.sim.errors import ParameterError


@dataclass(frozen=True)
class Profile:
    """Piecewise-linear function of time given by breakpoints (see the module docstring)."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values) or not self.times:
            raise ParameterError("profile: need as many times as values, at least one")
        if not all(math.isfinite(x) for x in self.times + self.values):
            raise ParameterError(f"profile: times and values must be finite, got {self.spec()}")
        if any(b < a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ParameterError(f"profile: times must not decrease, got {self.times}")

    def at(self, t) -> np.ndarray:
        """Value at time(s) t in s (scalar or array), as a float64 array of t's shape."""
        tt = np.asarray(t, dtype=np.float64)
        ts, vs = np.array(self.times), np.array(self.values)
        idx = np.searchsorted(ts, tt, side="right")  # breakpoints at or before t
        lo = np.clip(idx - 1, 0, len(ts) - 1)
        hi = np.clip(idx, 0, len(ts) - 1)
        span = ts[hi] - ts[lo]
        frac = np.where(span > 0, (tt - ts[lo]) / np.where(span > 0, span, 1.0), 0.0)
        return vs[lo] + (vs[hi] - vs[lo]) * np.clip(frac, 0.0, 1.0)

    def spec(self) -> str:
        """The ``pwl:`` string of this profile (``parse(p.spec()) == p``)."""
        return "pwl:" + ":".join(
            f"{t!r}:{v!r}" for t, v in zip(self.times, self.values, strict=True)
        )

    @property
    def end(self) -> float:
        """Time of the last breakpoint in s."""
        return self.times[-1]


def constant(value: float) -> Profile:
    """The same value at all times."""
    return Profile((0.0,), (float(value),))


def step(t0: float, before: float, after: float) -> Profile:
    """``before`` until t0, ``after`` from t0 on."""
    return Profile((float(t0), float(t0)), (float(before), float(after)))


def ramp(t0: float, t1: float, start: float, end: float) -> Profile:
    """``start`` until t0, linear to ``end`` at t1 (t1 > t0), ``end`` after."""
    if not t1 > t0:
        raise ParameterError(f"profile ramp: need t1 > t0, got t0={t0}, t1={t1}")
    return Profile((float(t0), float(t1)), (float(start), float(end)))


def sequence(parts: list[Profile]) -> Profile:
    """Concatenate profiles in time: each part must start at or after the previous one ends;
    between parts the previous end value holds until the next part's first breakpoint."""
    times: list[float] = []
    values: list[float] = []
    for p in parts:
        if times and p.times[0] < times[-1]:
            raise ParameterError(
                f"profile sequence: a part starts at {p.times[0]} s, before the previous one "
                f"ends at {times[-1]} s"
            )
        if times and p.times[0] > times[-1]:
            times.append(p.times[0])
            values.append(values[-1])
        times += p.times
        values += p.values
    return Profile(tuple(times), tuple(values))


def _numbers(fields: list[str], spec: str) -> list[float]:
    try:
        return [float(x) for x in fields]
    except ValueError as e:
        raise ParameterError(f"profile {spec!r}: not a number ({e})", hint=_HINT) from e


_HINT = "profiles: '8', 'step:T0:A:B', 'ramp:T0:T1:A:B', 'pwl:T0:V0:T1:V1...', parts joined by ','"


def _parse_part(part: str, spec: str) -> Profile:
    kind, *rest = part.strip().split(":")
    args = _numbers(rest, spec)
    if kind == "step" and len(args) == 3:
        return step(*args)
    if kind == "ramp" and len(args) == 4:
        return ramp(*args)
    if kind == "pwl" and args and len(args) % 2 == 0:
        return Profile(tuple(args[0::2]), tuple(args[1::2]))
    raise ParameterError(f"profile {spec!r}: cannot read {part!r}", hint=_HINT)


def parse(spec: str) -> Profile:
    """Build a profile from its string (see the module docstring); ParameterError if bad."""
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError(f"profile: expected a non-empty string, got {spec!r}", hint=_HINT)
    if ":" not in spec:
        (value,) = _numbers([spec], spec)
        return constant(value)
    return sequence([_parse_part(p, spec) for p in spec.split(",")])


EVENTS = (1, 3)  # steps or ramps per random profile: uniform from ... to ... (inclusive)


def _random_levels(
    rng: np.random.Generator,
    duration: float,
    lo: float,
    hi: float,
    ramp_in: float = 0.0,
    events: tuple[int, int] = EVENTS,
) -> Profile:
    """A random mix of steps and ramps within [lo, hi] over [0, duration]; ramp_in > 0 (s):
    the first level is reached by a ramp from 0 over ramp_in instead of a step at t = 0; the
    number of later steps or ramps uniform in events (min, max)."""
    n_events = int(rng.integers(events[0], events[1] + 1))
    starts = np.sort(rng.uniform(0.0, duration, n_events))
    level = float(rng.uniform(lo, hi))
    parts = [constant(level) if ramp_in <= 0 else ramp(0.0, ramp_in, 0.0, level)]
    t_free = max(ramp_in, 0.0)
    for t0 in starts:
        t0 = max(float(t0), t_free)
        new = float(rng.uniform(lo, hi))
        if rng.random() < 0.5:
            parts.append(step(t0, level, new))
            t_free = t0
        else:
            t1 = min(t0 + float(rng.uniform(0.02, 0.3)) * duration, duration)
            if t1 <= t0:
                continue
            parts.append(ramp(t0, t1, level, new))
            t_free = t1
        level = new
    return sequence(parts)


def random_speed_profile(
    rng: np.random.Generator,
    duration: float,
    max_rpm: float = 500.0,
    ramp_in: float = 0.0,
    events: tuple[int, int] = EVENTS,
):
    """Seeded random speed reference in rpm over [0, duration] s: a start level (stepped to at
    t = 0, or ramped to from 0 over ramp_in s) and events (min, max; 1-3) steps or ramps, every
    level uniform in [0, max_rpm]."""
    return _random_levels(rng, duration, 0.0, max_rpm, ramp_in, events)


def random_load_profile(
    rng: np.random.Generator,
    duration: float,
    T_max: float,
    ramp_in: float = 0.0,
    events: tuple[int, int] = EVENTS,
):
    """Seeded random load torque in N·m over [0, duration] s: a start level (as for the speed)
    and events (1-3) steps or ramps, every level uniform in [0, T_max]."""
    return _random_levels(rng, duration, 0.0, T_max, ramp_in, events)


def random_episode(
    rng: np.random.Generator,
    t: np.ndarray,
    max_rpm: float,
    rpm_grid,
    load_top,
    ramp_in: tuple[float, float] | None = None,
    events: tuple[int, int] = EVENTS,
) -> tuple[Profile, Profile]:
    """The (speed, load) profiles of one training episode sampled at the times t (s, from 0;
    the episode lasts one sample past the last): a random speed reference (rpm) up to max_rpm,
    then a random load (N·m) up to the largest load the table (rpm_grid -> load_top,
    machine.load_limit_table) allows at the speed reference's top over t. ramp_in (s, lo, hi):
    both reach their first level by a ramp from 0 over a time uniform in [lo, hi] (the load's
    drawn apart) instead of a step at t = 0 (None: the step). events: the (min, max) number of
    later steps or ramps of each."""  # fmt: skip
    duration = float(t[-1] + (t[1] - t[0]))
    r_speed = 0.0 if ramp_in is None else float(rng.uniform(*ramp_in))
    speed = random_speed_profile(rng, duration, max_rpm, r_speed, events)
    top = float(np.interp(np.max(speed.at(t)), rpm_grid, load_top))
    r_load = 0.0 if ramp_in is None else float(rng.uniform(*ramp_in))
    return speed, random_load_profile(rng, duration, top, r_load, events)
