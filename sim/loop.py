"""The one closed loop: plant + a controller, for N motors at once.

A *controller* is anything with the small interface of ``Controller`` below: the golden numba
model (``GoldenController``, sim/fw_ref) and the C firmware through cffi
(``pirlhfi.verify.c_controller.CController``) are its two implementations, and
``pirlhfi.verify.lockstep.Lockstep`` runs one of them while checking it against the
other. Software in the loop is therefore this loop with the other controller.

Timing of one tick k (t_k = k T_s): the plant's measurement at t_k (ADC codes) goes into
``controller.tick``; the duties it returns go into ``plant.step`` (which applies them one period
later, the computation delay), giving the measurement at t_{k+1}. Recorded per tick
(trace.TRACE_KEYS + trace.CTRL_KEYS; a test checks the recorded keys are those): the true
plant state at t_k and the controller quantities of tick k (theta_e_hat is the estimate the
controller used at tick k).

Fast path: with the golden controller the Runner runs this same tick, plant and controller
fused, for a whole block in one numba call (sim/fused.py; bit-identical, tested); any other
controller (the C, a lock-step) goes through ``Controller.tick`` and ``Plant.step`` tick by
tick.

``Runner`` keeps plant and controller between calls (``reset``, then ``advance`` any number of
ticks): the API of the gymnasium environment. ``reset(mask=...)`` restarts some motors only
(the others run on untouched), ``get_state``/``set_state`` snapshot everything, and
``observation`` is the int16 observation the next 1 ms task will form. ``run`` is one whole
scenario from speed and load profiles.
"""

from __future__ import annotations

import itertools
import math
from typing import Protocol

import numba
import numpy as np

from pirlhfi.sim import fused, profiles
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp, status
from pirlhfi.sim.fw_ref.formats import DUTY_ONE, Q_V, speed_lsb
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

__all__ = ["Controller", "GoldenController", "Runner", "concat", "drive", "golden", "run"]
__all__ += ["upset_estimate"]

_jit = numba.njit(cache=True, nogil=True)
_RECORDED = fused.RECORDED  # controller quantities recorded per tick
_PLANT_KEYS = ("i_d", "i_q", "w_e", "w_m", "theta_e", "T_e", "v_alpha", "v_beta")


class Controller(Protocol):
    """What the loop needs of a controller of n motors.

    ``cfgs``/``states``: (n,) records of ctrl_cfg_t / ctrl_state_t (sim/fw_ref/ctrl.py), the
    very bytes of the C structs; the loop reads states for the trace and the observation and
    may write cfgs["vh"]["vh_fixed"] before ``init``.
    """

    n: int
    cfgs: np.ndarray
    states: np.ndarray

    def init(self, mask: np.ndarray) -> np.ndarray:
        """Initialize the motors where mask (bool (n,)) is set; their status codes (int32 (n,),
        status.OK or a code of status.NAMES; unmasked entries OK)."""
        ...

    def tick(
        self, adc: np.ndarray, adc_vdc: np.ndarray, w_ref: np.ndarray, cmd: np.ndarray,
        duty: np.ndarray,
    ) -> None:  # fmt: skip
        """One control tick of every motor: ADC codes int32 (n, 3), DC-link codes int32 (n,),
        speed reference int32 (n,) BAPT, external amplitude command int32 (n,) Q10 V -> duty
        float64 (n, 3) in [0, 1]."""
        ...

    def load_states(self, raw: np.ndarray) -> None:
        """Overwrite every motor's state with raw bytes (uint8, states' size)."""
        ...


@_jit
def _tick(states, cfgs, actor, ins, outs, adc, adc_vdc, w_ref, cmd, duty) -> None:
    """The loop's arrays into the ctrl_in_t records, ctrl.step_all, duties to [0, 1]."""
    for k in range(states.shape[0]):
        for j in range(3):
            ins[k].adc[j] = adc[k, j]
        ins[k].adc_vdc = adc_vdc[k]
        ins[k].w_ref = w_ref[k]
        ins[k].vh_cmd = cmd[k]
    ctrl.step_all(states, cfgs, actor, ins, outs)
    inv = 1.0 / DUTY_ONE
    for k in range(states.shape[0]):
        for j in range(3):
            duty[k, j] = outs[k].duty[j] * inv


class GoldenController:
    """The golden fixed-point controller (sim/fw_ref) of len(cfgs) motors; ``actor`` is the
    embedded actor's integer model (mlp.MlpModel) of policy "actor", one for every motor."""

    def __init__(self, cfgs: np.ndarray, actor: mlp.MlpModel | None = None) -> None:
        self.cfgs = cfgs
        self.n = int(cfgs.shape[0])
        self.actor = mlp.EMPTY if actor is None else actor
        self.states = np.zeros(self.n, dtype=ctrl.ctrl_state_t)
        self.ins = np.zeros(self.n, dtype=ctrl.ctrl_in_t)
        self.outs = np.zeros(self.n, dtype=ctrl.ctrl_out_t)
        self._status = np.zeros(self.n, dtype=np.int32)

    def init(self, mask: np.ndarray) -> np.ndarray:
        """ctrl.init on the masked motors; their status (int32 (n,))."""
        self._status[:] = 0
        ctrl.init_masked(self.states, self.cfgs, self.actor, mask, self._status)
        return self._status.copy()

    def tick(self, adc, adc_vdc, w_ref, cmd, duty) -> None:
        """ctrl.step of every motor (see Controller.tick)."""
        c = (self.states, self.cfgs, self.actor, self.ins, self.outs)
        _tick(*c, adc, adc_vdc, w_ref, cmd, duty)

    def load_states(self, raw: np.ndarray) -> None:
        """Overwrite the states with raw bytes."""
        self.states.view(np.uint8)[:] = raw


def golden(
    pars: SimPars,
    ctrl_pars: CtrlPars | list[CtrlPars] | None = None,
    n: int = 1,
    actor: mlp.MlpModel | None = None,
) -> GoldenController:
    """The golden controller of n motors tuned by ctrl_pars (one CtrlPars for all, or one per
    motor; default CtrlPars()) for the nominal drive pars."""
    return GoldenController(build_cfgs(ctrl_pars or CtrlPars(), pars, n), actor)


@_jit
def _before_tick(states, used) -> None:
    """What the tick will use, read before it: the angle estimate and the carrier phase."""
    for k in range(states.shape[0]):
        used[0, k] = states[k].obs.theta
        used[1, k] = states[k].carrier.phase


@_jit
def _record_ctrl(states, used, row, out, w_lsb) -> None:
    """The controller quantities of this tick (SI) into out[:, row, k] (order _RECORDED); used
    holds the angle estimate and carrier phase the tick used (_before_tick)."""
    for k in range(states.shape[0]):
        fused.record_ctrl(states[k], used[0, k], used[1, k], out, row, k, w_lsb)


def _per_motor(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ParameterError(f"loop: {name} must be a scalar or shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"loop: {name} must be finite")
    return a


def _per_tick(x, n_ticks: int, n: int, name: str, scale: float | None = None) -> np.ndarray:
    """A scalar, (n,) or (n_ticks, n) input as a C-contiguous (n_ticks, n) array: float64, or
    with ``scale`` the int32 _to_int32(x * scale). Checked and converted before it is
    broadcast over the ticks (the same values, without converting copies)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2:
        if a.shape != (n_ticks, n):
            raise ParameterError(
                f"loop: {name} must be a scalar, ({n},) or ({n_ticks}, {n}), got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"loop: {name} must be finite")
    else:
        a = _per_motor(a, n, name)
    if scale is not None:
        a = _to_int32(a * scale)
    return np.ascontiguousarray(np.broadcast_to(a, (n_ticks, n)))


def _to_int32(x: np.ndarray) -> np.ndarray:
    """floor(x + 0.5), saturated to int32."""
    return np.clip(np.floor(x + 0.5), -(2**31), 2**31 - 1).astype(np.int32)


class Runner:
    """Plant + controller for controller.n motors, stepped in blocks with state kept between
    calls.

    ``Runner(pars, controller, seed, plant_overrides, parallel)``: pars is the plant (the
    controller was tuned for its nominal model, or another: see ``golden``); plant_overrides
    are Plant's per-motor R_s, L_d, L_q, sigma_i, V_dc; seed seeds the sensor noise. With a
    GoldenController, ``advance`` runs plant and controller fused in one numba call per block
    (sim/fused.py), on numba's threads when ``parallel`` (same results); any other controller
    goes tick by tick through Controller.tick and Plant.step.
    """

    def __init__(
        self,
        pars: SimPars,
        controller: Controller,
        seed: int = 0,
        plant_overrides: dict | None = None,
        parallel: bool = False,
    ) -> None:
        self.pars = pars
        self.controller = controller
        self.parallel = bool(parallel)
        self.n = int(controller.n)
        self.plant = Plant(pars, self.n, seed, **(plant_overrides or {}))
        self._duty = np.full((self.n, 3), 0.5)
        self._w_lsb = speed_lsb(pars.timing.T_s)
        self._rpm_to_bapt = pars.motor.n_p * 2 * math.pi / 60 / self._w_lsb
        self._meas = None
        self.k = 0

    def reset(self, theta_e=0.0, w_m=0.0, seed: int | None = None, *, vh0=None, mask=None) -> None:
        """Plant at rest state (currents 0) with electrical angle theta_e (rad, scalar or (n,),
        any angle) and speed w_m (rad/s); the controller re-initialized (theta_hat = 0, then
        its start-up finds the angle; with CtrlPars.startup off the rotor must be within ±90° e
        of 0, or the HF signal locks at theta + pi); seed restarts the sensor noise.

        vh0: initial carrier amplitude V_h (V, scalar or (n,), within each motor's cfg range
        [vh_min, vh_max]); it is written into the cfg's vh_fixed, the initial amplitude of
        every policy (and the amplitude of policy fixed); None keeps the cfg's. mask (bool
        (n,)): restart only these motors (Plant.reset with mask: the others' plant, controller,
        cfg and noise streams stay untouched; seed must be None; the tick count k runs on);
        values of theta_e, w_m, vh0 outside the mask are ignored."""
        sel = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if sel.shape != (self.n,):
            raise ParameterError(f"loop.reset: mask must have shape ({self.n},)")
        th = _per_motor(theta_e, self.n, "theta_e")
        w = _per_motor(w_m, self.n, "w_m")
        cfg_vh = self.controller.cfgs["vh"]
        if vh0 is not None:
            v = np.floor(_per_motor(vh0, self.n, "vh0") * 2**Q_V + 0.5)
            bad = sel & ((v < cfg_vh["vh_min"]) | (v > cfg_vh["vh_max"]))
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ParameterError(
                    f"loop.reset: vh0 of motor {k} ({v[k] / 2**Q_V} V) is outside its "
                    f"[vh_min, vh_max] = [{cfg_vh['vh_min'][k] / 2**Q_V}, "
                    f"{cfg_vh['vh_max'][k] / 2**Q_V}] V"
                )
            cfg_vh["vh_fixed"][sel] = v[sel].astype(np.int32)
        meas = self.plant.reset(
            w_m=w, theta_m=th / self.pars.motor.n_p, seed=seed, mask=None if mask is None else sel
        )
        st = self.controller.init(sel)
        bad = np.flatnonzero((st != status.OK) & sel)
        if bad.size:
            code = int(st[bad[0]])
            raise ParameterError(
                f"loop: controller init failed on motor {bad[0]}: status {code} "
                f"({status.name(code)})"
            )
        self._meas = meas
        if mask is None:
            self.k = 0

    def observation(self, out: np.ndarray | None = None) -> np.ndarray:
        """The obs int16 (n, 6) the next slow task will form from the ticks since the last one
        (what the embedded actor will see at that tick), into out if given (int16 (n, 6)).
        formats.Q_OBS / OBS_LSB give units."""
        if out is None:
            out = np.zeros((self.n, 6), dtype=np.int16)
        ctrl.form_obs_all(self.controller.states, self.controller.cfgs, out)
        return out

    def get_state(self) -> dict:
        """Everything needed to continue exactly: {"plant": Plant.get_state(), "ctrl": records
        as raw bytes (states, cfgs), duties in flight, tick count k}."""
        c = self.controller
        return {
            "plant": self.plant.get_state(),
            "ctrl": {
                "states": c.states.view(np.uint8).copy(),
                "cfgs": c.cfgs.view(np.uint8).copy(),
                "duty": self._duty.copy(),
                "k": self.k,
            },
        }

    def set_state(self, state: dict) -> None:
        """Restore what get_state returned (from a Runner of the same n, pars and tuning)."""
        c = self.controller
        try:
            self.plant.set_state(state["plant"])
            cs = state["ctrl"]
            raw = {name: np.asarray(cs[name], dtype=np.uint8) for name in ("states", "cfgs")}
            for name, mine in (("states", c.states), ("cfgs", c.cfgs)):
                if raw[name].shape != (mine.nbytes,):
                    raise ParameterError(
                        f"loop.set_state: {name} has {raw[name].size} bytes, expected {mine.nbytes}"
                    )
            duty = np.asarray(cs["duty"], dtype=np.float64)
            if duty.shape != self._duty.shape:
                raise ParameterError(f"loop.set_state: duty has shape {duty.shape}")
            c.cfgs.view(np.uint8)[:] = raw["cfgs"]
            c.load_states(raw["states"])
            self._duty[:] = duty
            self.k = int(cs["k"])
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ParameterError):
                raise
            raise ParameterError(f"loop.set_state: bad state ({e!r})") from e
        self._meas = self.plant.measurement

    def advance(
        self, n_ticks: int, w_ref_rpm=0.0, T_L=0.0, vh_cmd=0.0, record: bool = True
    ) -> dict | None:
        """Run n_ticks ticks. w_ref_rpm (mechanical rpm), T_L (N·m), vh_cmd (V, the external
        amplitude command of policy 'external', read by each slow task): scalar, (n,) or (n_ticks, n). Returns the trace of the
        block, {key: (n_ticks, n) float64} over trace.TRACE_KEYS and CTRL_KEYS ('t' (n_ticks,)),
        or None when record is False (the fast path)."""
        if self._meas is None:
            raise ParameterError("loop.Runner: call reset() before advance()")
        n_ticks = int(n_ticks)
        if n_ticks < 1:
            raise ParameterError(f"loop.advance: n_ticks must be >= 1, got {n_ticks}")
        n, c = self.n, self.controller
        w_ref = _per_tick(w_ref_rpm, n_ticks, n, "w_ref_rpm", self._rpm_to_bapt)
        load = _per_tick(T_L, n_ticks, n, "T_L")
        cmd = _per_tick(vh_cmd, n_ticks, n, "vh_cmd", 2**Q_V)
        if isinstance(c, GoldenController):
            rec = self._advance_fused(w_ref, load, cmd, record)
        else:
            rec = self._advance_ticks(w_ref, load, cmd, record)
        self.k += n_ticks
        if not record:
            return None
        rec["T_L"] = load.copy()
        rec["w_ref"] = w_ref * self._w_lsb
        rec["t"] = (self.k - n_ticks + np.arange(n_ticks)) * self.pars.timing.T_s
        return rec

    def _advance_fused(self, w_ref, load, cmd, record: bool) -> dict | None:
        """The block in one numba call (sim/fused.py); the trace without T_L, w_ref, t."""
        p = self.plant
        rows, ctrl_rows = fused.run_block(
            p, self.controller, w_ref, load, cmd, self._duty, record,
            self._w_lsb, self.parallel,
        )  # fmt: skip
        self._meas = p.measurement
        if not record:
            return None
        rec = dict(zip(fused.PLANT_ROWS, rows, strict=True))
        theta_m = rec.pop("theta_m")
        rec["w_e"] = rec["w_m"] * self.pars.motor.n_p
        rec["theta_e"] = np.mod(self.pars.motor.n_p * theta_m, 2.0 * np.pi)
        return rec | dict(zip(_RECORDED, ctrl_rows, strict=True))

    def _advance_ticks(self, w_ref, load, cmd, record: bool) -> dict | None:
        """The block tick by tick through Controller.tick and Plant.step; the trace without
        T_L, w_ref, t."""
        n_ticks, n = w_ref.shape
        c, p = self.controller, self.plant
        if record:
            rec = {key: np.zeros((n_ticks, n)) for key in _PLANT_KEYS}
            ctrl_rec = np.zeros((len(_RECORDED), n_ticks, n))
            used = np.zeros((2, n), dtype=np.int64)
            n_p = self.pars.motor.n_p
        for i in range(n_ticks):
            if record:
                rec["i_d"][i], rec["i_q"][i], rec["w_m"][i] = p.i_d, p.i_q, p.w_m
                rec["w_e"][i] = p.w_m * n_p
                rec["theta_e"][i], rec["T_e"][i] = p.theta_e, p.T_e
                _before_tick(c.states, used)
            c.tick(self._meas.adc, self._meas.adc_vdc, w_ref[i], cmd[i], self._duty)
            self._meas = p.step(self._duty, load[i])
            if record:
                _record_ctrl(c.states, used, i, ctrl_rec, self._w_lsb)
                rec["v_alpha"][i], rec["v_beta"][i] = p.v_alpha, p.v_beta
        if not record:
            return None
        return rec | dict(zip(_RECORDED, ctrl_rec, strict=True))


def upset_estimate(controller: Controller, mask, angle_rad: float) -> None:
    """Fault injection: turn the angle estimate of the masked motors by angle_rad (a
    provoked lock loss: a corrupted estimate the controller must detect and recover from),
    through load_states, so a lock-step pair gets the same bytes."""
    sel = np.asarray(mask, dtype=bool)
    raw = controller.states.copy()
    step = np.int64(math.floor(angle_rad / (2.0 * math.pi) * 2.0**32 + 0.5))
    theta = raw["obs"]["theta"].astype(np.int64)
    raw["obs"]["theta"] = np.where(sel, (theta + step) % (1 << 32), theta).astype(np.uint32)
    controller.load_states(raw.view(np.uint8))


def _profile_values(profile, t: np.ndarray, name: str) -> np.ndarray:
    """Evaluate a profile (number, string in sim/profiles.py syntax, object with .at(t), or
    callable) at the times t."""
    if isinstance(profile, str):
        profile = profiles.parse(profile)
    if hasattr(profile, "at"):
        v = profile.at(t)
    elif callable(profile):
        v = profile(t)
    else:
        v = np.full(t.shape, float(profile))
    v = np.broadcast_to(np.asarray(v, dtype=np.float64), t.shape)
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"loop.run: {name} profile gives non-finite values")
    return v


def run(
    pars: SimPars,
    controller: Controller | CtrlPars | None,
    speed_profile,
    load_profile,
    duration: float,
    *,
    n: int = 1,
    seed: int = 0,
    record: bool = True,
    plant_overrides: dict | None = None,
    theta_e0: float = 0.0,
    progress: bool = False,
    desc: str = "closed loop",
    upset: tuple[float, float] | None = None,
):
    """One scenario: speed reference (rpm) and load (N·m) profiles over duration (s), the same
    for every motor, from the electrical angle theta_e0 (rad). controller: a Controller, or
    the CtrlPars of n golden motors (None: CtrlPars()). upset: (t in s, angle in rad) turns
    every motor's angle estimate at t (upset_estimate).

    Returns (trace, runner): trace is {key: (K, n) array} ('t' is (K,)) or None when record is
    False (the fast path); runner holds the final plant and controller states.
    """
    if controller is None or isinstance(controller, CtrlPars):
        controller = golden(pars, controller, n)
    runner = Runner(pars, controller, seed, plant_overrides)
    runner.reset(theta_e=theta_e0)
    trace = drive(runner, speed_profile, load_profile, duration, record, progress, desc, upset)
    return trace, runner


def drive(
    runner: Runner,
    speed_profile,
    load_profile,
    duration: float,
    record: bool = True,
    progress: bool = False,
    desc: str = "closed loop",
    upset: tuple[float, float] | None = None,
) -> dict | None:
    """Advance a reset runner over ``duration`` s with the speed reference (rpm) and load
    (N·m) profiles, the same for every motor, in 0.1 s chunks; returns the concatenated
    trace ({key: (K, n)}) or None when record is False. upset: (t in s, angle in rad), every
    motor's angle estimate turned by the angle before the tick at t (upset_estimate)."""
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"{desc}: duration must be > 0 s, got {duration}")
    T_s = runner.pars.timing.T_s
    K = round(duration / T_s)
    t = np.arange(K) * T_s
    w = _profile_values(speed_profile, t, "speed")
    load = _profile_values(load_profile, t, "load")
    n = runner.n
    chunk = 1000
    parts = []
    k_upset = -1 if upset is None else round(upset[0] / T_s)
    rng = range(0, K, chunk)
    if progress:
        from tqdm import tqdm

        rng = tqdm(rng, desc=desc, unit="ms", unit_scale=chunk * T_s * 1e3)
    for k0 in rng:
        k1 = min(K, k0 + chunk)
        cuts = [k0, *([k_upset] if k0 < k_upset < k1 else []), k1]
        for a, b in itertools.pairwise(cuts):
            if a == k_upset:
                upset_estimate(runner.controller, np.ones(n, dtype=bool), upset[1])
            w_c = np.repeat(w[a:b, None], n, axis=1)
            l_c = np.repeat(load[a:b, None], n, axis=1)
            r = runner.advance(b - a, w_c, l_c, 0.0, record=record)
            if record:
                parts.append(r)
    if not record:
        return None
    return concat(parts)


def concat(parts: list[dict]) -> dict:
    """Traces of consecutive blocks (Runner.advance) joined along time."""
    return {key: np.concatenate([p[key] for p in parts], axis=0) for key in parts[0]}
