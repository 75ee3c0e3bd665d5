"""Same seed and config, same numbers whatever the CPU-feature settings (README
"Reproducibility").

One small experiment runs in two subprocesses under different settings, standing in for two
x86-64 machines: this host as it is (numba compiles for the host CPU, with FMA where it has
it; torch and MKL choose their kernels by the CPU), and a machine without FMA and AVX2 for
numba (``NUMBA_CPU_NAME=generic``), torch asked for its plain kernels (``ATEN_CPU_CAPABILITY``)
and MKL for its AVX2 branch (``MKL_CBWR``); pirlhfi's import overrides the last two. The experiment: the training environment of 2 motors
stepped 40 actions by a fixed action sequence (plant, golden controller, reward), then 30 TD3
updates of a Learner on seeded batches. Each subprocess prints the sha256 of the env's
observations, rewards and full state (the plant's float64 state is in it) and of the actor's
weights; they must agree. Without pirlhfi's fix (the plant's FMA contraction, torch's and MKL's
CPU-chosen kernels) both hashes differ between these settings. A probe, a*b + c with numba's
contraction on, shows the two settings really compile different code where the host has FMA.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import llvmlite.binding as ll

EXPERIMENT = r"""
import pirlhfi  # first, as the command line imports it
import hashlib, json
import numba, numpy as np, torch
from pirlhfi import config
from pirlhfi.train.ddpg import DDPGConfig, Learner, env_contract, numerics

def feed(h, x):
    if isinstance(x, dict):
        for k in sorted(x):
            h.update(k.encode())
            feed(h, x[k])
    elif isinstance(x, np.ndarray):
        h.update(x.tobytes())
    else:
        h.update(repr(x).encode())

@numba.njit(fastmath={"contract"})
def probe(a, b, c):
    return a * b + c

envs = config.load("quick").make_env("pirl", 2)
obs, _ = envs.reset(seed=3)
h_env = hashlib.sha256(obs.tobytes())
for i in range(40):
    act = np.full((2, 1), 0.1 * np.sin(0.3 * i), dtype=np.float32)
    obs, rew, term, trunc, _ = envs.step(act)
    h_env.update(obs.tobytes())
    h_env.update(np.asarray(rew, dtype=np.float64).tobytes())
feed(h_env, envs.get_state())
torch.set_num_threads(1)
torch.manual_seed(0)
cfg = DDPGConfig()
learner = Learner(cfg, env_contract(envs, cfg.hidden))
g = torch.Generator().manual_seed(1)
for _ in range(30):
    b = {
        "obs": torch.randn(128, 6, generator=g) * learner.obs_scale,
        "action": torch.rand(128, 1, generator=g) - 0.5,
        "reward": torch.randn(128, 1, generator=g),
        "next_obs": torch.randn(128, 6, generator=g) * learner.obs_scale,
        "terminated": (torch.rand(128, 1, generator=g) < 0.1).float(),
    }
    learner.update(b, g)
h_actor = hashlib.sha256()
feed(h_actor, {k: v.numpy() for k, v in learner.actor.state_dict().items()})
print(json.dumps({
    "env": h_env.hexdigest(), "actor": h_actor.hexdigest(),
    "probe": probe(1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0), "numerics": numerics(),
}))
"""

# two machines' worth of CPU-feature settings (the host's own choice: none set)
HOST: dict[str, str] = {}
OTHER = {"NUMBA_CPU_NAME": "generic", "ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "AVX2"}


def _run(settings: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CPU", "MKL_"))}
    env.pop("ATEN_CPU_CAPABILITY", None)
    r = subprocess.run(
        [sys.executable, "-c", EXPERIMENT],
        env=env | settings,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_two_cpu_settings_give_the_same_env_and_actor_hashes() -> None:
    host, other = _run(HOST), _run(OTHER)
    assert other["numerics"]["numba_cpu"] == "generic"
    assert host["numerics"]["numba_cpu"] == f"host ({ll.get_host_cpu_name()})"
    if "+fma" in ll.get_host_cpu_features().flatten().split(","):
        # the settings compile different code: contracted on the host, not for generic
        assert host["probe"] == -(2.0**-60) and other["probe"] == 0.0
    assert host["env"] == other["env"]
    assert host["actor"] == other["actor"]
