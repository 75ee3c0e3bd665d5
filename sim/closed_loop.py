"""Plant + golden fixed-point controller in closed loop, for N motors at once.

Timing of one tick k (t_k = k T_s): the plant's measurement at t_k (ADC codes) goes into
``ctrl.step_all``; the duties it returns go into ``plant.step`` (which applies them one period
later, the computation delay), giving the measurement at t_{k+1}. Recorded per tick: the true
plant state at t_k and the controller quantities of tick k (theta_e_hat is the estimate the
controller used at tick k).

``Runner`` keeps plant and controller between calls (``reset``, then ``advance`` any number of
ticks): the API of the gymnasium environment. ``reset(mask=...)`` restarts some motors only
(the others run on untouched), ``get_state``/``set_state`` snapshot everything, and
``observation`` is the int16 observation the next 1 ms task will form. An embedded actor
(``actor=``, an mlp.MlpModel, with CtrlPars(policy="actor")) runs inside the controller. ``run`` is one whole scenario from speed and load
profiles, returning the trace arrays of motor 0..n-1 and the final states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfg
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.fw_ref.ctrl import STATUS_NAMES
from pirlhfi.sim.fw_ref.formats import DUTY_ONE, OBS_LSB, Q_ERR, Q_I, Q_T, Q_V, speed_lsb
from pirlhfi.sim.params import SimPars
from pirlhfi.sim.plant import Plant

# Keys recorded per tick, (K, n) float64, SI units (rad, rad/s electrical unless _m, A, V, N·m).
TRACE_KEYS = (
    "t",  # s (K,) only
    "i_d",  # true rotor-frame currents, A
    "i_q",
    "i_d_meas",  # measured currents in the estimated frame (incl. carrier), A
    "i_q_meas",
    "v_d",  # commanded voltages in the estimated frame (incl. carrier), V
    "v_q",
    "v_alpha",  # voltage the inverter applied over [t_k, t_k+1) (after dead time), V
    "v_beta",
    "v_alpha_cmd",  # commanded stationary-frame voltages (delay-compensated angle), V
    "v_beta_cmd",
    "V_h",  # carrier amplitude, V
    "w_e",  # true electrical speed, rad/s
    "w_m",  # true mechanical speed, rad/s
    "theta_e",  # true electrical angle, rad in [0, 2 pi)
    "theta_e_hat",  # estimate used at this tick, rad in [0, 2 pi)
    "T_e",  # true torque, N·m
    "T_L",  # load torque applied over [t_k, t_k+1), N·m
    "w_e_hat",  # estimated electrical speed, rad/s
    "w_ref",  # electrical speed reference, rad/s
    "T_e_hat",  # controller's torque estimate, N·m
    "T_L_hat",  # controller's load-torque estimate, N·m
    "i_q_ref",  # i_q*, A
    "err_demod",  # demodulated, normalized angle error, rad
)
TRACE_UNITS = {
    "t": "s", "i_d": "A", "i_q": "A", "i_d_meas": "A", "i_q_meas": "A", "v_d": "V", "v_q": "V",
    "v_alpha": "V", "v_beta": "V", "v_alpha_cmd": "V", "v_beta_cmd": "V", "V_h": "V", "w_e": "rad/s", "w_m": "rad/s", "theta_e": "rad",
    "theta_e_hat": "rad", "T_e": "N·m", "T_L": "N·m", "w_e_hat": "rad/s", "w_ref": "rad/s",
    "T_e_hat": "N·m", "T_L_hat": "N·m", "i_q_ref": "A", "err_demod": "rad",
}  # fmt: skip

_jit = numba.njit(cache=True, nogil=True)
_CTRL_KEYS = ("i_d_meas", "i_q_meas", "v_d", "v_q", "v_alpha_cmd", "v_beta_cmd", "V_h", "w_e_hat")
_CTRL_KEYS += ("T_e_hat", "T_L_hat", "i_q_ref", "err_demod", "theta_e_hat")


@_jit
def _control_tick(states, cfgs, actor, inps, outs, adc, w_ref, dvh, duty_f, theta_used) -> None:
    """Copy inputs into the ctrl_in records, run every motor's tick, duties to float."""
    inv = 1.0 / DUTY_ONE
    for k in range(states.shape[0]):
        for j in range(3):
            inps[k].adc[j] = adc[k, j]
        inps[k].w_ref = w_ref[k]
        inps[k].dvh_ext = dvh[k]
        theta_used[k] = states[k].obs.theta
        ctrl.step(states[k], cfgs[k], actor, inps[k], outs[k])
        for j in range(3):
            duty_f[k, j] = outs[k].duty[j] * inv


@_jit
def _record_ctrl(states, theta_used, row, out, w_lsb) -> None:
    """Write the controller quantities of this tick (SI) into out[:, row, k] (order _CTRL_KEYS)."""
    qi = 2.0**-Q_I
    qv = 2.0**-Q_V
    qt = 2.0**-Q_T
    two_pi_32 = 2.0 * math.pi / 4294967296.0
    for k in range(states.shape[0]):
        s = states[k]
        out[0, row, k] = s.i_d * qi
        out[1, row, k] = s.i_q * qi
        out[2, row, k] = s.v_d * qv
        out[3, row, k] = s.v_q * qv
        out[4, row, k] = s.v_alpha * qv
        out[5, row, k] = s.v_beta * qv
        out[6, row, k] = s.vh.vh * qv
        out[7, row, k] = s.obs.w * w_lsb
        out[8, row, k] = s.te_hat * qt
        out[9, row, k] = s.obs.tl * qt
        out[10, row, k] = s.iq_ref * qi
        out[11, row, k] = s.demod.e * 2.0**-Q_ERR
        out[12, row, k] = theta_used[k] * two_pi_32


def _per_motor(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ParameterError(f"closed_loop: {name} must be a scalar or shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"closed_loop: {name} must be finite")
    return a


def _per_tick(x, n_ticks: int, n: int, name: str) -> np.ndarray:
    """Broadcast a scalar, (n,) or (n_ticks, n) input to (n_ticks, n) float64."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2:
        if a.shape != (n_ticks, n):
            raise ParameterError(
                f"closed_loop: {name} must be a scalar, ({n},) or ({n_ticks}, {n}), got {a.shape}"
            )
        out = a
    else:
        out = np.broadcast_to(_per_motor(a, n, name), (n_ticks, n))
    if not np.all(np.isfinite(out)):
        raise ParameterError(f"closed_loop: {name} must be finite")
    return out


@dataclass
class Block:
    """What ``Runner.advance`` returns: per-tick arrays (n_ticks, n) in SI units and the
    observation the controller's next slow task will form (obs int16 (n, 6), obs_lsb: SI value
    of one LSB per entry, formats.Q_OBS)."""

    obs: np.ndarray
    obs_lsb: tuple
    V_h: np.ndarray  # V, carrier amplitude per tick
    theta_e: np.ndarray  # rad, true electrical angle per tick
    theta_e_hat: np.ndarray  # rad, estimate used at that tick
    T_e: np.ndarray  # N·m, true torque per tick
    i_d_meas: np.ndarray  # A, measured estimated-frame currents (incl. carrier)
    i_q_meas: np.ndarray
    v_d: np.ndarray  # V, commanded estimated-frame voltages (incl. carrier)
    v_q: np.ndarray
    w_e_hat: np.ndarray  # rad/s, estimated electrical speed per tick
    w_e: np.ndarray  # rad/s, true electrical speed per tick
    i_d: np.ndarray  # A, true rotor-frame currents per tick
    i_q: np.ndarray


class Runner:
    """Plant + golden controller for n motors, stepped in blocks with state kept between calls.

    ``Runner(pars, ctrl_pars, n, seed, plant_overrides)``: pars is the plant (and, unless
    ``ctrl_sim_pars`` is given, the controller's nominal model); plant_overrides are Plant's
    per-motor R_s, L_d, L_q, sigma_i. ``ctrl_pars`` may be one CtrlPars or a sequence of n.
    ``actor``: the embedded actor's integer model (mlp.MlpModel) for policy "actor", one for
    every motor; None (mlp.EMPTY) otherwise.
    """

    def __init__(
        self,
        pars: SimPars,
        ctrl_pars: CtrlPars | list[CtrlPars] | None = None,
        n: int = 1,
        seed: int = 0,
        plant_overrides: dict | None = None,
        ctrl_sim_pars: SimPars | None = None,
        actor: mlp.MlpModel | None = None,
    ) -> None:
        self.pars = pars
        self.actor = mlp.EMPTY if actor is None else actor
        self.n = int(n)
        self.ctrl_pars = ctrl_pars or CtrlPars()
        self.plant = Plant(pars, self.n, seed, **(plant_overrides or {}))
        model = ctrl_sim_pars or pars
        if isinstance(self.ctrl_pars, CtrlPars):
            self.cfgs = build_cfg(self.ctrl_pars, model, self.n)
        else:
            if len(self.ctrl_pars) != self.n:
                raise ParameterError(
                    f"closed_loop.Runner: {len(self.ctrl_pars)} CtrlPars for {self.n} motors"
                )
            self.cfgs = np.concatenate([build_cfg(cp, model, 1) for cp in self.ctrl_pars])
        self.states = np.zeros(self.n, dtype=ctrl.ctrl_state_t)
        self.inps = np.zeros(self.n, dtype=ctrl.ctrl_in_t)
        self.outs = np.zeros(self.n, dtype=ctrl.ctrl_out_t)
        self._duty = np.full((self.n, 3), 0.5)
        self._theta_used = np.zeros(self.n, dtype=np.int64)
        self._status = np.zeros(self.n, dtype=np.int32)
        self._w_lsb = speed_lsb(pars.timing.T_s)
        self._rpm_to_bapt = pars.motor.n_p * 2 * math.pi / 60 / self._w_lsb
        self._meas = None
        self.k = 0

    def reset(self, theta_e=0.0, w_m=0.0, seed: int | None = None, *, vh0=None, mask=None) -> None:
        """Plant at rest state (currents 0) with electrical angle theta_e (rad, scalar or (n,),
        within ±45° e of the controller's initial estimate 0) and speed w_m (rad/s); the
        controller re-initialized (theta_hat = 0); seed restarts the sensor noise.

        vh0: initial carrier amplitude V_h (V, scalar or (n,)); it is written into the cfg's
        vh_fixed, the initial amplitude of every policy (and the amplitude of policy fixed);
        None keeps the cfg's. mask (bool (n,)): restart only these motors (Plant.reset with
        mask: the others' plant, controller, cfg and noise streams stay untouched; seed must
        be None; the tick count k runs on); values of theta_e, w_m, vh0 outside the mask are
        ignored."""
        sel = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if sel.shape != (self.n,):
            raise ParameterError(f"closed_loop.reset: mask must have shape ({self.n},)")
        th = _per_motor(theta_e, self.n, "theta_e")
        err = np.angle(np.exp(1j * th[sel]))
        if np.any(np.abs(err) > math.pi / 4 + 1e-12):
            raise ParameterError(
                "closed_loop.reset: theta_e must be within ±45° e of the initial estimate 0 "
                "(start-up assumption, no polarity detection)"
            )
        w = _per_motor(w_m, self.n, "w_m")
        if vh0 is not None:
            v = _per_motor(vh0, self.n, "vh0")[sel]
            if np.any(v <= 0) or np.any(v > 16.0):
                raise ParameterError(f"closed_loop.reset: vh0 must be in (0, 16] V, got {v}")
            self.cfgs["vh"]["vh_fixed"][sel] = np.floor(v * 2**Q_V + 0.5).astype(np.int32)
        meas = self.plant.reset(
            w_m=w, theta_m=th / self.pars.motor.n_p, seed=seed, mask=None if mask is None else sel
        )
        ctrl.init_masked(self.states, self.cfgs, self.actor, sel, self._status)
        bad = np.flatnonzero(self._status * sel)
        if bad.size:
            code = int(self._status[bad[0]])
            raise ParameterError(
                f"closed_loop: ctrl.init failed on motor {bad[0]}: status {code} "
                f"({STATUS_NAMES.get(code, '?')})"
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
        ctrl.form_obs_all(self.states, self.cfgs, out)
        return out

    def get_state(self) -> dict:
        """Everything needed to continue exactly: {"plant": Plant.get_state(), "ctrl": records
        as raw bytes (states, cfgs, inps), duties in flight, tick count k}."""
        return {
            "plant": self.plant.get_state(),
            "ctrl": {
                "states": self.states.view(np.uint8).copy(),
                "cfgs": self.cfgs.view(np.uint8).copy(),
                "inps": self.inps.view(np.uint8).copy(),
                "duty": self._duty.copy(),
                "k": self.k,
            },
        }

    def set_state(self, state: dict) -> None:
        """Restore what get_state returned (from a Runner of the same n, pars and tuning)."""
        try:
            self.plant.set_state(state["plant"])
            cs = state["ctrl"]
            for name in ("states", "cfgs", "inps"):
                mine = getattr(self, name).view(np.uint8)
                raw = np.asarray(cs[name], dtype=np.uint8)
                if raw.shape != mine.shape:
                    raise ParameterError(
                        f"closed_loop.set_state: {name} has {raw.size} bytes, expected {mine.size}"
                    )
                mine[:] = raw
            duty = np.asarray(cs["duty"], dtype=np.float64)
            if duty.shape != self._duty.shape:
                raise ParameterError(f"closed_loop.set_state: duty has shape {duty.shape}")
            self._duty[:] = duty
            self.k = int(cs["k"])
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ParameterError):
                raise
            raise ParameterError(f"closed_loop.set_state: bad state ({e!r})") from e
        self._meas = self.plant.measurement

    def advance(self, n_ticks: int, w_ref_rpm=0.0, T_L=0.0, dvh_ext=0.0, record: bool = True):
        """Run n_ticks ticks. w_ref_rpm (mechanical rpm), T_L (N·m), dvh_ext (V per slow task,
        used by policy 'external'): scalar, (n,) or (n_ticks, n). Returns a Block (record=True)
        or None."""
        if self._meas is None:
            raise ParameterError("closed_loop.Runner: call reset() before advance()")
        n_ticks = int(n_ticks)
        if n_ticks < 1:
            raise ParameterError(f"closed_loop.advance: n_ticks must be >= 1, got {n_ticks}")
        w_ref = _per_tick(w_ref_rpm, n_ticks, self.n, "w_ref_rpm") * self._rpm_to_bapt
        w_ref = np.floor(w_ref + 0.5).astype(np.int32)
        load = _per_tick(T_L, n_ticks, self.n, "T_L")
        dvh = np.floor(_per_tick(dvh_ext, n_ticks, self.n, "dvh_ext") * 2**Q_V + 0.5)
        dvh = np.clip(dvh, -(2**31), 2**31 - 1).astype(np.int32)
        rec = self._new_record(n_ticks) if record else None
        for i in range(n_ticks):
            if rec is not None:
                self._record_plant(rec, i, load[i])
            _control_tick(
                self.states, self.cfgs, self.actor, self.inps, self.outs, self._meas.adc,
                w_ref[i], dvh[i], self._duty, self._theta_used,
            )  # fmt: skip
            if rec is not None:
                _record_ctrl(self.states, self._theta_used, i, rec["ctrl"], self._w_lsb)
                rec["w_ref"][i] = w_ref[i] * self._w_lsb
            self._meas = self.plant.step(self._duty, load[i])
            if rec is not None:
                rec["v_alpha"][i] = self.plant.v_alpha
                rec["v_beta"][i] = self.plant.v_beta
            self.k += 1
        if rec is None:
            return None
        return rec

    def _new_record(self, n_ticks: int) -> dict:
        shape = (n_ticks, self.n)
        rec = {key: np.zeros(shape) for key in ("i_d", "i_q", "w_e", "w_m", "theta_e", "T_e")}
        for key in ("T_L", "w_ref", "v_alpha", "v_beta"):
            rec[key] = np.zeros(shape)
        rec["ctrl"] = np.zeros((len(_CTRL_KEYS), n_ticks, self.n))
        rec["t"] = (self.k + np.arange(n_ticks)) * self.pars.timing.T_s
        return rec

    def _record_plant(self, rec: dict, i: int, load: np.ndarray) -> None:
        p = self.plant
        rec["i_d"][i] = p.i_d
        rec["i_q"][i] = p.i_q
        rec["w_m"][i] = p.w_m
        rec["w_e"][i] = p.w_m * self.pars.motor.n_p
        rec["theta_e"][i] = p.theta_e
        rec["T_e"][i] = p.T_e
        rec["T_L"][i] = load

    def block(self, n_ticks: int, w_ref_rpm=0.0, T_L=0.0, dvh_ext=0.0) -> Block:
        """advance() returning a Block: what an environment needs per action."""
        rec = flatten(self.advance(n_ticks, w_ref_rpm, T_L, dvh_ext, record=True))
        return Block(
            obs=self.observation(),
            obs_lsb=OBS_LSB,
            V_h=rec["V_h"],
            theta_e=rec["theta_e"],
            theta_e_hat=rec["theta_e_hat"],
            T_e=rec["T_e"],
            i_d_meas=rec["i_d_meas"],
            i_q_meas=rec["i_q_meas"],
            v_d=rec["v_d"],
            v_q=rec["v_q"],
            w_e_hat=rec["w_e_hat"],
            w_e=rec["w_e"],
            i_d=rec["i_d"],
            i_q=rec["i_q"],
        )


def flatten(rec: dict) -> dict:
    """A raw record from Runner.advance -> {key: array} with every TRACE_KEYS entry."""
    out = {k: v for k, v in rec.items() if k != "ctrl"}
    for j, key in enumerate(_CTRL_KEYS):
        out[key] = rec["ctrl"][j]
    return out


def _profile_values(profile, t: np.ndarray, name: str) -> np.ndarray:
    """Evaluate a profile (number, string in sim/profiles.py syntax, object with .at(t), or
    callable) at the times t."""
    if isinstance(profile, str):
        from pirlhfi.sim import profiles

        profile = profiles.parse(profile)
    if hasattr(profile, "at"):
        v = profile.at(t)
    elif callable(profile):
        v = profile(t)
    else:
        v = np.full(t.shape, float(profile))
    v = np.broadcast_to(np.asarray(v, dtype=np.float64), t.shape)
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"closed_loop.run: {name} profile gives non-finite values")
    return v


def run(
    pars: SimPars,
    ctrl_pars: CtrlPars | None,
    speed_profile,
    load_profile,
    duration: float,
    n: int = 1,
    seed: int = 0,
    record: bool = True,
    plant_overrides: dict | None = None,
    theta_e0: float = 0.0,
    ctrl_sim_pars: SimPars | None = None,
    progress: bool = False,
    actor: mlp.MlpModel | None = None,
):
    """One scenario: speed reference (rpm) and load (N·m) profiles over duration (s).

    Returns (trace, runner): trace is {key: (K, n) array} (TRACE_KEYS, 't' is (K,)) or None
    when record is False (the fast path); runner holds the final plant and controller states.
    actor: the embedded actor's model for ctrl_pars.policy "actor" (see Runner).
    """
    runner = Runner(pars, ctrl_pars, n, seed, plant_overrides, ctrl_sim_pars, actor)
    runner.reset(theta_e=theta_e0)
    trace = drive(runner, speed_profile, load_profile, duration, record, progress, "closed loop")
    return trace, runner


def drive(
    runner: Runner,
    speed_profile,
    load_profile,
    duration: float,
    record: bool = True,
    progress: bool = False,
    desc: str = "closed loop",
) -> dict | None:
    """Advance a reset runner over ``duration`` s with the speed reference (rpm) and load
    (N·m) profiles, the same for every motor, in 0.1 s chunks; returns the concatenated
    trace ({key: (K, n)}) or None when record is False."""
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
    rng = range(0, K, chunk)
    if progress:
        from tqdm import tqdm

        rng = tqdm(rng, desc=desc, unit="ms", unit_scale=chunk * T_s * 1e3)
    for k0 in rng:
        k1 = min(K, k0 + chunk)
        w_c = np.repeat(w[k0:k1, None], n, axis=1)
        l_c = np.repeat(load[k0:k1, None], n, axis=1)
        r = runner.advance(k1 - k0, w_c, l_c, 0.0, record=record)
        if record:
            parts.append(flatten(r))
    if not record:
        return None
    return {key: np.concatenate([p[key] for p in parts], axis=0) for key in parts[0]}
