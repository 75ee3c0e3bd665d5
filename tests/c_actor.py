"""The exported C actor of a cffi build (module with fw_mlp_step and actor_model) run on int16
inputs: the tests' one loop over it."""

from __future__ import annotations

import numpy as np


def c_actor_outputs(mod, x: np.ndarray) -> np.ndarray:
    """fw_mlp_step of mod's actor_model on every row of x (int16, C-contiguous [N, n_in]):
    int32 [N, 1] in actor output LSBs."""
    ffi, lib = mod.ffi, mod.lib
    scratch = ffi.new("int16_t[]", lib.ACTOR_SCRATCH_LEN)
    got = np.zeros((len(x), 1), dtype=np.int32)
    for k in range(len(x)):
        lib.fw_mlp_step(
            ffi.addressof(lib.actor_model),
            ffi.from_buffer("int16_t[]", x[k]),
            scratch,
            ffi.from_buffer("int32_t[]", got[k]),
        )
    return got
