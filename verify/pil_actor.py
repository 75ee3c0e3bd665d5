"""The actor on an emulated Cortex-M4: its C sources, cross builds per variant, bit-exactness
against the host build and the integer reference, and cycles from the traced calls.

``ActorSources`` are the runtime + generated weights of one actor: of an export folder
(``export_sources``) or of a seeded random actor (export/random_actor.py). ``measure_actor`` cross-builds one variant (verify/pil.py), runs it
in Unicorn on the inputs, and costs the first traced calls with the cycle model
(verify/cycles.py): the worst case per band.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pirlhfi.sim.errors import ModelFileError
from pirlhfi.sim.fw_ref import status as fw_status
from pirlhfi.verify import cbuild
from pirlhfi.verify.cycles import BANDS, CycleModel
from pirlhfi.verify.firmware import firmware_dir
from pirlhfi.verify.pil import Pil, PilError, cross_build, variant_flags

__all__ = [
    "ActorSources",
    "actor_inputs",
    "export_sources",
    "host_outputs",
    "measure_actor",
]

PREFIX = "actor"


@dataclass(frozen=True)
class ActorSources:
    """C sources of one actor: runtime + generated weights, and the folders holding headers."""

    sources: tuple[Path, ...]
    include_dirs: tuple[Path, ...]
    headers: tuple[Path, ...]  # with cffi blocks: fw_types.h, fw_mlp.h, <prefix>_weights.h
    prefix: str
    sizes: tuple[int, ...]  # n_in, hidden..., n_out


def export_sources(export_dir: Path) -> ActorSources:
    """The actor of an export folder: fw_mlp.c, exactly one ``*_weights.c`` and their headers."""
    import json

    d = Path(export_dir)
    weights = sorted(d.glob("*_weights.c"))
    runtime = ("fw_mlp.c", "fw_mlp.h", "fw_types.h")
    if len(weights) != 1 or not all((d / n).is_file() for n in runtime):
        raise ModelFileError(
            f"{d} is not an export folder: need fw_mlp.c, fw_mlp.h, fw_types.h and one *_weights.c",
            hint="create one with `pirlhfi export RUN --out DIR`",
        )
    prefix = weights[0].name.removesuffix("_weights.c")
    try:
        layers = json.loads((d / "manifest.json").read_text(encoding="utf-8"))["layers"]
        sizes = (int(layers[0]["n_in"]), *(int(la["n_out"]) for la in layers))
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        raise ModelFileError(f"{d / 'manifest.json'} missing or without layer sizes: {e}") from e
    return ActorSources(
        sources=(d / "fw_mlp.c", weights[0]),
        include_dirs=(d,),
        headers=(d / "fw_types.h", d / "fw_mlp.h", d / f"{prefix}_weights.h"),
        prefix=prefix,
        sizes=sizes,
    )


def actor_inputs(n_in: int, n: int, seed: int) -> np.ndarray:
    """int16 [n, n_in]: every corner of the int16 box (when 2^n_in <= n/2), then uniform random."""
    corners = np.zeros((0, n_in), dtype=np.int16)
    if 2**n_in <= n // 2:
        corners = np.array(list(itertools.product((-32768, 32767), repeat=n_in)), dtype=np.int16)
    rng = np.random.default_rng(seed + 1)
    rand = rng.integers(-32768, 32768, (n - len(corners), n_in)).astype(np.int16)
    return np.concatenate([corners, rand])


def host_outputs(src: ActorSources, xs: np.ndarray, build_dir: Path) -> np.ndarray:
    """The same C built for the host (cffi), run on xs: int32 [N, n_out]."""

    mod = cbuild.build(
        "pil_host_actor",
        src.sources,
        src.include_dirs,
        src.headers,
        build_dir=build_dir / "cffi",
    )
    ffi, lib = mod.ffi, mod.lib
    # cffi exposes an extern const struct as a value: copy it (its pointers stay valid).
    model = ffi.new("fw_mlp_model_t *", getattr(lib, f"{src.prefix}_model"))
    n_out = src.sizes[-1]
    scratch = ffi.new("int16_t[]", 2 * (max(src.sizes) + 1))
    out = ffi.new("int32_t[]", n_out)
    xin = ffi.new("int16_t[]", src.sizes[0])
    res = np.zeros((len(xs), n_out), dtype=np.int32)
    for k, x in enumerate(xs.tolist()):
        xin[0 : len(x)] = x
        lib.fw_mlp_step(model, xin, scratch, out)
        res[k] = list(out)
    return res


def measure(
    pil,
    call: Callable[[np.ndarray, bool], tuple[np.ndarray, object]],
    inputs: np.ndarray,
    n_timed: int,
    wait_states: int,
    progress: bool = True,
) -> tuple[np.ndarray, dict]:
    """Run ``call(x, trace)`` on every input; cost the first ``n_timed`` traced calls.

    Returns (outputs stacked, worst case dict: cycles per band, instructions max/min, the class
    mix and taken branches of the slowest central call).
    """
    model = CycleModel(pil.read_code, wait_states=wait_states)
    outs = []
    worst = dict.fromkeys(BANDS, 0)
    slowest = None
    n_insn = []
    for k, x in enumerate(
        tqdm(inputs, desc="PIL calls", unit="call", leave=False, disable=not progress)
    ):
        traced = k < n_timed
        y, trace = call(x, traced)
        outs.append(y)
        if traced:
            est = model.estimate(
                trace.block_addrs, trace.block_sizes, trace.return_addr, trace.flash_reads
            )
            n_insn.append(est.instructions)
            for band in BANDS:
                worst[band] = max(worst[band], est.cycles[band])
            if slowest is None or est.cycles["central"] > slowest.cycles["central"]:
                slowest = est
    return np.stack(outs), {
        "cycles": worst,
        "instructions_max": max(n_insn),
        "instructions_min": min(n_insn),
        "taken_branches": slowest.taken_branches,
        "wait_state_cycles": slowest.wait_state_cycles,
        "classes": dict(sorted(slowest.classes.items())),
        "timed_inputs": len(n_insn),
    }


def variant_build(src: ActorSources, variant: str):
    """(sources, include dirs, compiler flags, defines) of a build variant.

    ``<opt>`` is a flag set of verify/pil.py OPT_VARIANTS (O2, O3, O3-unroll) with the portable
    C; ``dsp-<opt>`` adds firmware_c/src/fw_mlp_dsp.c and -DFW_MLP_DSP (the SMLAD/SMLALD kernel).
    """

    opt, dsp = variant_flags(variant)
    if not dsp:
        return src.sources, src.include_dirs, opt, ()
    fw = firmware_dir()
    return (
        (*src.sources, fw / "src" / "fw_mlp_dsp.c"),
        (*src.include_dirs, fw / "include"),
        opt,
        ("FW_MLP_DSP",),
    )


def measure_actor(
    src: ActorSources,
    variant: str,
    inputs: np.ndarray,
    n_timed: int,
    wait_states: int,
    build_dir: Path,
    progress: bool = True,
) -> tuple[np.ndarray, dict]:
    """Cross-build the actor as one build variant and measure it on inputs."""

    sources, include_dirs, flags, defines = variant_build(src, variant)
    image = cross_build(sources, build_dir, include_dirs, flags, defines)
    pil = Pil(image.elf, watch_flash_data=wait_states > 0)
    n_in, n_out = src.sizes[0], src.sizes[-1]
    scratch_words = 2 * (max(src.sizes) + 1)  # >= FW_MLP_SCRATCH_LEN(widest)
    model = pil.symbol(f"{src.prefix}_model")
    x_addr = pil.alloc(2 * n_in)
    scratch = pil.alloc(2 * scratch_words)
    out_addr = pil.alloc(4 * n_out)
    st, _ = pil.call("fw_mlp_validate", model, scratch_words)
    if st != fw_status.OK:
        raise ModelFileError(
            f"fw_mlp_validate rejected the {src.prefix} model on ARM: status {st} "
            f"({fw_status.name(st)})"
        )

    def call(x: np.ndarray, trace: bool):
        pil.write(x_addr, x)
        _, tr = pil.call("fw_mlp_step", model, x_addr, scratch, out_addr, trace=trace,
                         flash_reads=trace and wait_states > 0)  # fmt: skip
        return pil.read(out_addr, np.int32, n_out), tr

    if defines:
        _, tr = call(inputs[0], True)
        lo = pil.symbol("fw_mlp_dsp_layer")
        hi = lo + pil.elf.symbols["fw_mlp_dsp_layer"][1]
        if not np.any((tr.block_addrs >= lo) & (tr.block_addrs < hi)):
            raise PilError(
                "fw_mlp_step never calls fw_mlp_dsp_layer: fw_mlp.c lacks the FW_MLP_DSP hook"
            )
    outs, res = measure(pil, call, inputs, n_timed, wait_states, progress)
    objects = {k.split("_", 1)[1]: v for k, v in image.sizes.items() if k.endswith(".o")}
    res["cflags"] = " ".join([*flags, *(f"-D{d}" for d in defines)])
    res["objects"] = objects
    actor_objs = ("fw_mlp.o", "fw_mlp_dsp.o", f"{src.prefix}_weights.o")
    res["flash_bytes"] = sum(objects[o]["flash"] for o in actor_objs if o in objects)
    res["ram_bytes"] = sum(objects[o]["ram"] for o in actor_objs if o in objects)
    return outs, res
