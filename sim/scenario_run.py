"""Scenarios driving the closed loop: the one way a scenario (sim/scenarios.py) is run.

``ScenarioRun(pars, controller, scenarios, duration, seed)``: motor k of the controller runs
scenarios[k]: its plant factors (R_s, noise, DC link: scenarios.plant_overrides), its start angle
(theta0_deg: the plant's electrical angle at reset), its speed reference (rpm) and load (N·m)
profiles sampled every tick, and its estimate upset (upset_s, upset_deg: the controller's angle
estimate turned, loop.upset_estimate) applied before the first tick of the 1 ms slow-task step
nearest to upset_s (tick ``upset_tick``). ``advance(n)`` runs the next n ticks (the amplitude
command of policy "external" given per call), ``drive()`` all that remain.

The evaluation (train/evaluate.py), SIL (verify/sil.py), the inputs recorded for PIL
(verify/pil_isr.py, verify/pil_isr_actor.py) and the start-up checks all run scenarios through
it, so each sees the same inputs tick for tick.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from pirlhfi.sim import loop, profiles
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.scenarios import Scenario, plant_overrides

__all__ = ["ScenarioRun", "upset_tick"]


def upset_tick(pars: SimPars, scenario: Scenario) -> int | None:
    """The tick before which the scenario's estimate upset is applied: the start of the slow
    step nearest to upset_s (None: no upset)."""
    if scenario.upset_s is None:
        return None
    t = pars.timing
    return t.n_slow * round(scenario.upset_s / (t.T_s * t.n_slow))


class ScenarioRun:
    """len(scenarios) motors of ``controller`` (a sim/loop.py Controller of that many motors),
    each running its scenario for ``duration`` s from a reset plant; see the module docstring.
    ``n_ticks``: the ticks of the run (round(duration / T_s)); ``runner``: the loop.Runner
    (its ``k`` is the next tick); ``w_ref`` / ``load``: (n_ticks, n) profiles, rpm and N·m."""

    def __init__(
        self,
        pars: SimPars,
        controller: loop.Controller,
        scenarios: Sequence[Scenario],
        duration: float,
        seed: int = 0,
        parallel: bool = False,
    ) -> None:
        scenarios = tuple(scenarios)
        if len(scenarios) != controller.n:
            raise ParameterError(
                f"scenario run: {len(scenarios)} scenarios for a controller of {controller.n} motors"
            )
        if not (math.isfinite(duration) and duration > 0):
            raise ParameterError(f"scenario run: duration must be > 0 s, got {duration}")
        self.pars = pars
        self.scenarios = scenarios
        T_s = pars.timing.T_s
        self.n_ticks = round(duration / T_s)
        t = np.arange(self.n_ticks) * T_s
        self.w_ref = np.stack([profiles.parse(s.speed).at(t) for s in scenarios], axis=1)
        self.load = np.stack([profiles.parse(s.load).at(t) for s in scenarios], axis=1)
        self.upsets: dict[int, list[tuple[int, float]]] = {}  # tick -> [(motor, angle rad)]
        for j, s in enumerate(scenarios):
            k = upset_tick(pars, s)
            if k is not None:
                self.upsets.setdefault(k, []).append((j, s.upset[1]))
        self.runner = loop.Runner(
            pars, controller, seed, plant_overrides(pars, scenarios), parallel
        )
        self.runner.reset(theta_e=np.radians([s.theta0_deg for s in scenarios]))

    @property
    def controller(self) -> loop.Controller:
        """The controller in the loop."""
        return self.runner.controller

    @property
    def remaining(self) -> int:
        """Ticks not yet run."""
        return self.n_ticks - self.runner.k

    def advance(self, n_ticks: int, vh_cmd=0.0, record: bool = True) -> dict | None:
        """The next n_ticks ticks (at most ``remaining``) with the scenarios' profiles, each
        upset applied before its tick; vh_cmd (V, scalar or (n,)): the external amplitude
        command. Returns the block's trace (loop.Runner.advance) or None when not record."""
        k0 = self.runner.k
        k1 = k0 + int(n_ticks)
        if not (k0 < k1 <= self.n_ticks):
            raise ParameterError(
                f"scenario run: {n_ticks} ticks from tick {k0} leave the run's {self.n_ticks}"
            )
        cuts = sorted({k0, k1, *(k for k in self.upsets if k0 < k < k1)})
        parts = []
        for a, b in itertools.pairwise(cuts):
            for j, angle in self.upsets.get(a, []):
                loop.upset_estimate(self.controller, np.arange(self.runner.n) == j, angle)
            parts.append(
                self.runner.advance(b - a, self.w_ref[a:b], self.load[a:b], vh_cmd, record)
            )
        return loop.concat(parts) if record else None

    def drive(self, record: bool = True, progress: bool = False, desc: str = "closed loop"):
        """Every remaining tick in 0.1 s blocks (tqdm when progress); the trace or None."""
        chunk = 1000
        blocks = range(self.runner.k, self.n_ticks, chunk)
        if progress:
            from tqdm import tqdm

            T_s = self.pars.timing.T_s
            blocks = tqdm(blocks, desc=desc, unit="ms", unit_scale=chunk * T_s * 1e3)
        parts = [self.advance(min(chunk, self.n_ticks - k), 0.0, record) for k in blocks]
        return loop.concat(parts) if record else None
