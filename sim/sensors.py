"""Current and speed sensing: Gaussian noise, first-order IIR, phase-current ADC; seeded streams.

At each sample instant (the start of a control period) the true stationary-frame current gets
additive zero-mean Gaussian noise of std sigma_i on each of alpha and beta (isotropic, so the
same noise on i_d and i_q in any frame), is filtered by ``y += a (x − y)`` with
``a = 1 − exp(−2π f_iir T_s)``, turned into phase currents and quantized:
``code = clip(floor(i / LSB + 0.5) + 2^(bits−1), 0, 2^bits − 1)``, ``LSB = 2 adc_range / 2^bits``.
The measured mechanical speed is ``w_m + N(0, sigma_w)`` (logged; HFI does not use it).

Noise streams: motor k of a plant seeded with ``seed`` draws from
``numpy.random.Generator(PCG64(SeedSequence(seed, spawn_key=(k,))))``, the k-th child of
``SeedSequence(seed).spawn(...)``, so its noise depends on (seed, k) only, never on the number
of motors. Each draw is 3 standard normals (alpha, beta, speed) per motor per sample.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pirlhfi.sim.params import SimPars

_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

CHUNK = 256  # samples pre-drawn per motor per refill
N_DRAWS = 3  # standard normals per motor per sample: alpha, beta, speed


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


def adc_to_current(pars: SimPars, code) -> np.ndarray:
    """Inverse of the quantizer (to the code centre), in A; for tests and float baselines."""
    return (np.asarray(code, float) - (1 << (pars.sensors.adc_bits - 1))) * adc_lsb(pars)


def motor_generator(seed: int, k: int) -> np.random.Generator:
    """The noise generator of motor k: the k-th spawned child of SeedSequence(seed)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(k,))))


class NoiseStreams:
    """Per-motor standard-normal draws, pre-generated CHUNK samples at a time.

    ``buffer[k, j, :]`` holds the 3 draws of motor k for the j-th sample of the current chunk;
    ``take()`` returns the index of the next sample, refilling every motor's chunk when spent.
    """

    def __init__(self, seed: int, n: int) -> None:
        self.generators = [motor_generator(seed, k) for k in range(n)]
        self.buffer = np.empty((n, CHUNK, N_DRAWS))
        self.index = CHUNK

    def take(self) -> int:
        """Index j of the next sample in ``buffer[:, j, :]`` (refills when the chunk is spent)."""
        if self.index == CHUNK:
            for k, g in enumerate(self.generators):
                g.standard_normal(out=self.buffer[k])
            self.index = 0
        j = self.index
        self.index += 1
        return j
