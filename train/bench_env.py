"""`pirlhfi bench env`: environment transitions (1 ms actions) per second on one core.

For N = 16 and 64 motors the vector environment is reset, warmed up over an episode boundary
(so autoreset is inside the warm-up too) and stepped for about ``--seconds`` s with random
actions. Everything in a step counts: ten controller + plant ticks, the reward, the
observation, autoresets. The numba import and the first reset + step (compile or cache load)
are timed separately. Target of issue 4: >= 20 k transitions/s at N = 64.
"""

from __future__ import annotations

import argparse
import time

SIZES = (16, 64)
TARGET = {64: 20e3}  # transitions/s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--seconds per measurement."""
    parser.add_argument("--seconds", type=float, default=2.0, help="time per batch size (s)")


def _rate(n: int, seconds: float) -> float:
    import numpy as np

    from pirlhfi.train.env import EnvConfig, HfiAmplitudeVecEnv

    env = HfiAmplitudeVecEnv(n, EnvConfig(n_steps=100))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-env.dv_max, env.dv_max, (256, n, 1))
    for k in range(120):  # crosses an autoreset
        env.step(actions[k % 256])
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(50):
            env.step(actions[k % 256])
            k += 1
    return k * n / (time.perf_counter() - t0)


def run(args: argparse.Namespace) -> dict:
    """Measure and return the JSON-able result; ``meets_targets`` says whether the target was reached."""
    t0 = time.perf_counter()
    import numpy as np

    from pirlhfi.train.env import HfiAmplitudeVecEnv

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    env = HfiAmplitudeVecEnv(1)
    env.reset(seed=0)
    env.step(np.zeros((1, 1)))
    t_first = time.perf_counter() - t0
    rates = {str(n): _rate(n, args.seconds) for n in SIZES}
    checks = {
        str(n): {"target": t, "measured": rates[str(n)], "ratio": rates[str(n)] / t}
        for n, t in TARGET.items()
    }
    return {
        "bench": "env",
        "threads": 1,
        "import_s": t_import,
        "first_call_s": t_first,
        "transitions_per_s": rates,
        "targets": checks,
        "meets_targets": all(c["ratio"] >= 1.0 for c in checks.values()),
    }
