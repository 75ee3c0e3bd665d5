"""The latency budget: actor and ISR-tick cycles on an emulated Cortex-M4.

The actor (``LatencyOptions.export``: an export folder; otherwise a seeded, randomly
initialized actor of the paper's sizes 5 -> 64 -> 64 -> 1, quantized and generated through the
export path) is cross-compiled per build variant (verify/pil_actor.py), run in Unicorn on
``n_inputs`` inputs (full-range random int16 plus every corner of the int16 input box) and
compared with the host build of the same C (cffi) and, when the quantized model is at hand,
with the integer reference sim/fw_ref/mlp.py: every output must be identical. ``n_timed`` of
those inputs are traced and costed by the cycle model (verify/cycles.py); the worst case over
them is reported per band (low / central / high) in cycles and µs at ``clock_mhz``.

The ISR tick (``tick_ticks``, default 1,000): fw_ctrl_step with the default controller
parameters (no actor in the loop) over a closed-loop episode recorded from the golden model on
the plant, every tick traced, compared after every tick with the golden model (outputs and
every state byte) and with the host C (verify/pil_isr.py); its budget is the control period,
and the slow-task ticks (every n_slow) are reported apart from the others, each with the
cycles per function of its worst tick (CycleModel.by_function). Two controller setups: the
paper's (start-up, lock recovery and handover off) and the drive's (all three on).

``isr_with_actor``: the whole ISR as deployed, fw_ctrl_step with an export's actor in its slow
task, over a scenario and fuzzed ticks against the control period (the pipeline's latency stage
runs it on the actor it deploys).

``pass`` is true when every measured function is bit-exact and the fastest variant's worst
case in ``band`` (default central) fits its budget (you ship the fastest exact build).
"""

from __future__ import annotations

import itertools
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pirlhfi.export.random_actor import PAPER_HIDDEN, generated_sources, random_actor
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.fw_ref import mlp
from pirlhfi.sim.params import SimPars
from pirlhfi.verify.c_controller import build_ctrl
from pirlhfi.verify.cycles import BANDS
from pirlhfi.verify.lockstep import lockstep_inputs
from pirlhfi.verify.pil import BUILD_VARIANTS
from pirlhfi.verify.pil_actor import actor_inputs, export_sources, host_outputs, measure_actor
from pirlhfi.verify.pil_isr import episode_inputs, measure_tick

__all__ = ["LatencyOptions", "isr_with_actor", "isr_with_actor_markdown", "markdown", "measure"]

# Targets (issue "speed to the floor"): the ISR tick without / with the slow task, cycles; the
# 64-64 actor, cycles and cycles per MAC; the floor of an int16 MAC with streamed weights on a
# single-issue M4 (one weight word per SMLAD, loads pipelined: ~1.1-1.25 cycles per MAC).
TICK_TARGET_CYCLES = 1500
TICK_SLOW_TARGET_CYCLES = 2200
ACTOR_TARGET_CYCLES = 6000
ACTOR_TARGET_CYCLES_PER_MAC = 1.35
MAC_FLOOR_CYCLES = (1.1, 1.25)
CYCLE_MODEL = (
    "executed basic blocks of each call (Unicorn block hook), every instruction costed once "
    "per execution by the Cortex-M4 TRM timing table (verify/cycles.py): 1-cycle ALU and "
    "multiplies incl. SMLAD/SMLALD, loads 2 cycles or 1 when pipelined after a load, LDM/STM "
    "N+1, taken branches + refill (1/2/3 low/central/high), SDIV/UDIV 12 central; no interrupt "
    "entry, no bus contention, zero flash wait states unless wait_states > 0"
)
VARIANTS = ("O2", "O3-unroll", "dsp-O2", "dsp-O3-unroll")
ISR_TRACED_TICKS = 300  # whole-ISR ticks with the actor costed per scenario (30 slow tasks)
ISR_WORST_TICKS = 500  # fuzzed-ADC / forced-saturation ticks with the actor
ISR_DURATION_S = 0.1  # s of the first quick scenario through the whole ISR with the actor


@dataclass(frozen=True)
class LatencyOptions:
    """What the latency bench measures (see the module docstring); validated on creation."""

    export: Path | None = None  # an export folder; None: a random actor of sizes hidden
    clock_mhz: float = 150.0  # core clock, MHz
    budget_us: float = 18.0  # actor budget, µs
    band: str = "central"  # cycle band the budget is checked on: low | central | high
    variants: tuple[str, ...] = VARIANTS  # build variants: O2, O3, O3-unroll, dsp-<same>
    wait_states: int = 0  # flash wait states
    n_inputs: int = 10_000  # inputs checked bit-exact
    n_timed: int = 256  # inputs traced for cycles
    seed: int = 0  # seed of the random actor and of the inputs
    hidden: tuple[int, ...] = PAPER_HIDDEN  # hidden sizes of the random actor
    min_weight_bits: int | None = None  # quantizer option of the random actor
    tick_ticks: int = 1000  # ticks of the closed-loop episode through fw_ctrl_step (0: none)
    worst_ticks: int = 1000  # fuzzed-ADC / raised-v_lim ticks through fw_ctrl_step (0: none)
    build_dir: Path = Path("build/pil")  # cross-build cache folder

    def __post_init__(self) -> None:
        for name in ("clock_mhz", "budget_us"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"latency: {name} must be > 0, got {v!r}")
        if self.n_inputs < 1 or not 1 <= self.n_timed <= self.n_inputs:
            raise ParameterError("latency: need n_inputs >= 1 and 1 <= n_timed <= n_inputs")
        if self.band not in BANDS:
            raise ParameterError(f"latency: band must be one of {BANDS}, got {self.band!r}")
        if not self.variants:
            raise ParameterError("latency: no build variant")
        bad = [v for v in self.variants if v not in BUILD_VARIANTS]
        if bad:
            raise ParameterError(
                f"latency: unknown build variant(s) {bad}; choose from {list(BUILD_VARIANTS)}"
            )
        if self.tick_ticks < 0 or self.wait_states < 0 or self.worst_ticks < 0:
            raise ParameterError("latency: tick_ticks, worst_ticks and wait_states must be >= 0")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ParameterError(f"latency: hidden sizes must be >= 1, got {self.hidden}")


def tick_measurement(
    o: LatencyOptions, opts: list[str], ctrl_pars: CtrlPars | None = None, label: str = ""
) -> dict:
    """The ISR tick entry of the bench: host C and ARM against the golden model per build;
    the budget is the control period. ctrl_pars: the controller tuning of the episode
    (default CtrlPars(): start-up, lock-loss detector and handover on)."""
    cfg, ins, T_s = episode_inputs(o.tick_ticks, o.seed, ctrl_pars)
    host = lockstep_inputs(build_ctrl(o.build_dir / "cffi"), cfg, ins)
    period_cycles = T_s * 1e6 * o.clock_mhz
    results = {}
    for opt in opts:
        r = measure_tick(cfg, ins, opt, o.wait_states, o.build_dir)
        r["bit_exact"] = r["mismatches_vs_golden"] == 0
        r["us"] = {b: c / o.clock_mhz for b, c in r["cycles"].items()}
        results[opt] = r
    best = min(results, key=lambda v: results[v]["cycles"][o.band])
    worst = results[best]["cycles"][o.band]
    fast = results[best]["cycles_fast_tick"][o.band]
    slow = results[best]["cycles_slow_tick"][o.band]
    fuzz = {}
    if o.worst_ticks > 0:
        from pirlhfi.verify.pil_isr_actor import worst_case_inputs

        cw, iw = worst_case_inputs(cfg, o.worst_ticks, o.seed + 1)
        host_w = lockstep_inputs(build_ctrl(o.build_dir / "cffi"), cw, iw)
        for opt in opts:
            r = measure_tick(cw, iw, opt, o.wait_states, o.build_dir)
            r["bit_exact"] = r["mismatches_vs_golden"] == 0 and host_w.mismatch is None
            fuzz[opt] = r
    # the worst case is over both input sets: the fuzzed ticks drive the saturation branches,
    # the episode the start-up's completion and the mode changes, which fuzzing does not reach
    if best in fuzz:
        worst = max(worst, fuzz[best]["cycles"][o.band])
    return {
        "label": label or "ISR tick (fw_ctrl_step, no actor)",
        "ticks": len(ins),
        "fast_tick_cycles": fast,
        "slow_tick_cycles": slow,
        "target_slow_tick_cycles": TICK_SLOW_TARGET_CYCLES,
        "meets_targets": fast <= TICK_TARGET_CYCLES and slow <= TICK_SLOW_TARGET_CYCLES,
        "worst_case_inputs": {
            "what": "fuzzed ADC codes (uniform 0..65535), w_ref stepping +-w_max, vh_cmd "
            "uniform +-2 V, v_lim raised to 1.2 v_dc/sqrt3 (voltage-circle and SVPWM "
            "scale-back), the slow task every n_slow ticks",
            "ticks": o.worst_ticks,
            "variants": fuzz,
            "max_cycles": max((r["cycles"][o.band] for r in fuzz.values()), default=None),
            "max_fast_tick_cycles": max(
                (r["cycles_fast_tick"][o.band] for r in fuzz.values()), default=None
            ),
        },
        "host_c_mismatch": None if host.mismatch is None else str(host.mismatch),
        "budget_us": T_s * 1e6,
        "budget_cycles": period_cycles,
        "target_fast_tick_cycles": TICK_TARGET_CYCLES,
        "best_variant": best,
        "worst_cycles": worst,
        "share_of_period": worst / period_cycles,
        "fits": worst <= period_cycles,
        "bit_exact": host.mismatch is None
        and all(r["bit_exact"] for r in [*results.values(), *fuzz.values()]),
        "variants": results,
    }


def measure(o: LatencyOptions, progress: bool = True) -> dict:
    """The bench: JSON-able result, ``pass`` per the module docstring; progress: show the
    PIL calls' progress bars."""
    variants, build_dir = list(o.variants), o.build_dir
    with tempfile.TemporaryDirectory(prefix="pirlhfi-latency-") as tmp:
        if o.export is not None:
            q = None
            src = export_sources(o.export)
        else:
            q = random_actor(o.seed, o.hidden, min_weight_bits=o.min_weight_bits)
            src = generated_sources(q, Path(tmp))
        inputs = actor_inputs(src.sizes[0], o.n_inputs, o.seed)
        host = host_outputs(src, inputs, build_dir)
        reference = None
        if q is not None:
            reference = mlp.step_batch(q.model, inputs)
        macs = sum(a * b for a, b in itertools.pairwise(src.sizes))
        budget_cycles = o.budget_us * o.clock_mhz
        results = {}
        for v in variants:
            outs, res = measure_actor(src, v, inputs, o.n_timed, o.wait_states, build_dir, progress)
            res["mismatches_vs_host"] = int(np.count_nonzero(np.any(outs != host, axis=1)))
            if reference is not None:
                res["mismatches_vs_reference"] = int(
                    np.count_nonzero(np.any(outs != reference, axis=1))
                )
            res["bit_exact"] = all(res[k] == 0 for k in res if k.startswith("mismatches"))
            res["us"] = {b: c / o.clock_mhz for b, c in res["cycles"].items()}
            res["cycles_per_mac"] = res["cycles"]["central"] / macs
            results[v] = res
    best = min(results, key=lambda v: results[v]["cycles"][o.band])
    actor = {
        "label": "actor " + "-".join(map(str, src.sizes)),
        "source": str(o.export) if o.export else f"random actor, seed {o.seed}",
        "sizes": list(src.sizes),
        "acc64": None if q is None else [int(v) for v in q.model.acc64],
        "macs": macs,
        "inputs_checked": len(inputs),
        "budget_us": o.budget_us,
        "budget_cycles": budget_cycles,
        "best_variant": best,
        "worst_cycles": results[best]["cycles"][o.band],
        "cycles_per_mac": results[best]["cycles"][o.band] / macs,
        "floor_cycles_per_mac": list(MAC_FLOOR_CYCLES),
        "floor_cycles": [round(f * macs) for f in MAC_FLOOR_CYCLES],
        "target_cycles": ACTOR_TARGET_CYCLES if tuple(src.sizes[1:-1]) == (64, 64) else None,
        "target_cycles_per_mac": ACTOR_TARGET_CYCLES_PER_MAC,
        "meets_targets": results[best]["cycles"][o.band] / macs <= ACTOR_TARGET_CYCLES_PER_MAC,
        "fits": results[best]["cycles"][o.band] <= budget_cycles,
        "bit_exact": all(r["bit_exact"] for r in results.values()),
        "variants": results,
    }
    measurements = {"actor": actor}
    if o.tick_ticks > 0:
        opts = sorted({v.removeprefix("dsp-") for v in variants})
        measurements["tick"] = tick_measurement(
            o, opts, paper_setup(CtrlPars()), "ISR tick (fw_ctrl_step, no actor; paper setup)"
        )
        measurements["tick_drive"] = tick_measurement(
            o, opts, CtrlPars(), "ISR tick (fw_ctrl_step, no actor; start-up, lock loss, handover)"
        )
    import os

    result = {
        "bench": "latency",
        "cycle_model": CYCLE_MODEL,
        "load_avg": list(os.getloadavg()),
        "clock_mhz": o.clock_mhz,
        "band": o.band,
        "wait_states": o.wait_states,
        "measurements": measurements,
        "pass": all(m["fits"] and m["bit_exact"] for m in measurements.values()),
    }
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
    for key in ("tick", "tick_drive"):
        tick = result["measurements"].get(key)
        for v, r in (tick or {}).get("variants", {}).items():
            lines.append(
                f"\n{tick['label']} {v}: {r['cycles_fast_tick']['central']:,} cycles central "
                f"without the slow task (target {tick['target_fast_tick_cycles']:,}), "
                f"{r['cycles_slow_tick']['central']:,} with it; worst "
                f"{r['cycles']['central'] / tick['budget_cycles']:.1%} of the "
                f"{tick['budget_us']:g} µs period."
            )
        fz = (tick or {}).get("worst_case_inputs", {})
        for v, r in fz.get("variants", {}).items():
            lines.append(
                f"\n{tick['label']} {v}, worst-case inputs ({fz['ticks']:,} ticks): "
                f"{r['cycles']['central']:,} cycles central, {r['cycles_fast_tick']['central']:,} "
                f"without the slow task; bit-exact: {'yes' if r['bit_exact'] else 'NO'}."
            )
    for key in ("tick", "tick_drive"):
        tick = result["measurements"].get(key)
        if tick is None:
            continue
        r = tick["variants"][tick["best_variant"]]
        fast, slow = r.get("functions_fast_tick", {}), r.get("functions_slow_tick", {})
        names = sorted(set(fast) | set(slow), key=lambda n: (-slow.get(n, 0), -fast.get(n, 0)))
        lines += [
            "",
            f"{tick['label']} {tick['best_variant']}, central cycles per function (self: code "
            "the compiler inlined counts in its caller) in the worst tick without / with the "
            "slow task:",
            "",
            "| function | without slow task | with it |",
            "|---|---|---|",
            *(f"| `{n}` | {fast.get(n, 0):,} | {slow.get(n, 0):,} |" for n in names),
            f"| total | {sum(fast.values()):,} | {sum(slow.values()):,} |",
        ]
    lines += ["", f"pass: {result['pass']}", ""]
    return "\n".join(lines)


def isr_with_actor(
    export: Path,
    pars: SimPars,
    base: CtrlPars,
    variant: str,
    clock_mhz: float,
    band: str = "central",
    build_dir: Path = Path("build/pil"),
    progress: bool = True,
) -> dict:
    """The whole ISR as deployed: fw_ctrl_step with the export's actor in its slow task, built
    as ``variant``, on the emulated Cortex-M4 over the first ISR_DURATION_S s of the first quick
    scenario (the golden closed loop with that actor, pars / base the plant and the controller
    tuning, the actor's contract applied) and ISR_WORST_TICKS fuzzed ticks, every tick compared
    with the golden model and the host C (verify/pil_isr_actor.py run_suite). The worst traced
    tick (ISR_TRACED_TICKS of the scenario plus the fuzzed ones, the slow task with the actor
    among them) against the control period (T_s at clock_mhz): ``fits``, ``bit_exact``, cycles
    with / without the slow task. What the pipeline and the sweep run on the actor they
    deploy."""
    from pirlhfi.sim import scenarios
    from pirlhfi.verify.c_controller import load_export
    from pirlhfi.verify.pil_isr_actor import run_suite

    scenario = scenarios.select(pars, ["quick"], base).scenarios[0]
    res, _ = run_suite(
        {"deployed": load_export(export)}, [scenario], ISR_DURATION_S, (variant,), build_dir,
        ISR_TRACED_TICKS, ISR_WORST_TICKS, 0, pars, base, progress,
    )  # fmt: skip
    worst = res["actors"]["deployed"]["worst_case"][variant]["max_over_all_traced"]
    period_cycles = pars.timing.T_s * 1e6 * clock_mhz
    cycles = worst["cycles"][band]
    return {
        "label": "whole ISR with the deployed actor (fw_ctrl_step, actor in the slow task)",
        "export": str(export),
        "scenario": scenario.name,
        "duration_s": ISR_DURATION_S,
        "variant": variant,
        "best_variant": variant,
        "band": band,
        "traced_ticks": ISR_TRACED_TICKS,
        "worst_case_ticks": ISR_WORST_TICKS,
        "worst_cycles": cycles,
        "slow_tick_cycles": worst["cycles_slow_tick"][band],
        "fast_tick_cycles": worst["cycles_fast_tick"][band],
        "budget_us": pars.timing.T_s * 1e6,
        "budget_cycles": period_cycles,
        "share_of_period": cycles / period_cycles,
        "fits": cycles <= period_cycles,
        "bit_exact": bool(res["bit_exact"]),
    }


def isr_with_actor_markdown(m: dict, clock_mhz: float) -> str:
    """One paragraph on ``isr_with_actor``'s result."""
    return (
        f"{m['label']}, {m['variant']}, scenario {m['scenario']} ({m['traced_ticks']} ticks "
        f"costed) + {m['worst_case_ticks']} fuzzed ticks: worst {m['worst_cycles']:,} cycles "
        f"{m['band']} ({m['worst_cycles'] / clock_mhz:.1f} µs, {m['share_of_period']:.1%} of the "
        f"{m['budget_us']:g} µs period), {m['fast_tick_cycles']:,} without the slow task; "
        f"bit-exact with the golden model and the host C on every tick: "
        f"{'yes' if m['bit_exact'] else 'NO'}; fits: {'yes' if m['fits'] else 'NO'}.\n"
    )
