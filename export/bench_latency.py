"""`pirlhfi bench latency`: actor cycles on an emulated Cortex-M4 against the latency budget.

The actor (``--export DIR``: the exported one; otherwise a seeded, randomly initialized actor of
the paper's sizes 5 -> 64 -> 64 -> 1, quantized and generated through the export path) is
cross-compiled per optimization variant (export/pil.py), run in Unicorn on ``--n-inputs``
inputs (full-range random int16 plus every corner of the int16 input box) and compared with
the host build of the same C (cffi) and, when the quantized model is at hand, with the integer
reference sim/fw_ref/mlp.py: every output must be identical. ``--n-timed`` of those inputs are
traced and costed by the cycle model (export/cycles.py); the worst case over them is reported
per band (low / central / high) in cycles and µs at ``--clock-mhz``.

The ISR tick (``--tick-ticks``, default 1,000): fw_ctrl_step with the default controller
parameters (no actor in the loop) over a closed-loop episode recorded from the golden model on
the plant, every tick traced, compared after every tick with the golden model (outputs and
every state byte) and, through export/sil.py, with the host C; its budget is the control
period, and the slow-task ticks (every n_slow) are reported apart from the others.

``pass`` is true when every measured function is bit-exact and the fastest variant's worst
case in ``--band`` (default central) fits its budget (you ship the fastest exact build).
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ModelFileError, ParameterError

PAPER_HIDDEN = (64, 64)
PAPER_N_OBS = 5
PREFIX = "actor"
TICK_TARGET_CYCLES = 1500  # issue 8 item 5: the ISR tick without the actor


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the latency bench."""
    parser.add_argument("--export", default=None, help="an export folder (default: random actor)")
    parser.add_argument("--clock-mhz", type=float, default=150.0, help="core clock (MHz)")
    parser.add_argument("--budget-us", type=float, default=18.0, help="actor budget (µs)")
    parser.add_argument(
        "--band", choices=("low", "central", "high"), default="central", help="band checked"
    )
    parser.add_argument(
        "--opt",
        default="O2,O3-unroll,dsp-O2,dsp-O3-unroll",
        help="comma-separated build variants: O2, O3, O3-unroll (portable C, see "
        "export/pil.py), dsp-<same> (SMLAD/SMLALD kernel, firmware_c/src/fw_mlp_dsp.c)",
    )
    parser.add_argument("--wait-states", type=int, default=0, help="flash wait states W")
    parser.add_argument("--n-inputs", type=int, default=10_000, help="inputs checked bit-exact")
    parser.add_argument("--n-timed", type=int, default=256, help="inputs traced for cycles")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random actor and inputs")
    parser.add_argument("--hidden", default="64,64", help="hidden sizes of the random actor")
    parser.add_argument(
        "--min-weight-bits",
        type=int,
        default=None,
        help="quantizer option for the random actor (export/quantize.py QuantOptions): fewer "
        "bits let int32 accumulation be proven (the SMLAD path instead of SMLALD)",
    )
    parser.add_argument(
        "--tick-ticks",
        type=int,
        default=1000,
        help="ticks of the closed-loop episode run through fw_ctrl_step (0: no ISR tick)",
    )
    parser.add_argument("--md", default=None, help="also write a Markdown table to this file")
    parser.add_argument("--build-dir", default="build/pil", help="cross-build cache folder")


@dataclass(frozen=True)
class ActorSources:
    """C sources of one actor: runtime + generated weights, and the folders holding headers."""

    sources: tuple[Path, ...]
    include_dirs: tuple[Path, ...]
    headers: tuple[Path, ...]  # with cffi blocks: fw_mlp.h, <prefix>_weights.h
    prefix: str
    sizes: tuple[int, ...]  # n_in, hidden..., n_out


def firmware_dir() -> Path:
    """The packaged firmware_c folder (include/, src/, port/)."""
    return Path(str(resources.files("pirlhfi.firmware_c")))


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
    actor = Actor(torch.zeros(n_obs), torch.ones(n_obs), dv_max=0.5, hidden=hidden)
    calib = np.random.default_rng(seed).standard_normal((4096, n_obs))
    opts = (
        QuantOptions() if min_weight_bits is None else QuantOptions(min_weight_bits=min_weight_bits)
    )
    return quantize(actor, np.full(n_obs, 2.0**-12), calib, opts=opts)


def generated_sources(q, out_dir: Path, prefix: str = PREFIX) -> ActorSources:
    """Generate ``<prefix>_weights.{h,c}`` for ``q`` into out_dir; runtime from firmware_c."""
    from pirlhfi.export import codegen
    from pirlhfi.sim.atomic import write_text_atomic

    made = "random actor for pirlhfi bench latency"
    for name, text in codegen.generate(q, prefix, "0" * 64, made).items():
        write_text_atomic(out_dir / name, text)
    fw = firmware_dir()
    return ActorSources(
        sources=(fw / "src" / "fw_mlp.c", out_dir / f"{prefix}_weights.c"),
        include_dirs=(fw / "include", out_dir),
        headers=(fw / "include" / "fw_mlp.h", out_dir / f"{prefix}_weights.h"),
        prefix=prefix,
        sizes=tuple(int(s) for s in q.model.sizes),
    )


def export_sources(export_dir: Path) -> ActorSources:
    """The actor of an export folder: fw_mlp.c, exactly one ``*_weights.c`` and their headers."""
    import json

    d = Path(export_dir)
    weights = sorted(d.glob("*_weights.c"))
    if len(weights) != 1 or not (d / "fw_mlp.c").is_file() or not (d / "fw_mlp.h").is_file():
        raise ModelFileError(
            f"{d} is not an export folder: need fw_mlp.c, fw_mlp.h and one *_weights.c",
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
        headers=(d / "fw_mlp.h", d / f"{prefix}_weights.h"),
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
    from pirlhfi.export import cbuild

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
) -> tuple[np.ndarray, dict]:
    """Run ``call(x, trace)`` on every input; cost the first ``n_timed`` traced calls.

    Returns (outputs stacked, worst case dict: cycles per band, instructions max/min, the class
    mix and taken branches of the slowest central call).
    """
    from tqdm import tqdm

    from pirlhfi.export.cycles import BANDS, CycleModel

    model = CycleModel(pil.read_code, wait_states=wait_states)
    outs = []
    worst = dict.fromkeys(BANDS, 0)
    slowest = None
    n_insn = []
    for k, x in enumerate(tqdm(inputs, desc="PIL calls", unit="call", leave=False)):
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

    ``<opt>`` is a flag set of export/pil.py OPT_VARIANTS (O2, O3, O3-unroll) with the portable
    C; ``dsp-<opt>`` adds firmware_c/src/fw_mlp_dsp.c and -DFW_MLP_DSP (the SMLAD/SMLALD kernel).
    """
    from pirlhfi.export.pil import OPT_VARIANTS

    dsp = variant.startswith("dsp-")
    opt = variant.removeprefix("dsp-")
    if opt not in OPT_VARIANTS:
        choices = [*OPT_VARIANTS, *(f"dsp-{o}" for o in OPT_VARIANTS)]
        raise ParameterError(f"unknown build variant {variant!r}; choose from {choices}")
    if not dsp:
        return src.sources, src.include_dirs, OPT_VARIANTS[opt], ()
    fw = firmware_dir()
    return (
        (*src.sources, fw / "src" / "fw_mlp_dsp.c"),
        (*src.include_dirs, fw / "include"),
        OPT_VARIANTS[opt],
        ("FW_MLP_DSP",),
    )


def measure_actor(
    src: ActorSources,
    variant: str,
    inputs: np.ndarray,
    n_timed: int,
    wait_states: int,
    build_dir: Path,
) -> tuple[np.ndarray, dict]:
    """Cross-build the actor as one build variant and measure it on inputs."""
    from pirlhfi.export.pil import Pil, PilError, cross_build

    sources, include_dirs, flags, defines = variant_build(src, variant)
    image = cross_build(sources, build_dir, include_dirs, flags, defines)
    pil = Pil(image.elf, watch_flash_data=wait_states > 0)
    n_in, n_out = src.sizes[0], src.sizes[-1]
    scratch_words = 2 * (max(src.sizes) + 1)  # >= FW_MLP_SCRATCH_LEN(widest)
    model = pil.symbol(f"{src.prefix}_model")
    x_addr = pil.alloc(2 * n_in)
    scratch = pil.alloc(2 * scratch_words)
    out_addr = pil.alloc(4 * n_out)
    status, _ = pil.call("fw_mlp_validate", model, scratch_words)
    if status != 0:
        raise ModelFileError(f"fw_mlp_validate rejected the {src.prefix} model on ARM: {status}")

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
    outs, res = measure(pil, call, inputs, n_timed, wait_states)
    objects = {k.split("_", 1)[1]: v for k, v in image.sizes.items() if k.endswith(".o")}
    res["cflags"] = " ".join([*flags, *(f"-D{d}" for d in defines)])
    res["objects"] = objects
    actor_objs = ("fw_mlp.o", "fw_mlp_dsp.o", f"{src.prefix}_weights.o")
    res["flash_bytes"] = sum(objects[o]["flash"] for o in actor_objs if o in objects)
    res["ram_bytes"] = sum(objects[o]["ram"] for o in actor_objs if o in objects)
    return outs, res


def episode_inputs(n_ticks: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """A closed-loop episode of the golden controller on the plant (sim/closed_loop.py,
    default SimPars and CtrlPars, so no actor in the loop): speed ramp 0 -> 250 rpm over the
    first half, 5 N·m load from 30 %. Returns (cfg record, ctrl_in_t of every tick, T_s in s)."""
    from pirlhfi.sim.closed_loop import Runner
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.fw_ref import ctrl
    from pirlhfi.sim.params import SimPars

    pars = SimPars()
    runner = Runner(pars, CtrlPars(), 1, seed)
    runner.reset()
    ins = np.zeros(n_ticks, dtype=ctrl.ctrl_in_t)
    for k in range(n_ticks):
        w_ref = 250.0 * min(1.0, 2.0 * k / n_ticks)
        runner.advance(1, w_ref, 5.0 if k >= 0.3 * n_ticks else 0.0, record=False)
        ins[k] = runner.inps[0]
    return runner.cfgs[:1].copy(), ins, pars.timing.T_s


def field_bytes(dtype: np.dtype) -> np.ndarray:
    """bool [itemsize]: the bytes of a (nested) structured dtype that belong to a field, not
    to padding (padding holds no value: the golden model leaves it undefined)."""
    mask = np.zeros(dtype.itemsize, dtype=bool)
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        base = sub.base
        for k in range(int(np.prod(sub.shape, dtype=np.int64))):
            start = offset + k * base.itemsize
            if base.names:
                mask[start : start + base.itemsize] |= field_bytes(base)
            else:
                mask[start : start + base.itemsize] = True
    return mask


def measure_tick(
    cfg: np.ndarray, ins: np.ndarray, opt_name: str, wait_states: int, build_dir: Path
) -> dict:
    """fw_ctrl_step on ARM over the episode, every tick traced and compared with the golden
    model (export/sil.py golden_run: the duties and every state field after every tick).
    Worst cycles over all ticks, over the slow-task ticks and over the others."""
    from pirlhfi.export.cycles import BANDS, CycleModel
    from pirlhfi.export.pil import OPT_VARIANTS, Pil, cross_build
    from pirlhfi.export.sil import CTRL_BLOCKS, golden_run
    from pirlhfi.sim.fw_ref import ctrl

    status, init_state, hist, outs = golden_run(cfg, ins)
    if status != 0:
        raise ParameterError(f"the golden ctrl.init rejects the episode's cfg: status {status}")
    fw = firmware_dir()
    sources = [fw / "src" / f"fw_{b}.c" for b in CTRL_BLOCKS]
    image = cross_build(sources, build_dir, [fw / "include"], OPT_VARIANTS[opt_name])
    pil = Pil(image.elf, watch_flash_data=wait_states > 0)
    model = CycleModel(pil.read_code, wait_states=wait_states)
    n_state = ctrl.ctrl_state_t.itemsize
    c_addr = pil.put(cfg.view(np.uint8))
    s_addr = pil.alloc(n_state)
    in_addr = pil.alloc(ctrl.ctrl_in_t.itemsize)
    out_addr = pil.alloc(ctrl.ctrl_out_t.itemsize)
    status_arm, _ = pil.call("fw_ctrl_init", s_addr, c_addr, 0)  # no actor (NULL)
    if status_arm != 0:
        raise ModelFileError(f"fw_ctrl_init on ARM returned {status_arm}, golden 0")
    in_state = field_bytes(ctrl.ctrl_state_t)
    arm_init = pil.read(s_addr, np.uint8, n_state)[in_state]
    same_init = np.array_equal(arm_init, np.frombuffer(init_state.tobytes(), np.uint8)[in_state])
    mismatches, first = (0, None) if same_init else (1, -1)
    hist_bytes = hist.view(np.uint8).reshape(len(ins), n_state)[:, in_state]
    worst = {g: dict.fromkeys(BANDS, 0) for g in ("all", "slow", "fast")}
    slow_before = np.concatenate([[init_state["slow_count"]], hist["slow_count"][:-1]]) == 0
    for k in range(len(ins)):
        pil.write(in_addr, ins[k : k + 1].view(np.uint8))
        _, tr = pil.call("fw_ctrl_step", s_addr, c_addr, 0, in_addr, out_addr, trace=True,
                         flash_reads=wait_states > 0)  # fmt: skip
        ok = np.array_equal(pil.read(s_addr, np.uint8, n_state)[in_state], hist_bytes[k])
        ok = ok and np.array_equal(pil.read(out_addr, np.uint16, 3), outs[k]["duty"])
        if not ok:
            mismatches += 1
            first = k if first is None else first
        est = model.estimate(tr.block_addrs, tr.block_sizes, tr.return_addr, tr.flash_reads)
        for group in ("all", "slow" if slow_before[k] else "fast"):
            for band in BANDS:
                worst[group][band] = max(worst[group][band], est.cycles[band])
    objects = {k.split("_", 1)[1]: v for k, v in image.sizes.items() if k.endswith(".o")}
    ctrl_objs = [v for k, v in objects.items() if k != "startup_pil.o"]
    return {
        "cflags": " ".join(OPT_VARIANTS[opt_name]),
        "cycles": worst["all"],
        "cycles_slow_tick": worst["slow"],
        "cycles_fast_tick": worst["fast"],
        "mismatches_vs_golden": mismatches,
        "first_mismatch_tick": first,
        "flash_bytes": sum(o["flash"] for o in ctrl_objs),
        "ram_bytes": sum(o["ram"] for o in ctrl_objs),
        "objects": objects,
    }


def tick_measurement(args: argparse.Namespace, opts: list[str], build_dir: Path) -> dict:
    """The ISR tick entry of the bench: host C and ARM against the golden model per build;
    the budget is the control period."""
    from pirlhfi.export import sil

    cfg, ins, T_s = episode_inputs(args.tick_ticks, args.seed)
    host = sil.lockstep_inputs(sil.build_ctrl(build_dir / "cffi"), cfg, ins)
    period_cycles = T_s * 1e6 * args.clock_mhz
    results = {}
    for opt in opts:
        r = measure_tick(cfg, ins, opt, args.wait_states, build_dir)
        r["bit_exact"] = r["mismatches_vs_golden"] == 0
        r["us"] = {b: c / args.clock_mhz for b, c in r["cycles"].items()}
        results[opt] = r
    best = min(results, key=lambda v: results[v]["cycles"][args.band])
    worst = results[best]["cycles"][args.band]
    return {
        "label": "ISR tick (fw_ctrl_step, no actor)",
        "ticks": len(ins),
        "host_c_mismatch": None if host.mismatch is None else str(host.mismatch),
        "budget_us": T_s * 1e6,
        "budget_cycles": period_cycles,
        "target_fast_tick_cycles": TICK_TARGET_CYCLES,
        "best_variant": best,
        "worst_cycles": worst,
        "share_of_period": worst / period_cycles,
        "fits": worst <= period_cycles,
        "bit_exact": host.mismatch is None and all(r["bit_exact"] for r in results.values()),
        "variants": results,
    }


def run(args: argparse.Namespace) -> dict:
    """The bench: JSON-able result, ``pass`` per the module docstring."""
    from pirlhfi.sim.atomic import write_text_atomic

    if not (args.clock_mhz > 0 and args.budget_us > 0):
        raise ParameterError("--clock-mhz and --budget-us must be > 0")
    if args.n_inputs < 1 or not 1 <= args.n_timed <= args.n_inputs:
        raise ParameterError("need --n-inputs >= 1 and 1 <= --n-timed <= --n-inputs")
    variants = [v.strip() for v in args.opt.split(",") if v.strip()]
    if not variants:
        raise ParameterError("--opt names no build variant")
    build_dir = Path(args.build_dir)
    with tempfile.TemporaryDirectory(prefix="pirlhfi-latency-") as tmp:
        if args.export:
            q = None
            src = export_sources(Path(args.export))
        else:
            try:
                hidden = tuple(int(h) for h in args.hidden.split(","))
            except ValueError as e:
                raise ParameterError(f"--hidden must be comma-separated ints: {e}") from None
            q = random_actor(args.seed, hidden, min_weight_bits=args.min_weight_bits)
            src = generated_sources(q, Path(tmp))
        inputs = actor_inputs(src.sizes[0], args.n_inputs, args.seed)
        host = host_outputs(src, inputs, build_dir)
        reference = None
        if q is not None:
            from pirlhfi.sim.fw_ref import mlp

            reference = mlp.step_batch(q.model, inputs)
        macs = sum(a * b for a, b in itertools.pairwise(src.sizes))
        budget_cycles = args.budget_us * args.clock_mhz
        results = {}
        for v in variants:
            outs, res = measure_actor(src, v, inputs, args.n_timed, args.wait_states, build_dir)
            res["mismatches_vs_host"] = int(np.count_nonzero(np.any(outs != host, axis=1)))
            if reference is not None:
                res["mismatches_vs_reference"] = int(
                    np.count_nonzero(np.any(outs != reference, axis=1))
                )
            res["bit_exact"] = all(res[k] == 0 for k in res if k.startswith("mismatches"))
            res["us"] = {b: c / args.clock_mhz for b, c in res["cycles"].items()}
            res["cycles_per_mac"] = res["cycles"]["central"] / macs
            results[v] = res
    best = min(results, key=lambda v: results[v]["cycles"][args.band])
    actor = {
        "label": "actor " + "-".join(map(str, src.sizes)),
        "source": args.export or f"random actor, seed {args.seed}",
        "sizes": list(src.sizes),
        "acc64": None if q is None else [int(v) for v in q.model.acc64],
        "macs": macs,
        "inputs_checked": len(inputs),
        "budget_us": args.budget_us,
        "budget_cycles": budget_cycles,
        "best_variant": best,
        "worst_cycles": results[best]["cycles"][args.band],
        "fits": results[best]["cycles"][args.band] <= budget_cycles,
        "bit_exact": all(r["bit_exact"] for r in results.values()),
        "variants": results,
    }
    measurements = {"actor": actor}
    if args.tick_ticks > 0:
        opts = sorted({v.removeprefix("dsp-") for v in variants})
        measurements["tick"] = tick_measurement(args, opts, build_dir)
    result = {
        "bench": "latency",
        "clock_mhz": args.clock_mhz,
        "band": args.band,
        "wait_states": args.wait_states,
        "measurements": measurements,
        "pass": all(m["fits"] and m["bit_exact"] for m in measurements.values()),
    }
    if args.md:
        write_text_atomic(args.md, markdown(result))
    return result


def markdown(result: dict) -> str:
    """A Markdown table of the bench result: one row per measured function and build variant."""
    mhz = result["clock_mhz"]
    lines = [
        f"Cortex-M4 cycle estimate (Unicorn + TRM timing table), {mhz:g} MHz, "
        f"{result['wait_states']} flash wait states; worst case over the timed inputs; "
        f"budget checked on the {result['band']} band.",
        "",
        "| function | variant | flags | cycles central (low-high) | µs | "
        "cycles/MAC | flash B | budget µs | bit-exact | fits |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in result["measurements"].values():
        for v, r in m["variants"].items():
            c = r["cycles"]
            fits = c[result["band"]] <= m["budget_cycles"]
            per_mac = f"{r['cycles_per_mac']:.2f}" if "cycles_per_mac" in r else "-"
            lines.append(
                f"| {m['label']} | {v} | `{r['cflags']}` | "
                f"{c['central']:,} ({c['low']:,}-{c['high']:,}) | {c['central'] / mhz:.1f} | "
                f"{per_mac} | {r['flash_bytes']:,} | {m['budget_us']:g} | "
                f"{'yes' if r['bit_exact'] else 'NO'} | {'yes' if fits else 'no'} |"
            )
    tick = result["measurements"].get("tick")
    for v, r in (tick or {}).get("variants", {}).items():
        lines.append(
            f"\nISR tick {v}: {r['cycles_fast_tick']['central']:,} cycles central without the "
            f"slow task (target {tick['target_fast_tick_cycles']:,}), "
            f"{r['cycles_slow_tick']['central']:,} with it; worst "
            f"{r['cycles']['central'] / tick['budget_cycles']:.1%} of the "
            f"{tick['budget_us']:g} µs period."
        )
    lines += ["", f"pass: {result['pass']}", ""]
    return "\n".join(lines)
