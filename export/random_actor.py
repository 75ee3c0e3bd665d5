"""A seeded random actor for the latency benchmarks: quantized and generated as C.

``random_actor`` makes and quantizes one (the paper's 5 inputs and 64-64 by default);
``generated_sources`` writes its ``<prefix>_weights.{h,c}`` and returns the verify layer's
ActorSources (runtime from firmware_c) for verify/pil_actor.py ``measure_actor``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pirlhfi.export import codegen
from pirlhfi.sim.actor_contract import ActorContract
from pirlhfi.sim.atomic import write_text_atomic
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.verify.firmware import firmware_dir
from pirlhfi.verify.pil_actor import PREFIX, ActorSources

__all__ = ["PAPER_HIDDEN", "PAPER_N_OBS", "generated_sources", "random_actor"]

PAPER_HIDDEN = (64, 64)
PAPER_N_OBS = 5


def random_actor(
    seed: int,
    hidden: tuple[int, ...] = PAPER_HIDDEN,
    n_obs: int = PAPER_N_OBS,
    min_weight_bits: int | None = None,
):
    """A seeded, randomly initialized actor (dv_max 0.5 V), quantized (export/quantize.py).

    Observations are dimensionless here (mean 0, scale 1, LSB 2^-12: the int16 range is ±8);
    the calibration set is 4,096 standard-normal observations.
    """
    import torch

    from pirlhfi.export.quantize import QuantOptions, quantize
    from pirlhfi.train.networks import Actor

    torch.manual_seed(seed)
    delta = CtrlPars(vh_command="delta")
    actor = Actor(ActorContract.make(delta, n_obs, 0.5, np.zeros(n_obs), np.ones(n_obs), hidden))
    calib = np.random.default_rng(seed).standard_normal((4096, n_obs))
    opts = (
        QuantOptions() if min_weight_bits is None else QuantOptions(min_weight_bits=min_weight_bits)
    )
    return quantize(actor, np.full(n_obs, 2.0**-12), calib, opts=opts)


def generated_sources(q, out_dir: Path, prefix: str = PREFIX) -> ActorSources:
    """Generate ``<prefix>_weights.{h,c}`` for ``q`` into out_dir; runtime from firmware_c."""

    made = "random actor for pirlhfi bench latency"
    for name, text in codegen.generate(q, prefix, "0" * 64, made).items():
        write_text_atomic(out_dir / name, text)
    fw = firmware_dir()
    return ActorSources(
        sources=(fw / "src" / "fw_mlp.c", out_dir / f"{prefix}_weights.c"),
        include_dirs=(fw / "include", out_dir),
        headers=(
            *(fw / "include" / h for h in ("fw_types.h", "fw_mlp.h")),
            out_dir / f"{prefix}_weights.h",
        ),
        prefix=prefix,
        sizes=tuple(int(s) for s in q.model.sizes),
    )
