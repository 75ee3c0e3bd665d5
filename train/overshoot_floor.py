"""The physical floor of the speed overshoot after an overhauling load step (issue 23): the
smallest rise any speed controller could get with this drive's loop and 1 ms slow task.

A load step that pushes the rotor along its direction of rotation accelerates it by
ΔT / J until the motor's torque has come down to the new load. The fastest possible answer of
a controller that runs in the slow task: at the first slow task after the step (``delay_ticks``
later, 0 at best, n_slow − 1 at worst) it commands the full braking current −i_max at once;
that command passes the per-tick i_q* low-pass (2^-iq_filt_shift), one tick of the modulator's
delay and the current loop (first order at cur_bw_hz: its PI's zero cancels the R-L pole), and
the torque is K_t i_q (i_d = 0). ``rise_rpm`` integrates J dω/dt = T_e − T_L per tick (T_s)
until T_e reaches the new load: the speed's rise above its value at the step, in rpm
(mechanical). Nothing the speed estimate needs to see the step (the observer's lag, noise) is
in it, so a real controller can only do worse; friction (a few % of T_n) is left out.

``floor_top_rpm``: per campaign case (train/campaign_gen.py), the largest |ω*(t_k)| + the floor
of step k (its rise, rpm) over the case's load steps that push along the reference's
direction; train/campaign.py calls a runaway unavoidable when even that exceeds its bound
1.2 × peak + 100 rpm (else it is the controller's).
"""

from __future__ import annotations

import math

from pirlhfi.sim import profiles
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.params import SimPars

__all__ = ["floor_top_rpm", "load_steps", "rise_rpm"]

RPM = 60.0 / (2.0 * math.pi)
MAX_S = 0.2  # s simulated at most (a step the current limit cannot hold never ends)


def rise_rpm(
    pars: SimPars, cp: CtrlPars, t_from: float, t_to: float, delay_ticks: int = 0
) -> float:
    """The floor's speed rise (rpm, mechanical, >= 0) after the load steps from t_from to t_to
    (N·m; the rotor turns forward, so t_to < t_from drives it), the motor holding t_from
    before; inf if |t_to| exceeds the torque of i_max (no controller can hold it)."""
    m, T_s = pars.motor, pars.timing.T_s
    k_t = 1.5 * m.n_p * m.psi_f
    t_max = cp.i_max_pu * m.i_n * k_t
    if t_to >= t_from:
        return 0.0
    if -t_to >= t_max:
        return math.inf
    a_cur = 1.0 - math.exp(-2.0 * math.pi * cp.cur_bw_hz * T_s)
    a_filt = 2.0**-cp.iq_filt_shift
    delay = pars.inverter.delay_periods
    cmd = filt = i_q = t_from / k_t
    queue = [filt] * delay  # the modulator's delay: the current loop acts on a late command
    w = 0.0  # the rise: it grows while the motor's torque is below the load's
    for k in range(int(MAX_S / T_s)):
        if k == delay_ticks:
            cmd = -t_max / k_t
        filt += (cmd - filt) * a_filt
        queue.append(filt)
        i_q += (queue.pop(0) - i_q) * a_cur
        w += (k_t * i_q - t_to) / m.J * T_s
        if k_t * i_q <= t_to:
            return w * RPM
    return math.inf


def load_steps(load: str) -> list[tuple[float, float, float]]:
    """(t, before, after) of each step of a pwl load profile (N·m)."""
    p = profiles.parse(load)
    ts, vs = p.times, p.values
    return [
        (ts[k], vs[k - 1], vs[k])
        for k in range(1, len(ts))
        if ts[k] == ts[k - 1] and vs[k] != vs[k - 1]
    ]


def floor_top_rpm(
    pars: SimPars, cp: CtrlPars, speed: str, load: str, delay_ticks: int = 0
) -> float:
    """The floor of a case's top speed (rpm): the largest |ω*(t_k)| + the floor's rise after
    load step k, over the steps of the pwl load profile (N·m) that push the rotor along the
    speed reference's direction (speed: a profile spec, rpm); 0 without load steps."""
    ref = profiles.parse(speed)
    top = 0.0
    for t, before, after in load_steps(load):
        w_ref = float(ref.at(t))
        sign = 1.0 if w_ref >= 0.0 else -1.0  # the rotor's direction: the reference's
        rise = rise_rpm(pars, cp, sign * before, sign * after, delay_ticks)
        top = max(top, abs(w_ref) + rise)
    return top
