"""`pirlhfi bench sim`: plant + inverter + sensors motor-steps per second on one core.

For each batch size N the plant is built, warmed up, then stepped for about ``--seconds`` s
with fixed duties and load (the per-step work does not depend on the values). numba runs
single-threaded (no parallel loops). The import of the numba modules and the first call
(compile, or load from numba's cache) are timed separately. Targets of issue 2: >= 20 M
motor-steps/s at N = 1024 and >= 200 k/s at N = 1. The RK4 substep count trades speed for
accuracy, so N = 1024 is also measured at 1, 2 and 4 substeps.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

SIZES = (1, 16, 64, 256, 1024)
TARGETS = {1: 200e3, 1024: 20e6}  # motor-steps/s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--seconds per measurement, --preset."""
    parser.add_argument("--seconds", type=float, default=1.0, help="time per batch size (s)")
    parser.add_argument("--preset", default="table1", help="parameter preset (default table1)")


def _rate(pars, n: int, seconds: float) -> float:
    import numpy as np

    from pirlhfi.sim.plant import Plant

    plant = Plant(pars, n, seed=0)
    duty = np.tile([0.55, 0.48, 0.47], (n, 1))
    load = np.full(n, 1.0)
    for _ in range(300):  # warm-up; crosses a noise refill
        plant.step(duty, load)
    k, t0 = 0, time.perf_counter()
    batch = max(1, int(20000 / n))
    while time.perf_counter() - t0 < seconds:
        for _ in range(batch):
            plant.step(duty, load)
        k += batch
    return k * n / (time.perf_counter() - t0)


def run(args: argparse.Namespace) -> dict:
    """Measure and return the JSON-able result; ``meets_targets`` says whether every target was reached."""
    t0 = time.perf_counter()
    import numpy as np

    from pirlhfi.sim import presets
    from pirlhfi.sim.params import SimPars
    from pirlhfi.sim.plant import Plant

    t_import = time.perf_counter() - t0
    pars = SimPars.from_dict(presets.load(args.preset))
    t0 = time.perf_counter()
    Plant(pars, 1, seed=0).step(np.full((1, 3), 0.5), 0.0)
    t_first = time.perf_counter() - t0

    rates = {str(n): _rate(pars, n, args.seconds) for n in SIZES}
    by_substeps = {}
    for s in (1, 2, 4):
        p = replace(pars, timing=replace(pars.timing, n_substeps=s))
        by_substeps[str(s)] = _rate(p, 1024, args.seconds / 2)
    checks = {
        str(n): {"target": target, "measured": rates[str(n)], "ratio": rates[str(n)] / target}
        for n, target in TARGETS.items()
    }
    return {
        "bench": "sim",
        "preset": args.preset,
        "n_substeps": pars.timing.n_substeps,
        "threads": 1,
        "import_s": t_import,
        "first_call_s": t_first,
        "motor_steps_per_s": rates,
        "motor_steps_per_s_n1024_by_substeps": by_substeps,
        "targets": checks,
        "meets_targets": all(c["ratio"] >= 1.0 for c in checks.values()),
    }
