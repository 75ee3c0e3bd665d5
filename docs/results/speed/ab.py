"""Before/after speed of two checkouts of pirlhfi with one timing harness: ab.json here.

    python docs/results/speed/ab.py BEFORE_TREE AFTER_TREE [--rounds 3] [--seconds 1.5]

Each tree is measured by its own ``.venv/bin/python`` (so each imports its own pirlhfi), in
turns (before, after, before, ...), ``--rounds`` times; every figure is the fastest 2 ms run
(wall clock, one thread) over all rounds, with the load averages of the rounds. numba's cache
and Python's bytecode go to a temporary folder, not into the trees. Measured, with
the public APIs both trees share: Plant.step at N = 1 and 1024 (the tree's default substeps,
and 4 substeps for like for like), Runner.advance of the golden closed loop (record=False,
blocks of 19 ticks, N = 1024; record=True, 10-tick blocks, N = 64) and ctrl.step_all alone at
N = 1024 on constant ADC codes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

MEASURE = r"""
import json, math, os, time
from dataclasses import replace
import numpy as np
from pirlhfi.sim import loop
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

SECONDS = float(os.environ["AB_SECONDS"])
pars = SimPars()

def best(run, steps):
    t_end, b, k = time.perf_counter() + SECONDS, math.inf, 0
    while k < 5 or time.perf_counter() < t_end:
        t0 = time.perf_counter(); run(); b = min(b, time.perf_counter() - t0); k += 1
    return steps / b

def reps_for(f):
    t0 = time.perf_counter(); f(); return max(1, int(0.002 / max(time.perf_counter() - t0, 1e-7)))

def plant(n, p=pars):
    pl = Plant(p, n, seed=0)
    duty, load = np.tile([0.55, 0.48, 0.47], (n, 1)), np.full(n, 1.0)
    for _ in range(300):
        pl.step(duty, load)
    r = reps_for(lambda: pl.step(duty, load))
    def run():
        for _ in range(r):
            pl.step(duty, load)
    return best(run, r * n)

def closed(n, block, record):
    rn = loop.Runner(pars, loop.golden(pars, CtrlPars(), n), seed=0)
    rn.reset(); rn.advance(200, 100.0, 5.0, record=False)
    r = reps_for(lambda: rn.advance(block, 100.0, 5.0, record=record))
    def run():
        for _ in range(r):
            rn.advance(block, 100.0, 5.0, record=record)
    return best(run, r * block * n)

def controller(n):
    cfgs = build_cfgs(CtrlPars(), pars, n)
    st = np.zeros(n, dtype=ctrl.ctrl_state_t); status = np.zeros(n, dtype=np.int32)
    ctrl.init_all(st, cfgs, mlp.EMPTY, status)
    ins = np.zeros(n, dtype=ctrl.ctrl_in_t)
    ins["adc"] = np.random.default_rng(0).integers(2000, 2100, (n, 3))
    outs = np.zeros(n, dtype=ctrl.ctrl_out_t)
    ctrl.step_all(st, cfgs, mlp.EMPTY, ins, outs)
    def run():
        for _ in range(20):
            ctrl.step_all(st, cfgs, mlp.EMPTY, ins, outs)
    return best(run, 20 * n)

four = replace(pars, timing=replace(pars.timing, n_substeps=4))
out = {
    "n_substeps_default": pars.timing.n_substeps,
    "plant_n1": plant(1),
    "plant_n1024": plant(1024),
    "plant_n1024_4_substeps": plant(1024, four),
    "closed_loop_n1024": closed(1024, 19, False),
    "closed_loop_recorded_10_ticks_n64": closed(64, 10, True),
    "controller_alone_n1024": controller(1024),
    "loadavg": list(os.getloadavg()),
}
print(json.dumps(out))
"""


def measure(tree: Path, seconds: float, side: str) -> dict:
    """One round of every figure with the tree's own interpreter (numba's cache and Python's
    bytecode kept out of the tree)."""
    cache = Path(tempfile.gettempdir()) / "pirlhfi-ab-cache" / side
    env = dict(os.environ, AB_SECONDS=str(seconds), NUMBA_NUM_THREADS="1",
               NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")  # fmt: skip
    py = tree / ".venv" / "bin" / "python"
    res = subprocess.run([str(py), "-c", MEASURE], cwd=tree, env=env, capture_output=True,
                         text=True, check=True)  # fmt: skip
    return json.loads(res.stdout.strip().splitlines()[-1])


def git_head(tree: Path) -> str:
    return subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=1.5, help="per figure and round")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("ab.json"))
    a = ap.parse_args()
    rounds = {"before": [], "after": []}
    for _ in range(a.rounds):
        for side in ("before", "after"):
            rounds[side].append(measure(getattr(a, side), a.seconds, side))
    result = {"harness": "fastest 2 ms run, wall clock, one thread; rounds alternate"}
    for side, rs in rounds.items():
        keys = [k for k in rs[0] if k not in ("loadavg", "n_substeps_default")]
        top = {k: max(r[k] for r in rs) for k in keys}
        result[side] = {
            "commit": git_head(getattr(a, side)),
            "n_substeps_default": rs[0]["n_substeps_default"],
            "motor_steps_per_s": top,
            "loadavg_per_round": [r["loadavg"] for r in rs],
        }
    b, f = result["before"]["motor_steps_per_s"], result["after"]["motor_steps_per_s"]
    result["speedup"] = {k: f[k] / b[k] for k in b}
    a.out.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    print(json.dumps(result["speedup"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
