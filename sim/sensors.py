"""Current, speed and DC-link sensing: Gaussian noise, first-order IIR, phase-current ADC.

At each sample instant (the start of a control period) the true stationary-frame current gets
additive zero-mean Gaussian noise of std sigma_i on each of alpha and beta (isotropic, so the
same noise on i_d and i_q in any frame), is filtered by ``y += a (x − y)`` with
``a = 1 − exp(−2π f_iir T_s)``, turned into phase currents and quantized:
``code = clip(floor(i / LSB + 0.5) + 2^(bits−1), 0, 2^bits − 1)``, ``LSB = 2 adc_range / 2^bits``.
The measured mechanical speed is ``w_m + N(0, sigma_w)`` (logged; HFI does not use it).
The DC-link voltage (the motor's V_dc) gets additive white noise of std sigma_vdc and is
quantized by an ADC of the same bits over 0..2 V_dc,nom (inverter.V_dc; no analog filter):
``code = clip(floor(v / LSB_v + 0.5), 0, 2^bits − 1)``, ``LSB_v = 2 V_dc,nom / 2^bits``.

Noise: the four standard normals (alpha, beta, speed, DC link) of motor k at the plant's j-th
sample are ``noise.normals4`` of (seed, k, j) (the first three are ``normals3``'s; sim/noise.py:
Philox4x32-10 counter-based, no per-motor generator state), so a motor's noise depends on (seed, k, j) only, never on the number of
motors, the order in which motors are stepped, or threads.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pirlhfi.sim.params import SimPars

_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def adc_code(i, lsb, mid, top):
    """ADC code of a current i in A: clip(floor(i / lsb + 0.5) + mid, 0, top)."""
    c = math.floor(i / lsb + 0.5) + mid
    return min(max(c, 0.0), top)


def iir_coeff(pars: SimPars) -> float:
    """First-order IIR gain a = 1 − exp(−2π f_iir T_s) (dimensionless)."""
    return 1.0 - math.exp(-2.0 * math.pi * pars.sensors.f_iir * pars.timing.T_s)


def adc_lsb(pars: SimPars) -> float:
    """Current per ADC code in A: 2 adc_range / 2^bits."""
    return 2.0 * pars.sensors.adc_range / (1 << pars.sensors.adc_bits)


def vdc_lsb(pars: SimPars) -> float:
    """DC-link voltage per ADC code in V: 2 inverter.V_dc / 2^bits (full scale twice nominal)."""
    return 2.0 * pars.inverter.V_dc / (1 << pars.sensors.adc_bits)


def vdc_to_volts(pars: SimPars, code) -> np.ndarray:
    """Inverse of the DC-link quantizer (to the code centre), in V; for tests."""
    return np.asarray(code, float) * vdc_lsb(pars)


def adc_to_current(pars: SimPars, code) -> np.ndarray:
    """Inverse of the quantizer (to the code centre), in A; for tests and float baselines."""
    return (np.asarray(code, float) - (1 << (pars.sensors.adc_bits - 1))) * adc_lsb(pars)
