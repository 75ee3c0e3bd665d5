"""A C2000-class (TI C28x, 150 MHz) cycle ESTIMATE of the actor and the ISR tick.

Not a measurement: no C28x compiler or emulator runs here. The estimate counts the operations
each piece of the firmware performs (read off the C in firmware_c/src) and costs each with a
C28x instruction sequence, in cycles (``TIMINGS``: the sequence, its cycles and where the
figure comes from). ``estimate`` returns the actor per hidden size and layer and the ISR tick
per block, beside the Cortex-M4 figures of `pirlhfi bench latency` results when given.

Assumptions: ``ASSUMPTIONS`` (also in every result).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from pirlhfi.sim.errors import ParameterError

__all__ = [
    "ASSUMPTIONS",
    "BLOCKS",
    "CLOCK_MHZ",
    "TIMINGS",
    "actor_cycles",
    "estimate",
    "markdown",
    "tick_cycles",
]

CLOCK_MHZ = 150.0
BUDGET_US = 18.0  # the paper's actor time on its 150 MHz DSP

ASSUMPTIONS = (
    '1. The TMS320C28x CPU (SPRU430, "TMS320C28x CPU and Instruction Set Reference Guide") at 150 MHz (e.g. an F28335), code and data in zero-wait-state SARAM (TI\'s usual practice for a control ISR: the ISR and its tables copied to RAM; from flash add the wait states). The FPU is not used: the firmware is integer-only.',
    "2. Instruction cycles as given in SPRU430's instruction descriptions, as this model's author reads them (the search for the pages did not return them to quote; check each against the guide): single-cycle ALU, load, store, MOVL, ADDL, MINL/MAXL, ASR64/LSL64 of ACC:P; a repeated instruction (RPT #n || ...) 1 cycle per repetition after a 2-cycle start (the \"N + 2\" of a repeated MAC); DMAC two 16x16 MACs per repetition into ACC and P; IMPYL and QMPYL (32x32 -> low / high 32 bits) 2 cycles each; a taken conditional branch 7 cycles, not taken 4, LCR + LRETR 4 + 4; no divide instruction (a 32-bit division is a run-time-support call, RPT #31 || SUBCUL plus set-up: 45 cycles).",
    "3. The actor kernel is the one a C28x port would use (the M4 one, fw_mlp_dsp.c, is ARM assembly): for a layer proven to fit int32 (acc64 = 0), per row ZAPA, RPT || DMAC over the row's pairs, ADDL ACC,P, add the bias, ASRL by the row's shift, MAXL/MINL to int16 (ReLU: to [0, 32767]), store, BANZ; the weights row by row (an exporter layout option: the M4 build interleaves 4 rows, which DMAC's post-increment cannot walk). A layer that needs int64 (acc64 = 1): C28x has no repeatable 16x16 MAC into 64 bits, so per product MOV T, MPY P, and a 64-bit add (ADDUL + ADDCL): 4 cycles. The exporter's interval proof bounds every partial sum, so DMAC's two 32-bit half-sums (even and odd products) cannot overflow either.",
    "4. The ISR blocks are the portable C compiled by TI's C28x compiler: 32x32 -> 64 products as MOVL XT + IMPYL + QMPYL, 64-bit adds as ADDUL + ADDCL, 64-bit shifts as ASR64 of ACC:P (by a constant up to 16 in one instruction, by a run-time count through T), 64-bit compares as SUBUL/SUBBL + CMP64 + a branch. Operand moves between memory and ACC:P are counted with each operation; register pressure (the C28x has ACC, P, XT and eight XARn) is assumed to cost no extra spills beyond those moves.",
    "5. Operation counts per block are worst-path counts of one call (every branch of the path that runs each tick taken, the rare scale-back / isqrt path excluded as on the M4 tick table, which reports the same worst tick of a recorded episode).",
)

# operation class -> (cycles, C28x sequence, note)
TIMINGS: dict[str, tuple[int, str, str]] = {
    "alu32": (1, "ADD/SUB/AND/MOV/MIN/MAX on ACC or AXn", "1 cycle"),
    "ldst": (1, "MOVL ACC,*+XARn[k] / MOVL *+XARn[k],ACC (one 32-bit word)", "SARAM, 0 wait"),
    "mul64": (5, "MOVL XT,loc32; IMPYL P,XT,loc32; QMPYL ACC,XT,loc32", "32x32 -> 64"),
    "add64": (4, "MOVL P,loc32; ADDUL P,loc32; MOVL ACC,loc32; ADDCL ACC,loc32", "+ moves"),
    "rshift64": (6, "the half added (ADDUL/ADDCL, 2) + ASR64 ACC:P,#n (1-2) + MOV T", "round"),
    "shift64v": (3, "MOV T,loc16; ASR64 ACC:P,T / LSL64 ACC:P,T; MOVL", "run-time count"),
    "cmp64": (7, "SUBUL P,loc32; SUBBL ACC,loc32; CMP64 ACC:P; SB (4 not taken)", "clamp side"),
    "sat32": (6, "high word against the sign of the low word: MOVL, ASR, CMPL, branch", ""),
    "sat16": (8, "two MINL/MAXL-style compares of a 64-bit value", ""),
    "sin": (10, "fw_sin_q15: 2 shifts, mask, 2 table loads, SUB, MPYXU, ADD, ASR", "inline"),
    "div32": (45, "RTS 32-bit division: RPT #31 || SUBCUL + set-up", "no divide instr."),
    "branch": (6, "a data-dependent conditional branch (7 taken, 4 not: mean)", ""),
    "call": (12, "LCR + LRETR (4 + 4) + saving two XARn", "a call not inlined"),
}

# ISR blocks: name -> (group, {op class: count per tick}); groups: "fast" every tick of the
# paper setup, "slow" the 1 ms task's extra in its tick, "drive" / "drive_slow" the extra of
# the drive setup (start-up done, back-EMF observer, handover, lock-loss detector, fault
# supervisor)
BLOCKS: dict[str, tuple[str, dict[str, int]]] = {
    "ADC scaling (3 phases)": ("fast", {"mul64": 6, "add64": 3, "rshift64": 3, "ldst": 6}),
    "fw_transforms_clarke": ("fast", {"add64": 3, "mul64": 2, "rshift64": 2, "sat32": 2,
                                      "call": 1}),
    "fw_transforms_park": ("fast", {"sin": 2, "mul64": 4, "add64": 2, "rshift64": 2,
                                    "sat32": 2, "ldst": 4, "call": 1}),
    "fw_bpf_step x3 (notch d, q; demod input)": (
        "fast", {"mul64": 9, "add64": 12, "rshift64": 3, "sat32": 6, "alu32": 12, "ldst": 30,
                 "call": 3}),
    "fw_ctrl_torque_estimate": ("fast", {"mul64": 3, "rshift64": 3, "add64": 1, "sat32": 1,
                                         "call": 1}),
    "block sums, slow-task counter": ("fast", {"add64": 4, "alu32": 6, "ldst": 16,
                                               "branch": 3}),
    "fw_carrier_step, i_q* low-pass": ("fast", {"alu32": 2, "ldst": 4, "add64": 2,
                                                "rshift64": 1, "call": 1}),
    "fw_demod_step": ("fast", {"sin": 1, "mul64": 2, "add64": 2, "rshift64": 2, "sat16": 1,
                               "ldst": 6, "call": 1}),
    "decoupling feed-forward": ("fast", {"mul64": 5, "rshift64": 5, "add64": 2}),
    "fw_pi_step_lim x2 (d, q)": ("fast", {"mul64": 4, "rshift64": 4, "shift64v": 6,
                                          "add64": 6, "cmp64": 8, "sat32": 2, "ldst": 12,
                                          "call": 2}),
    "voltage limit (clamps, magnitude test)": ("fast", {"cmp64": 5, "add64": 6, "mul64": 3}),
    "V_dc scales (command by k_vdc, v_lim by r_vdc)": ("fast", {"mul64": 3, "rshift64": 3,
                                                               "sat32": 2}),
    "carrier injection": ("fast", {"sin": 1, "mul64": 1, "rshift64": 1, "add64": 1}),
    "fw_transforms_inv_park + advance": ("fast", {"sin": 2, "mul64": 5, "rshift64": 3,
                                                  "add64": 2, "sat32": 2, "call": 1}),
    "fw_svpwm_step (int32 path)": ("fast", {"mul64": 4, "rshift64": 4, "alu32": 30,
                                            "cmp64": 6, "ldst": 6, "call": 2}),
    "fw_observer_step": ("fast", {"mul64": 4, "rshift64": 3, "add64": 5, "cmp64": 4,
                                  "sat32": 2, "ldst": 10, "call": 1}),
    "fw_ctrl_step frame (ISR context, state pointers)": ("fast", {"ldst": 24, "branch": 8,
                                                                  "call": 1}),
    "fw_ctrl_form_obs": ("slow", {"mul64": 5, "rshift64": 7, "sat16": 6, "ldst": 12,
                                  "call": 1}),
    "speed PI + load feed-forward": ("slow", {"mul64": 3, "rshift64": 5, "shift64v": 3,
                                              "add64": 6, "cmp64": 6, "sat32": 1, "ldst": 8,
                                              "call": 2}),  # the feed-forward's low-pass
    "fw_vh_law_target_dvh, fw_vh_law_step": ("slow", {"mul64": 6, "rshift64": 6, "cmp64": 8, "add64": 4,
                                          "call": 5}),  # the floor: fraction, product, max
    "fw_demod_set_vh (1 / V_h)": ("slow", {"div32": 1, "alu32": 4, "call": 1}),
    "slow task frame (sums reset, mode)": ("slow", {"ldst": 16, "alu32": 8, "branch": 4,
                                                    "call": 1}),
    "fw_emf_step (without its atan2)": (
        "drive", {"mul64": 31, "rshift64": 33, "shift64v": 1, "add64": 28, "cmp64": 19,
                  "sat32": 3, "ldst": 34, "call": 6}),  # + fw_emf_adapt_psi
    "fw_cordic_atan2 x2 (fw_emf_step, fw_emf_pin)": (
        "drive", {"shift64v": 96, "add64": 96, "alu32": 48, "branch": 48, "sat32": 4,
                  "ldst": 8, "call": 2}),
    "fw_emf_pin, fw_emf_command": ("drive", {"sin": 2, "mul64": 6, "rshift64": 8, "add64": 4,
                                             "sat32": 3, "ldst": 12, "call": 2}),
    "EMF angle error and blend": ("drive", {"mul64": 2, "rshift64": 2, "sat16": 1, "add64": 4,
                                            "alu32": 4, "branch": 1}),  # the lerp to e_EMF
    "V_dc low-pass, EMF v_dt by r_vdc": ("drive", {"mul64": 2, "rshift64": 2, "add64": 2,
                                                    "ldst": 4}),
    "fw_ctrl_vdc_update (2 divisions 64/32)": ("drive_slow", {"div32": 4, "rshift64": 1,
                                                              "cmp64": 4, "ldst": 6, "call": 1}),
    "fw_handover_weight": ("drive_slow", {"mul64": 2, "rshift64": 2, "cmp64": 8, "call": 3}),
    "fw_lockloss_step + supervise": ("drive_slow", {"mul64": 5, "rshift64": 8, "cmp64": 10,
                                                    "add64": 4, "alu32": 28, "ldst": 22,
                                                    "call": 3}),  # + the ROLLBACK snapshots
    "fw_fault_step (fault supervisor)": ("drive_slow", {"mul64": 1, "rshift64": 1, "add64": 4,
                                                        "cmp64": 8, "alu32": 18, "ldst": 22,
                                                        "branch": 7, "call": 1}),  # WRONG_WAY
}  # fmt: skip


def _ops_cycles(ops: dict[str, int]) -> int:
    return sum(TIMINGS[k][0] * n for k, n in ops.items())


def tick_cycles() -> dict:
    """The ISR tick estimate: cycles per block and the fast / slow ticks of the paper setup
    and of the drive setup (start-up, back-EMF handover, lock-loss detector)."""
    blocks = {name: {"group": g, "ops": ops, "cycles": _ops_cycles(ops)}
              for name, (g, ops) in BLOCKS.items()}  # fmt: skip
    by = {g: sum(b["cycles"] for b in blocks.values() if b["group"] == g)
          for g in ("fast", "slow", "drive", "drive_slow")}  # fmt: skip
    return {
        "blocks": blocks,
        "paper_fast_tick": by["fast"],
        "paper_slow_tick": by["fast"] + by["slow"],
        "drive_fast_tick": by["fast"] + by["drive"],
        "drive_slow_tick": by["fast"] + by["slow"] + by["drive"] + by["drive_slow"],
    }


# actor kernel pieces (assumption 3), cycles
ROW_INT32 = 13  # MOVL XAR4 (x), ZAPA, RPT start 2, ADDL P, bias, MOV T + ASRL, MAXL, MINL,
#                 store, BANZ taken 4: 1 + 1 + 2 + 1 + 1 + 2 + 2 + 1 + 4 = 15 - 2 (RPT start
#                 counted in RPT_START)
RPT_START = 2
ROW_INT64 = 24  # x pointer, zero the 64-bit sum, bias (add64), 64-bit shift + two 64-bit
#                 compares (saturation to int16), store, BANZ
MAC_INT64 = 4  # MOV T,*XAR4++; MPY P,T,*XAR7++; ADDUL; ADDCL (with the sign word)
LAYER_CALL = 20  # LCR/LRETR, pointer set-up from the layer struct
STEP_FIXED = 30 + 30 + 40  # fw_mlp_step frame + ping-pong; tanh (table, interp.); output scale
CLAMP_PER_INPUT = 6  # load, two compares against in_lo/in_hi, store


def actor_cycles(sizes: Sequence[int], acc64: Sequence[int]) -> dict:
    """The actor estimate for layer sizes (n_in, hidden..., n_out) with acc64[l] (1: layer l
    accumulates in int64): cycles per layer and in total, MACs, cycles per MAC."""
    sizes = [int(s) for s in sizes]
    if len(sizes) < 2 or min(sizes) < 1 or len(acc64) != len(sizes) - 1:
        raise ParameterError(
            f"actor sizes {sizes} with acc64 {list(acc64)}: need one flag per layer"
        )
    layers = []
    for n_in, n_out, wide in zip(sizes[:-1], sizes[1:], acc64, strict=True):
        pairs = math.ceil(n_in / 2)
        if wide:
            row = ROW_INT64 + MAC_INT64 * 2 * pairs
        else:
            row = ROW_INT32 + RPT_START + pairs
        layers.append({"n_in": n_in, "n_out": n_out, "acc64": int(wide),
                       "cycles": LAYER_CALL + n_out * row})  # fmt: skip
    total = STEP_FIXED + CLAMP_PER_INPUT * sizes[0] + sum(la["cycles"] for la in layers)
    macs = sum(a * b for a, b in itertools.pairwise(sizes))
    return {"sizes": sizes, "layers": layers, "cycles": total, "macs": macs,
            "cycles_per_mac": round(total / macs, 2)}  # fmt: skip


def _m4_figures(latency: Sequence[dict]) -> dict:
    """Cortex-M4 central cycles from `pirlhfi bench latency` results: the actors (sizes, acc64
    as recorded or None, the best variant's cycles) and the paper / drive tick figures."""
    out: dict = {"actor": [], "tick": {}}
    for res in latency:
        for key, m in res.get("measurements", {}).items():
            best = min(r["cycles"]["central"] for r in m["variants"].values())
            if key == "actor":
                acc = m.get("acc64")
                out["actor"].append((tuple(int(v) for v in m["sizes"]),
                                     None if acc is None else tuple(int(v) for v in acc), best))  # fmt: skip
            elif key in ("tick", "tick_drive"):
                setup = "paper" if key == "tick" else "drive"
                out["tick"][f"{setup}_fast_tick"] = int(m["fast_tick_cycles"])
                out["tick"][f"{setup}_slow_tick"] = int(m["slow_tick_cycles"])
    return out


def estimate(
    hidden_sizes: Sequence[int] = (8, 16, 24, 32, 40, 48, 56, 64),
    n_in: int = 6,
    clock_mhz: float = CLOCK_MHZ,
    budget_us: float = BUDGET_US,
    latency: Sequence[dict] = (),
) -> dict:
    """The estimate: the actor n_in-h-h-1 for every h (layers 1-2 int32, the output layer
    int64 as the bench's random actor; and the all-int64 hidden layers of the quick run's
    export for h = 64), the ISR tick blocks; each in cycles and µs at clock_mhz, the actor
    against budget_us; M4 figures from the given latency results where they have the size."""
    if not (clock_mhz > 0 and budget_us > 0):
        raise ParameterError(f"clock {clock_mhz} MHz and budget {budget_us} µs must be > 0")
    m4 = _m4_figures(latency)
    budget = int(budget_us * clock_mhz)
    actors = []
    variants = [((n_in, h, h, 1), (0, 0, 1), "layers 1-2 int32") for h in hidden_sizes]
    variants.append(((n_in, 64, 64, 1), (0, 1, 1), "layers 2-3 int64 (quick run's export)"))
    for sizes, acc64, what in variants:
        a = actor_cycles(sizes, acc64)
        a["accumulation"] = what
        a["us"] = round(a["cycles"] / clock_mhz, 2)
        a["fits"] = a["cycles"] <= budget
        actors.append(a)
    # the actors of the M4 results, estimated as recorded (acc64 assumed [0, ..., 0, 1], the
    # bench's usual proof, where the result does not record it)
    compare = []
    for sizes, acc, m4_cycles in m4["actor"]:
        flags = acc if acc is not None else (0,) * (len(sizes) - 2) + (1,)
        a = actor_cycles(sizes, flags)
        a["acc64"] = list(flags)
        a["acc64_recorded"] = acc is not None
        a["m4_cycles"] = m4_cycles
        a["us"] = round(a["cycles"] / clock_mhz, 2)
        a["fits"] = a["cycles"] <= budget
        compare.append(a)
    fitting = [a for a in actors if a["fits"] and a["accumulation"] == "layers 1-2 int32"]
    tick = tick_cycles()
    tick["m4_cycles"] = m4["tick"]
    tick["us"] = {k: round(tick[k] / clock_mhz, 2) for k in
                  ("paper_fast_tick", "paper_slow_tick", "drive_fast_tick", "drive_slow_tick")}  # fmt: skip
    return {
        "bench": "c2000",
        "kind": "estimate (operation counts x C28x instruction cycles), not a measurement",
        "clock_mhz": clock_mhz,
        "budget_us": budget_us,
        "budget_cycles": budget,
        "largest_fitting_hidden": max((a["sizes"][1] for a in fitting), default=None),
        "actor": actors,
        "actor_vs_m4": compare,
        "tick": tick,
        "timings": {k: {"cycles": c, "sequence": s, "note": n} for k, (c, s, n) in TIMINGS.items()},
        "actor_kernel": {
            "row_int32": ROW_INT32,
            "rpt_start": RPT_START,
            "row_int64": ROW_INT64,
            "mac_int64": MAC_INT64,
            "layer_call": LAYER_CALL,
            "step_fixed": STEP_FIXED,
            "clamp_per_input": CLAMP_PER_INPUT,
        },
        "assumptions": list(ASSUMPTIONS),
    }


def markdown(res: dict) -> str:
    """The estimate as Markdown: the actor table (with the M4 figures) and the ISR blocks."""
    mhz = res["clock_mhz"]
    lines = [
        f"C2000-class (C28x, {mhz:g} MHz) cycle ESTIMATE: operation counts of the firmware's C "
        "times C28x instruction cycles (verify/c2000.py states every assumption); not a "
        f"measurement. Actor budget {res['budget_us']:g} µs = {res['budget_cycles']:,} cycles. "
        "Cortex-M4 figures: `pirlhfi bench latency` (emulated, TRM timing table; the best "
        "build) of the results given.",
        "",
        "| actor | accumulation | MACs | C28x cycles (est.) | µs | cycles/MAC | fits |",
        "|---|---|---|---|---|---|---|",
    ]
    for a in res["actor"]:
        lines.append(
            f"| {'-'.join(map(str, a['sizes']))} | {a['accumulation']} | {a['macs']:,} | "
            f"{a['cycles']:,} | {a['us']:.1f} | {a['cycles_per_mac']:.2f} | "
            f"{'yes' if a['fits'] else 'no'} |"
        )
    h = res["largest_fitting_hidden"]
    lines += ["", f"Largest hidden size that fits {res['budget_us']:g} µs: "
              f"{'none' if h is None else f'{h}-{h}'} (of the sizes estimated).", ""]  # fmt: skip
    if res["actor_vs_m4"]:
        lines += [
            "The actors of the given Cortex-M4 results, estimated with their accumulation:",
            "",
            "| actor | acc64 per layer | C28x cycles (est.) | µs | Cortex-M4 cycles | µs |",
            "|---|---|---|---|---|---|",
        ]
        for a in res["actor_vs_m4"]:
            acc = ",".join(map(str, a["acc64"])) + ("" if a["acc64_recorded"] else " (assumed)")
            lines.append(
                f"| {'-'.join(map(str, a['sizes']))} | {acc} | {a['cycles']:,} | {a['us']:.1f} "
                f"| {a['m4_cycles']:,} | {a['m4_cycles'] / mhz:.1f} |"
            )
        lines.append("")
    t = res["tick"]
    lines += ["| ISR tick | C28x cycles (est.) | µs | Cortex-M4 cycles |", "|---|---|---|---|"]
    names = {"paper_fast_tick": "paper setup, without the slow task",
             "paper_slow_tick": "paper setup, with the slow task",
             "drive_fast_tick": "drive setup (EMF, handover, lock loss), without the slow task",
             "drive_slow_tick": "drive setup, with the slow task"}  # fmt: skip
    for k, label in names.items():
        m4 = t["m4_cycles"].get(k)
        lines.append(f"| {label} | {t[k]:,} | {t['us'][k]:.1f} | "
                     f"{'-' if m4 is None else f'{m4:,}'} |")  # fmt: skip
    lines += ["", "| block | runs in | operations | C28x cycles (est.) |", "|---|---|---|---|"]
    for name, b in t["blocks"].items():
        ops = ", ".join(f"{n} {k}" for k, n in b["ops"].items())
        lines.append(f"| {name} | {b['group']} | {ops} | {b['cycles']:,} |")
    lines += ["", "| operation | C28x cycles | sequence |", "|---|---|---|"]
    for k, v in res["timings"].items():
        lines.append(f"| {k} | {v['cycles']} | {v['sequence']} |")
    lines += ["", "Assumptions:", ""]
    lines += [f"{a}" for a in res["assumptions"]]
    return "\n".join(lines).rstrip() + "\n"
