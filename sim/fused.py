"""Plant + golden controller over a block of ticks in one numba call: the fast path of
sim/loop.py's Runner for its GoldenController.

The same arithmetic as the loop's tick by tick path (Controller.tick, then Plant.step): per tick
the controller steps every motor on the latest ADC codes, its duties go to plant.step_range,
which samples the codes of the next tick. Motors are independent, so the block runs tile by
tile (plant.TILE motors: their plant and controller state stay in the cache over all ticks of
the block), and the tiles can run on several threads (``parallel``) with the same result.
tests/test_loop.py checks the two paths agree bit for bit. No ``fastmath`` (no FMA contraction),
as in sim/plant.py: the same numbers whatever CPU numba compiles for.

Recording (``record``): before each tick the true state (i_d, i_q, w_m, theta_m, T_e) into
rec[0:5], after it the applied voltage (v_alpha, v_beta) into rec[5:7], and the controller
quantities RECORDED into rec_ctrl (``record_ctrl``), all (rows, n_ticks, n).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pirlhfi.sim import plant
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.fw_ref.formats import DUTY_ONE, Q_ERR, Q_I, Q_T, Q_V

__all__ = ["PLANT_ROWS", "RECORDED", "record_ctrl", "run_block"]

# plant quantities of rec, in row order: state before the tick, voltage over it
PLANT_ROWS = ("i_d", "i_q", "w_m", "theta_m", "T_e", "v_alpha", "v_beta")
# controller quantities recorded per tick, in the order record_ctrl writes them
RECORDED = ("i_d_meas", "i_q_meas", "v_d", "v_q", "v_alpha_cmd", "v_beta_cmd", "V_h", "w_e_hat")
RECORDED += ("T_e_hat", "T_L_hat", "i_q_ref", "err_demod", "theta_e_hat", "carrier_phase")
RECORDED += ("mode", "blend", "lock_events", "theta_emf", "V_h_policy", "fault")

_TWO_PI_32 = 2.0 * math.pi / 4294967296.0


@numba.njit(cache=True, nogil=True, inline="always")
def record_ctrl(s, theta_used, phase_used, out, row, k, w_lsb) -> None:
    """The controller quantities of motor k's tick (SI) into out[:, row, k] (order RECORDED):
    s its state after the tick, theta_used / phase_used the angle estimate and carrier phase
    the tick used (read before it), w_lsb rad/s per BAPT."""
    out[0, row, k] = s.i_d * 2.0**-Q_I
    out[1, row, k] = s.i_q * 2.0**-Q_I
    out[2, row, k] = s.v_d * 2.0**-Q_V
    out[3, row, k] = s.v_q * 2.0**-Q_V
    out[4, row, k] = s.v_alpha * 2.0**-Q_V
    out[5, row, k] = s.v_beta * 2.0**-Q_V
    out[6, row, k] = s.vh_app * 2.0**-Q_V  # the carrier applied: V_h (1 - blend)
    out[7, row, k] = s.obs.w * w_lsb
    out[8, row, k] = s.te_hat * 2.0**-Q_T
    out[9, row, k] = s.obs.tl * 2.0**-Q_T
    out[10, row, k] = s.iq_ref * 2.0**-Q_I
    out[11, row, k] = s.demod.e * 2.0**-Q_ERR
    out[12, row, k] = theta_used * _TWO_PI_32
    out[13, row, k] = phase_used * _TWO_PI_32
    out[14, row, k] = s.mode
    out[15, row, k] = s.blend * 2.0**-15
    out[16, row, k] = s.lock.events
    out[17, row, k] = s.emf.theta * _TWO_PI_32
    out[18, row, k] = s.vh.vh * 2.0**-Q_V  # the amplitude law's V_h
    out[19, row, k] = s.fault.code


_kernel = numba.njit(cache=True, nogil=True, error_model="numpy")


@_kernel
def _run_tile(k0, k1, pk, ck, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb) -> None:
    """Motors k0 <= k < k1 (uint64) over the block: pk the plant's arrays and settings, ck the
    controller's (see run_block)."""
    st, pending, duty, codes, z, adc, vdc, p, key0, key1, j0, n_sub, delay, sat = pk
    states, cfgs, actor, ins, outs, duty_out = ck
    inv = 1.0 / DUTY_ONE
    for i in range(w_ref.shape[0]):
        for k in range(k0, k1):
            s, inp = states[k], ins[k]
            for a in range(3):
                inp.adc[a] = codes[a, k]
            inp.adc_vdc = codes[3, k]
            inp.w_ref = w_ref[i, k]
            inp.vh_cmd = cmd[i, k]
            theta, phase = s.obs.theta, s.carrier.phase
            if record:
                rec[0, i, k] = st[plant.I_D, k]
                rec[1, i, k] = st[plant.I_Q, k]
                rec[2, i, k] = st[plant.W_M, k]
                rec[3, i, k] = st[plant.TH_M, k]
                rec[4, i, k] = st[plant.T_E, k]
            ctrl.step(s, cfgs[k], actor, inp, outs[k])
            for a in range(3):
                duty[a, k] = outs[k].duty[a] * inv
            if record:
                record_ctrl(s, theta, phase, rec_ctrl, i, k, w_lsb)
        j = j0 + np.uint64(i)
        plant.step_range(
            st, pending, duty, load, i, p, key0, key1, j, z, codes, n_sub, delay, sat, k0, k1
        )
        if record:
            for k in range(k0, k1):
                rec[5, i, k] = st[plant.V_AL, k]
                rec[6, i, k] = st[plant.V_BE, k]
    plant.adc_range(codes, adc, vdc, k0, k1)
    for k in range(k0, k1):
        for a in range(3):
            duty_out[k, a] = duty[a, k]


@_kernel
def _run_serial(pk, ck, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb) -> None:
    n = pk[0].shape[1]
    for t in range(0, n, plant.TILE):
        k0, k1 = np.uint64(t), np.uint64(min(n, t + plant.TILE))
        _run_tile(k0, k1, pk, ck, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb)


@numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def _run_parallel(pk, ck, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb) -> None:
    n = pk[0].shape[1]
    n_tiles = (n + plant.TILE - 1) // plant.TILE
    states, cfgs, actor, ins, outs, duty_out = ck
    # a thread's work may not capture a tuple of arrays: the actor's fields, rebuilt per tile
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14 = actor
    for t in numba.prange(n_tiles):
        k0 = np.uint64(t * plant.TILE)
        k1 = np.uint64(min(n, (t + 1) * plant.TILE))
        model = mlp.MlpModel(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14)
        ck_t = (states, cfgs, model, ins, outs, duty_out)
        _run_tile(k0, k1, pk, ck_t, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb)


def run_block(
    p: plant.Plant, c, w_ref, load, cmd, duty_out, record: bool, w_lsb: float, parallel: bool
):
    """Run w_ref.shape[0] ticks of plant p with the golden controller c (a loop.GoldenController:
    states, cfgs, actor, ins, outs) on every motor; w_ref (BAPT), cmd (Q10 V) int32 and load
    (N·m) float64, all (n_ticks, n) C-contiguous; duty_out (n, 3) receives the last duties.
    Advances the plant's tick and sample counts. Returns (rec, rec_ctrl) (see the module
    docstring), or (None, None) without record."""
    n_ticks, n = w_ref.shape
    if record:
        rec = np.zeros((len(PLANT_ROWS), n_ticks, n))
        rec_ctrl = np.zeros((len(RECORDED), n_ticks, n))
    else:
        rec = rec_ctrl = np.zeros((0, 0, 0))
    pk, ck = p.kernel_args(), (c.states, c.cfgs, c.actor, c.ins, c.outs, duty_out)
    run = _run_parallel if parallel else _run_serial
    run(pk, ck, w_ref, load, cmd, record, rec, rec_ctrl, w_lsb)
    p.advanced(n_ticks)
    return (rec, rec_ctrl) if record else (None, None)
