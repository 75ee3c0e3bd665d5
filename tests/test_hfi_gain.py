"""The HF loop gain the start-up pulses measure (sim/fw_ref/startup.py, "HF loop gain"): the
pulses' |B_2| against the model's gives the factor by which the demodulator's normalization
misjudges the motor's carrier signal, and with it a controller whose L_d, L_q are off keeps
the lock at standstill under the campaign's highest sensor noise where without it the HF loop
(its gain the model's error of 1/L_d − 1/L_q) loses it."""

from dataclasses import replace

import numpy as np
import pytest

from pirlhfi.sim import loop, metrics, presets
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.params import DSaturationPars

LINEAR = presets.plant("table1")
DSAT = LINEAR.with_changes(motor=replace(LINEAR.motor, d_saturation=DSaturationPars(L_ratio=0.75)))
MODELS = [
    (0.8, 1.2),
    (0.8, 1.0),
    (1.2, 1.0),
    (1.15, 0.85),
    (1.0, 0.8),
    (1.0, 1.2),
    (1.0, 1.0),
]  # L_d, L_q
NOISY = [(1.2, 1.0), (1.15, 0.85), (1.0, 0.8)]  # the models whose HF loop gain is 2-4 x


def _standstill(pars, models, su_gain, noise, angles_deg, v_pred=True):
    """Controllers tuned for the (L_d, L_q) factors of models on the plant pars at w* = 0 for
    0.4 s with the sensor noise times noise (CtrlPars.hfi_v_pred v_pred): (the measured
    hfi_gain, the largest |angle error| in ° e after 50 ms) per motor."""
    m = pars.motor
    cfgs = [build_cfgs(CtrlPars(su_gain=su_gain, hfi_v_pred=v_pred),
                       pars.with_changes(motor=replace(m, L_d=m.L_d * fd, L_q=m.L_q * fq)), 1)
            for fd, fq in models]  # fmt: skip
    sigma = np.full(len(models), pars.sensors.sigma_i * noise)
    tr, r = loop.run(pars, loop.GoldenController(np.concatenate(cfgs)), "0", "0", 0.4,
                     n=len(models), seed=1, theta_e0=np.radians(angles_deg),
                     plant_overrides={"sigma_i": sigma})  # fmt: skip
    err = np.degrees(metrics.position_error(tr["theta_e"], tr["theta_e_hat"]))
    k0 = round(0.05 / pars.timing.T_s)
    return r.controller.states["su"]["hfi_gain"] / 2**16, np.max(np.abs(err[k0:]), axis=0)


def _saliency_ratio(fd, fq):
    """(1/L_d − 1/L_q) of the model over the motor's (the first-order carrier signal), moved
    towards 1 by the dead band of 1/8 (startup.py hfi_gain)."""
    m = LINEAR.motor
    r = (1 / (m.L_d * fd) - 1 / (m.L_q * fq)) / (1 / m.L_d - 1 / m.L_q)
    return r / 1.125 if r > 1.125 else r * 1.125 if r < 1 / 1.125 else 1.0


@pytest.mark.parametrize(("pars", "tol"), [(LINEAR, 0.05), (DSAT, 0.15)])
def test_the_pulses_measure_the_models_saliency_error(pars, tol):
    """hfi_gain within 5 % of the model's 1/L_d − 1/L_q over the motor's (linear magnetics),
    15 % with the d-axis saturation (the pulses see the incremental L_d of ±0.25 I_n), each
    through the dead band; the exact model's is 1."""
    gain, _ = _standstill(pars, MODELS, True, 1.0, [0.0] * len(MODELS))
    want = np.array([_saliency_ratio(fd, fq) for fd, fq in MODELS])
    assert np.all(np.abs(gain / want - 1) < tol), (gain, want)
    assert gain[-1] == 1.0


def test_su_gain_off_keeps_the_models_normalization():
    gain, _ = _standstill(LINEAR, MODELS[:2], False, 1.0, [0.0, 0.0])
    assert np.all(gain == 1.0)


@pytest.mark.parametrize("v_pred", [False, True])
def test_a_model_with_the_wrong_saliency_keeps_the_lock_at_standstill_only_with_the_gain(v_pred):
    """Table 1 with d-axis saturation, noise x 2, the models of NOISY (HF loop gain 2-4 x the
    design's without the correction) from eight start angles each: none goes beyond 45° e with
    the gain. Without it, and without the demodulator's voltage prediction (CtrlPars.hfi_v_pred,
    which takes the current loop's answer to the noise out of the HF signal), at least two
    thirds do (measured 20 of 24); with the prediction fewer do (measured 6 of 24) and the
    gain still keeps them all (the exact model loses none either way at this noise)."""
    angles = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
    models = [mod for mod in NOISY for _ in angles]
    _, with_gain = _standstill(DSAT, models, True, 2.0, angles * len(NOISY), v_pred)
    assert np.all(with_gain < 45.0), with_gain
    if not v_pred:
        _, without = _standstill(DSAT, models, False, 2.0, angles * len(NOISY), v_pred)
        assert np.sum(without > 45.0) >= 16, without
