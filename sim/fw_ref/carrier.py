"""HF carrier phase accumulator; C twin ``fw_carrier.c``.

phase (uint32, 2^32 = one carrier period) advances by inc = floor(2^32 f_h T_s + 0.5) per tick,
so a non-integer number of samples per period (8.33 at 1.2 kHz, 10 kHz) is exact on average;
the frequency error of the rounded increment is |inc - 2^32 f_h T_s| / (2^32 T_s) Hz
(1.1e-6 Hz at the defaults, see ``frequency_error_hz``).
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref.qmath import wrap_u32
from pirlhfi.sim.fw_ref.status import ERR_CARRIER, OK

carrier_cfg_t = np.dtype(
    [
        ("inc", np.uint32),  # phase increment per tick, binary angle (2^32 = one carrier period)
    ],
    align=True,
)

carrier_state_t = np.dtype(
    [
        ("phase", np.uint32),  # carrier phase of the current tick, binary angle
    ],
    align=True,
)

_jit = numba.njit(cache=True, nogil=True)


def increment(f_h: float, T_s: float) -> int:
    """The rounded phase increment for carrier frequency f_h (Hz) at period T_s (s)."""
    return int(np.floor(f_h * T_s * 2.0**32 + 0.5))


def frequency_error_hz(f_h: float, T_s: float) -> float:
    """Realized minus requested carrier frequency (Hz) of the rounded increment."""
    return increment(f_h, T_s) / (2.0**32 * T_s) - f_h


@_jit
def init(s, c) -> np.int64:
    """Phase 0; return status.ERR_CARRIER if inc is 0 or >= 2^31 (carrier at or above
    Nyquist), else status.OK."""
    s.phase = 0
    if np.int64(c.inc) == 0 or np.int64(c.inc) >= np.int64(1) << np.int64(31):
        return np.int64(ERR_CARRIER)
    return np.int64(OK)


@_jit
def step(s, c) -> np.int64:
    """Return this tick's phase and advance the accumulator by inc (mod 2^32)."""
    ph = np.int64(s.phase)
    s.phase = wrap_u32(ph + np.int64(c.inc))
    return ph
