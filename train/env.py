"""The HFI-amplitude environment: N motors (plant + golden controller) as one gymnasium VectorEnv.

One step is one 1 ms action (``timing.n_slow`` = 10 controller ticks of 100 µs). An episode is
``n_steps`` = 800 steps (0.8 s; the paper's 300 in the paper preset), unless the observer loses
lock.

- **Action**: the controller's amplitude command (CtrlPars.vh_command, the attribute
  ``command``), quantized (Q10 V) into its external input and read by its 1 ms task on the
  first tick of the step:
  - "delta" (the paper's, the paper preset): ΔV_h in [−dv_max, dv_max] V per step, dv_max =
    0.25 V (the paper's exploration σ is 0.2 V; 0.25 V crosses the 0.5-4 V range in 14 steps
    of 300); the controller applies V_h = clip(V_h + ΔV_h, 0.5 V, 4 V) (eq. 9);
  - "target" (the default): the target V_h as an offset from the centre of [vh_min, vh_max], within ± half
    its width (the action bound ``dv_max`` is then 1.75 V at the defaults); the controller moves
    V_h toward it by at most CtrlPars.vh_slew (0.25 V) per step (sim/fw_ref/vh_law.py);
  - "schedule": a correction to the target of the schedule V_a + V_i min(|i_q|/I_n, 1) − V_w
    min(|w|/w_n, 1) (CtrlPars heur_va/vi/vw, e.g. pirlhfi headroom's fit) within ±dv_max
    (0.25 V: a correction stays near the tuned schedule; the quick preset's oracle amplitudes
    are within 0.25 V of its fit at the nominal points), approached like a target: action 0
    is the schedule.
- **Observation** eq. (6) [i_d, i_q, ω_e, T_e, T_L] (A, A, rad/s electrical, N·m, N·m) and, with
  ``obs="paper+vh"`` (the default), V_h (V): exactly the controller's int16 obs vector
  (block means of its measured currents, estimated speed and torque; its load-torque observer;
  its V_h) times the LSBs of formats.OBS_LSB, float32 — never the plant's true state, so the
  embedded actor sees the same numbers. The default includes V_h because without it the state
  is not Markov, as measured (64 motors × 400 steps, random actions, seed 2): a quadratic fit
  recovers V_h from the five paper entries with R² = 0.04 only, and the step cost J is
  explained with R² = 0.40 from six entries against 0.28 from five. ``obs="paper"`` is the
  paper's 5-entry state for the ablation.
  ``obs_mean``/``obs_scale`` (SI) center and scale each entry over the training distribution.
- **Episode start**: the rotor at rest, currents zero, true angle uniform within
  ±theta0_deg (10° e; up to 180°, any angle, for a controller with CtrlPars.startup on, which
  finds it by its start-up pulses; with startup off beyond 90° the HF signal locks at θ + π)
  of the controller's initial estimate 0, V_h uniform in [vh0_min, vh0_max] (default the
  controller's clip range, 0.5-4 V; the controller's per-motor initial amplitude), speed reference and load from
  sim/profiles.py's seeded random draws over the episode (speed levels 0-500 rpm, load levels
  0..T_max, each a start level and env.events, default 0-1, steps or ramps), T_max the largest load in [0, T_n] that
  the 48 V limit allows at the profile's top speed (machine.voltage_margin >= HEADROOM_V = 2 V
  with V_h = 4 V: the current loop needs dynamic headroom; with less, fixed 2 V loses lock).
  Optional per-episode randomization (``EnvConfig.rand_*``): R_s and L_d, L_q uniform within
  ±rand_R, ±rand_L of nominal, noise σ_i uniform in [1, 1 + rand_noise] × nominal. The
  controller always keeps the nominal model.
- **Controller**: the given CtrlPars (RunConfig.ctrl), by default the paper's setup
  (ctrl_pars.paper_setup: no start-up pulses, no lock-loss recovery, no handover).
- **Back-EMF handover** (CtrlPars.handover, off in the pipeline presets, the paper's setup):
  above the handover band the controller steers by its back-EMF observer and applies the
  carrier V_h (1 − blend), blend the handover weight of its |ω̂| (0 below emf_v_lo, 1 above
  emf_v_hi, sim/fw_ref/handover.py). The action still moves the policy's V_h (observation
  entry 6 is that V_h, not the applied one); the agent sees the blend only through ω_e, and in
  the EMF region its action changes nothing (no carrier, so no carrier cost in the reward; the
  trace's V_h is the applied amplitude).
- **Reward**: train/reward.py, computed from the step's ticks (true θ_e, T_e, currents for J;
  the controller's own signals for the residual). Every term is in ``infos``.
- **Lock loss**: |θ_e − θ̂_e| > lock_deg (45° e) on any tick of a step terminates the episode
  (not while the start-up pulses run: the estimate is the prior until they end);
  that step's reward is reward.lock_penalty = r_min / (1 − γ) = −200 at γ = 0.9 (never better
  than staying in the episode). Truncation after n_steps (bootstrap on truncation, not termination).
- **Autoreset**: ``AutoresetMode.SAME_STEP``: an ended episode's motor restarts in the same
  step; ``infos["final_obs"][i]`` (where ``infos["_final_obs"][i]``) is its last observation.
- **Seeding**: ``reset(seed=s)`` seeds the env's one numpy Generator and, from it, the plant's
  noise streams; ``reset()`` continues both, so reset(seed=s), reset(), … is reproducible.
  ``get_state``/``set_state``: everything needed to continue exactly (for the trainer's
  checkpoint), as JSON-able values and numpy arrays.

No Python loop over motors in ``step`` except drawing the profiles of restarting motors.
The reward weights (reward.RewardPars) were measured on this environment at V_h = 2 V (their
values and the measurement are in reward.py).

Restarts use the Runner's partial reset (``reset(mask=...)``: the other motors' plant,
controller and noise streams run on untouched) and Plant.set_motor_pars; get_state/set_state
wrap Runner.get_state/set_state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pirlhfi.sim import loop, profiles
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref.ctrl import DETECT
from pirlhfi.sim.fw_ref.formats import OBS_LSB, Q_V
from pirlhfi.sim.machine import load_limit_table
from pirlhfi.sim.metrics import position_error
from pirlhfi.sim.params import SimPars
from pirlhfi.train import reward as rw

OBS_MODES = {"paper": 5, "paper+vh": 6}
START_MODES = {"ramp": (0.03, 0.15), "step": None}  # ramp-in time range (s) of each start
# Centre and scale per observation entry (SI units): mean and standard deviation measured over
# 600 steps × 64 motors of the training distribution under random actions (seed 1), rounded;
# V_h: the centre and spread of its 0.5-4 V range (the env follows the controller's range).
OBS_MEAN = np.array([0.0, 24.0, 70.0, 4.3, 3.8, 2.25], dtype=np.float32)
OBS_SCALE = np.array([1.0, 15.0, 90.0, 2.7, 2.4, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class EnvConfig:
    """Episode, action and randomization settings (SI units; see the module docstring)."""

    obs: str = "paper+vh"  # "paper" (eq. 6) or "paper+vh"
    dv_max: float = 0.25  # V, the action bound of "delta" (per 1 ms step) and "schedule"
    n_steps: int = 800  # steps per episode (0.8 s; the paper's 0.3 s in the paper preset)
    max_rpm: float = 500.0  # top of the speed-reference draws, mechanical rpm
    vh0_min: float | None = None  # V, initial V_h drawn uniform in [vh0_min, vh0_max];
    vh0_max: float | None = None  # None: the controller's clip range [vh_min, vh_max]
    theta0_deg: float = 10.0  # ° e, initial angle error bound (uniform, up to 180)
    start: str = "ramp"  # how an episode's speed and load reach their first levels: "ramp"
    # (from 0 over 30-150 ms, as a drive starts and as the evaluation scenarios do) or "step"
    # (at t = 0, the first design: every standstill state then precedes a large transient)
    events: tuple[int, int] = (0, 1)  # later steps or ramps of the speed and of the load per
    # episode: uniform from events[0] to events[1] (inclusive); mostly steady operating points
    # as a drive has them and the evaluation scores them (profiles.EVENTS = 1-3: the first
    # design's, in the paper preset)
    lock_deg: float = 45.0  # ° e, |θ_err| above this ends the episode (lock loss)
    rand_R: float = 0.0  # relative half-width of the per-episode R_s draw
    rand_L: float = 0.0  # relative half-width of the L_d, L_q draws (< 0.2: L_d stays < L_q)
    rand_noise: float = 0.0  # σ_i drawn in [1, 1 + rand_noise] × nominal
    reward: rw.RewardPars = field(default_factory=rw.RewardPars)

    def __post_init__(self) -> None:
        if self.obs not in OBS_MODES:
            raise ParameterError(f"env.obs: {self.obs!r} unknown; allowed {sorted(OBS_MODES)}")
        if not (math.isfinite(self.dv_max) and 0 < self.dv_max <= 4.0):
            raise ParameterError(f"env.dv_max: must be in (0, 4] V, got {self.dv_max!r}")
        if not (isinstance(self.n_steps, int) and self.n_steps >= 1):
            raise ParameterError(f"env.n_steps: must be an integer >= 1, got {self.n_steps!r}")
        if not 0 < self.max_rpm <= 3000:
            raise ParameterError(f"env.max_rpm: must be in (0, 3000], got {self.max_rpm!r}")
        if self.start not in START_MODES:
            raise ParameterError(f"env.start: {self.start!r} unknown; allowed {list(START_MODES)}")
        ev = self.events
        if not (len(ev) == 2 and all(isinstance(e, int) for e in ev) and 0 <= ev[0] <= ev[1]):
            raise ParameterError(f"env.events: two integers 0 <= min <= max, got {ev!r}")
        if not 0 <= self.theta0_deg <= 180:
            raise ParameterError(f"env.theta0_deg: must be in [0, 180], got {self.theta0_deg!r}")
        if not 0 < self.lock_deg < 180:
            raise ParameterError(f"env.lock_deg: must be in (0, 180), got {self.lock_deg!r}")
        for name, hi in (("rand_R", 0.9), ("rand_L", 0.19), ("rand_noise", 10.0)):
            v = getattr(self, name)
            if not 0 <= v <= hi:
                raise ParameterError(f"env.{name}: must be in [0, {hi}], got {v!r}")


class HfiAmplitudeVecEnv(VectorEnv):
    """N motors with the golden controller, one amplitude command per motor per 1 ms step."""

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        config: EnvConfig | None = None,
        pars: SimPars | None = None,
        ctrl_pars: CtrlPars | None = None,
        gamma: float = rw.GAMMA,
    ) -> None:
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ParameterError(f"env: num_envs must be an integer >= 1, got {num_envs!r}")
        cfg = config or EnvConfig()
        self.config = cfg
        self.pars = pars or SimPars()
        base = ctrl_pars or paper_setup(CtrlPars())  # default: the paper's controller
        self.ctrl_pars = base.with_changes(policy="external")
        cp = self.ctrl_pars
        lo = cp.vh_min if cfg.vh0_min is None else cfg.vh0_min
        hi = cp.vh_max if cfg.vh0_max is None else cfg.vh0_max
        if not cp.vh_min <= lo <= hi <= cp.vh_max:
            raise ParameterError(
                f"env.vh0_min/vh0_max: need vh_min <= vh0_min <= vh0_max <= vh_max of the "
                f"controller ({cp.vh_min}, {cp.vh_max} V), got {lo}, {hi}"
            )
        self._vh0_range = (lo, hi)
        self._lock_penalty = rw.lock_penalty(cfg.reward, gamma)
        self.num_envs = int(num_envs)
        self.n_obs = OBS_MODES[cfg.obs]
        # the action: ΔV_h within ±dv_max (the controller's command "delta", the paper's), the
        # target V_h as an offset from the V_h range's centre within ± half its width
        # ("target"), or a correction to the schedule's target within ±dv_max ("schedule"; the
        # controller slews toward a target at ctrl.vh_slew per step)
        self.command = cp.vh_command
        half = 0.5 * (cp.vh_max - cp.vh_min)
        self.dv_max = float(half) if self.command == "target" else float(cfg.dv_max)
        self.obs_mean = OBS_MEAN[: self.n_obs].copy()
        self.obs_scale = OBS_SCALE[: self.n_obs].copy()
        if self.n_obs > 5:  # V_h: the centre of the controller's range, its half width / 1.75
            self.obs_mean[5], self.obs_scale[5] = 0.5 * (cp.vh_min + cp.vh_max), half / 1.75
        lsb = np.asarray(OBS_LSB[: self.n_obs], dtype=np.float64)
        self._lsb = lsb
        self.single_observation_space = gym.spaces.Box(
            (-32768 * lsb).astype(np.float32), (32767 * lsb).astype(np.float32), dtype=np.float32
        )
        self.single_action_space = gym.spaces.Box(-self.dv_max, self.dv_max, (1,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        t = self.pars.timing
        self._n_slow = t.n_slow
        self._T_s = t.T_s
        self._f_h = t.f_h
        self._n_hist = rw.history(cfg.reward, t.T_s, t.f_h, t.n_slow)
        self._delay = self.pars.inverter.delay_periods
        self._rpm_grid, self._load_top = load_limit_table(
            self.pars, cfg.max_rpm, self.ctrl_pars.vh_max
        )
        n, ticks = self.num_envs, cfg.n_steps * t.n_slow
        self._cols = np.arange(n)
        self._w_table = np.zeros((ticks, n))  # speed reference per episode tick, rpm
        self._l_table = np.zeros((ticks, n))  # load per episode tick, N·m
        self._step = np.zeros(n, dtype=np.int64)  # steps done in the current episode
        self._obs_int = np.zeros((n, 6), dtype=np.int16)
        self._th0 = np.zeros(n)  # initial electrical angle of the latest episode start, rad
        self._vh0 = np.zeros(n)  # initial V_h of the latest episode start, V
        self._rng = np.random.default_rng()
        self._runner = loop.Runner(self.pars, loop.golden(self.pars, self.ctrl_pars, n), 0)
        self._hist = {}  # per-tick signal histories, see _clear_history

    # ---- observation ---------------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        self._runner.observation(self._obs_int)
        return (self._obs_int[:, : self.n_obs] * self._lsb).astype(np.float32)

    # ---- episode starts ------------------------------------------------------------------
    def _draw_episodes(self, mask: np.ndarray) -> None:
        """Profiles, initial V_h and angle (into _vh0, _th0), randomized plant parameters for
        the masked motors."""
        cfg, rng, idx = self.config, self._rng, np.flatnonzero(mask)
        k = idx.size
        th0 = np.radians(rng.uniform(-cfg.theta0_deg, cfg.theta0_deg, k))
        vh0 = rng.uniform(*self._vh0_range, k)
        t = np.arange(self._w_table.shape[0]) * self._T_s
        for i in idx:  # profile draws of the restarting motors only
            speed, load = profiles.random_episode(
                rng, t, cfg.max_rpm, self._rpm_grid, self._load_top, START_MODES[cfg.start],
                cfg.events,
            )  # fmt: skip
            self._w_table[:, i] = speed.at(t)
            self._l_table[:, i] = load.at(t)
        m = self.pars.motor
        self._runner.plant.set_motor_pars(
            idx,
            R_s=m.R_s * rng.uniform(1 - cfg.rand_R, 1 + cfg.rand_R, k),
            L_d=m.L_d * rng.uniform(1 - cfg.rand_L, 1 + cfg.rand_L, k),
            L_q=m.L_q * rng.uniform(1 - cfg.rand_L, 1 + cfg.rand_L, k),
            sigma_i=self.pars.sensors.sigma_i * rng.uniform(1.0, 1.0 + cfg.rand_noise, k),
        )
        self._th0[idx] = th0
        self._vh0[idx] = vh0
        self._step[idx] = 0

    def _clear_history(self, mask: np.ndarray) -> None:
        """Signals before an episode start: the motor at rest (zeros)."""
        n, H = self.num_envs, self._n_hist
        if not self._hist:
            self._hist = {
                **{k: np.zeros((H, n)) for k in rw.STEP_KEYS},
                "i_d_meas": np.zeros((1, n)),
                "i_q_meas": np.zeros((1, n)),
                "w_e_hat": np.zeros((1, n)),
                "v_d": np.zeros((2, n)),
                "v_q": np.zeros((2, n)),
            }
        for a in self._hist.values():
            a[:, mask] = 0.0

    def _restart(self, mask: np.ndarray) -> None:
        """Start new episodes on the masked motors while the others run on."""
        self._draw_episodes(mask)
        self._runner.reset(theta_e=self._th0, w_m=0.0, vh0=self._vh0, mask=mask)
        self._clear_history(mask)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start every episode afresh; ``seed`` reseeds the env and the plant noise."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        all_ = np.ones(self.num_envs, dtype=bool)
        self._draw_episodes(all_)
        noise_seed = int(self._rng.integers(2**31)) if seed is not None else None
        self._runner.reset(theta_e=self._th0, w_m=0.0, seed=noise_seed, vh0=self._vh0)
        self._clear_history(all_)
        return self._observe(), {"V_h": self._runner.controller.states["vh"]["vh"] * 2.0**-Q_V}

    # ---- step ----------------------------------------------------------------------------
    def step(self, actions):
        """Apply ΔV_h (N, 1) in V for one 1 ms step; see the module docstring."""
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
        if not np.all(np.isfinite(a)):
            raise ParameterError("env.step: actions must be finite")
        a = np.clip(a, -self.dv_max, self.dv_max)
        ticks = self._step * self._n_slow + np.arange(self._n_slow)[:, None]
        w_ref = self._w_table[ticks, self._cols]
        load = self._l_table[ticks, self._cols]
        blk = self._runner.advance(self._n_slow, w_ref, load, a)
        terms = self._reward(blk)
        err = position_error(blk["theta_e"], blk["theta_e_hat"])
        out = (np.abs(err) > math.radians(self.config.lock_deg)) & (blk["mode"] != DETECT)
        lost = np.any(out, axis=0)
        r = np.where(lost, self._lock_penalty, terms["reward"])
        self._step += 1
        terminated = lost
        truncated = (self._step >= self.config.n_steps) & ~lost
        obs = self._observe()
        infos = dict(terms)
        infos["reward"] = r
        infos["lock_lost"] = lost
        infos["V_h"] = blk["V_h"][-1].copy()
        done = terminated | truncated
        if done.any():
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = done.copy()
            self._restart(done)
            obs[done] = self._observe()[done]
        return obs, r.astype(np.float32), terminated, truncated, infos

    def _reward(self, blk: dict) -> dict:
        """Reward terms of the block, then the histories moved on by the block."""
        h, d, n = self._hist, self._delay, self._n_slow
        cat = {k: np.concatenate([h[k], blk[k]]) for k in h}
        plant = self._runner.plant
        costs = rw.step_costs(
            cat, self._n_hist, n, self.config.reward, self.pars.motor, plant.R_s, self._T_s,
            self._f_h,
        )  # fmt: skip
        # intervals [t_j, t_j+1) for the block's ticks shifted one back: currents i_j, i_j+1,
        # the voltage commanded d ticks before t_j, the speed estimate at t_j
        r_d, r_q = rw.voltage_residuals(
            cat["i_d_meas"], cat["i_q_meas"],
            cat["v_d"][1 - d : 1 - d + n], cat["v_q"][1 - d : 1 - d + n],
            cat["w_e_hat"][:n], self.pars.motor, self._T_s,
        )  # fmt: skip
        for k in h:
            h[k][:] = cat[k][-h[k].shape[0] :]
        terms = rw.combine(
            costs["theta_err_sq"][0], costs["dT_hf"][0], costs["P_loss"][0], r_d, r_q,
            self.config.reward,
        )  # fmt: skip
        return terms | {k: costs[k][0] for k in ("P_cu", "P_fe") if k in costs}

    # ---- checkpoint state ----------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue exactly: RNG, episodes in progress, plant, controller
        (JSON-able values and numpy arrays; structured records as raw bytes)."""
        return {
            "rng": self._rng.bit_generator.state,
            "step": self._step.copy(),
            "w_table": self._w_table.copy(),
            "l_table": self._l_table.copy(),
            "hist": {k: v.copy() for k, v in self._hist.items()},
            **self._runner.get_state(),
        }

    def set_state(self, state: dict) -> None:
        """Restore what ``get_state`` returned (from this env's configuration)."""
        try:
            rng = np.random.default_rng()
            rng.bit_generator.state = state["rng"]
            step = np.asarray(state["step"])
            w_table, l_table = np.asarray(state["w_table"]), np.asarray(state["l_table"])
            hist = {k: np.array(v, dtype=np.float64) for k, v in state["hist"].items()}
            runner_state = {"plant": state["plant"], "ctrl": state["ctrl"]}
        except (KeyError, ValueError, TypeError, AttributeError) as e:
            raise ParameterError(f"env.set_state: state does not fit this environment: {e}") from e
        for name, a, mine in (
            ("step", step, self._step),
            ("w_table", w_table, self._w_table),
            ("l_table", l_table, self._l_table),
        ):
            if a.shape != mine.shape:
                raise ParameterError(f"env.set_state: {name} has shape {a.shape}, not {mine.shape}")
        self._runner.set_state(runner_state)
        self._rng = rng
        self._step[:] = step
        self._w_table[:] = w_table
        self._l_table[:] = l_table
        self._hist = hist


class HfiAmplitudeEnv(gym.Env):
    """The single-motor environment: the vector environment with N = 1, unwrapped.

    Unlike the vector env it does not restart by itself: after terminated or truncated, call
    reset(). Observation, action, reward and info as in HfiAmplitudeVecEnv (info values are
    scalars).
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        config: EnvConfig | None = None,
        pars: SimPars | None = None,
        ctrl_pars: CtrlPars | None = None,
        gamma: float = rw.GAMMA,
    ) -> None:
        self._vec = HfiAmplitudeVecEnv(1, config, pars, ctrl_pars, gamma)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.obs_mean, self.obs_scale, self.dv_max = (
            self._vec.obs_mean,
            self._vec.obs_scale,
            self._vec.dv_max,
        )
        self.command = self._vec.command
        self.ctrl_pars = self._vec.ctrl_pars

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a new episode (``seed`` seeds it, see HfiAmplitudeVecEnv.reset)."""
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed)
        return obs[0], {k: _scalar(v) for k, v in info.items()}

    def step(self, action):
        """One 1 ms step with ΔV_h (1,) in V."""
        obs, r, term, trunc, info = self._vec.step(np.asarray(action).reshape(1, 1))
        if term[0] or trunc[0]:
            obs = info["final_obs"]
        info = {k: _scalar(v) for k, v in info.items() if k not in ("final_obs", "_final_obs")}
        return obs[0], float(r[0]), bool(term[0]), bool(trunc[0]), info


def _scalar(v):
    a = np.asarray(v)
    return a.reshape(-1)[0].item() if a.size else None
