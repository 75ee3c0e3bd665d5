"""Status codes of the golden controller; C twin ``fw_status_t`` (firmware_c/include/fw_types.h).

One convention for every init and validate function on both sides: ``OK`` (0), or the code of
the part that is invalid. A block's ``init`` returns its own code (pi.init ``ERR_PI``, bpf.init
``ERR_BPF``, carrier.init ``ERR_CARRIER``, demod.init ``ERR_DEMOD``, observer.init
``ERR_OBSERVER``, vh_law.init ``ERR_VH``, startup.init ``ERR_STARTUP``, emf.init ``ERR_EMF``,
handover.init ``ERR_HANDOVER``, lockloss.init ``ERR_LOCK``, sqdemod.init ``ERR_SQDEMOD``,
fault.init ``ERR_FAULT``); ctrl.init returns the first invalid part in the order of the codes 1..8,
15..20; mlp.validate returns ``OK`` or one of ``ERR_MLP_*`` (9..14). The names are the C names
without the ``FW_`` prefix, the numbers are the same (tests/test_struct_mirror.py). Plain ints, so
numba compiles them as constants (the jitted inits return ``np.int64`` of them).
"""

from __future__ import annotations

OK = 0
ERR_PI = 1
ERR_BPF = 2
ERR_CARRIER = 3
ERR_DEMOD = 4
ERR_OBSERVER = 5
ERR_VH = 6
ERR_CTRL = 7
ERR_ACTOR = 8
ERR_MLP_NULL = 9
ERR_MLP_SHAPE = 10
ERR_MLP_SHIFT = 11
ERR_MLP_RANGE = 12
ERR_MLP_SCRATCH = 13
ERR_MLP_TANH = 14
ERR_STARTUP = 15
ERR_EMF = 16
ERR_HANDOVER = 17
ERR_LOCK = 18
ERR_SQDEMOD = 19
ERR_FAULT = 20

NAMES = {
    OK: "ok",
    ERR_PI: "current or speed PI cfg",
    ERR_BPF: "band-pass cfg",
    ERR_CARRIER: "carrier cfg",
    ERR_DEMOD: "demodulator cfg",
    ERR_OBSERVER: "observer cfg",
    ERR_VH: "amplitude law cfg",
    ERR_CTRL: "controller cfg (n_slow, ADC gain, voltage limit, SVPWM)",
    ERR_ACTOR: "actor model (policy actor needs one that passes mlp.validate with the state's "
    "scratch, with n_in 5 or 6 and n_out 1)",
    ERR_MLP_NULL: "MLP model: a required array is missing (C: a NULL pointer)",
    ERR_MLP_SHAPE: "MLP model: layer sizes, strides or array lengths do not fit together",
    ERR_MLP_SHIFT: "MLP model: a layer shift outside 0..62 or an output shift outside 1..62",
    ERR_MLP_RANGE: "MLP model: an input range with in_lo > in_hi, or out_max < 0",
    ERR_MLP_SCRATCH: "MLP model: scratch shorter than two buffers of the widest layer",
    ERR_MLP_TANH: "MLP model: tanh_frac_bits outside 1..15 or a tanh table of the wrong length",
    ERR_STARTUP: "start-up (polarity detection) cfg",
    ERR_EMF: "back-EMF observer cfg",
    ERR_HANDOVER: "HFI/EMF handover cfg",
    ERR_LOCK: "lock-loss detector cfg",
    ERR_SQDEMOD: "square-wave demodulator cfg, or an injection other than sine or square",
    ERR_FAULT: "fault supervisor cfg",
}
"""code -> one-line meaning."""


def name(code: int) -> str:
    """The NAMES entry of code, or "unknown status <code>" for a number that is no code."""
    return NAMES.get(int(code), f"unknown status {int(code)}")
