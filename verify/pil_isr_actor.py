"""The whole ISR with the embedded actor on the emulated Cortex-M4, in lock-step with the host C
and the golden model; worst-case inputs and the branch coverage of the traced ticks.

verify/pil_isr.py ``scenario_inputs`` records the controller inputs of every tick of one
scenario (sim/scenarios.py) run by the golden controller with the actor in the closed loop
(sim/scenario_run.py: profiles, start angle, estimate upset, as SIL runs it). The replay feeds
those inputs alone: an estimate upset (the provoked lock loss of the range set) is not applied
again, so after it the C and the golden model are compared on the recorded inputs, not on the
recorded loop's states.
``IsrBuild`` cross-builds fw_ctrl_step with the export's weights (portable or the SMLAD kernel);
``replay`` runs a sequence of inputs through it in Unicorn, one ``fw_ctrl_step`` call per tick,
and compares the duties and every state byte with the golden model after every tick (the same
inputs through the host C are compared by lockstep.lockstep_inputs); each traced tick is costed
by the cycle model (verify/cycles.py) and its executed blocks are kept for the coverage.
Since the controller is deterministic, equal states and duties on every tick of the recorded
inputs is the same as equality in the closed loop (up to such an upset).

``worst_case_inputs`` makes the inputs that drive the branches a benign episode leaves alone:
uniformly fuzzed ADC codes (every current the 16-bit ADC can report), a speed reference
stepping between ±w_max and the slow task every n_slow ticks, under a cfg with the voltage limit
raised to 1.2 V_dc/√3 so that both the voltage-circle scale-back and the SVPWM scale-back run.

``coverage`` maps the conditional branches of the controller's functions (capstone over the
ELF's code) to source lines (arm-none-eabi-addr2line on the image built with -g: the
toolchain's own tool, no new dependency) and counts, from the executed blocks, how often each
was taken and not taken. Instructions predicated by IT blocks are conditional too but do not
end a block, so the block trace cannot see which way they went: they are listed as "IT" rows
with the count of executions of their block.
"""

from __future__ import annotations

import subprocess
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp, status
from pirlhfi.sim.params import SimPars
from pirlhfi.verify.c_controller import ExportedActor
from pirlhfi.verify.cycles import BANDS, CycleModel
from pirlhfi.verify.firmware import firmware_dir
from pirlhfi.verify.lockstep import golden_run
from pirlhfi.verify.pil import PilError, variant_flags
from pirlhfi.verify.pil_ctrl import ArmCtrl, ctrl_image
from pirlhfi.verify.pil_isr import field_bytes, scenario_inputs

__all__ = [
    "IsrBuild",
    "ReplayResult",
    "coverage",
    "coverage_markdown",
    "executed_functions",
    "replay",
    "worst_case_inputs",
]


def worst_case_inputs(
    cfg: np.ndarray, n_ticks: int, seed: int, v_lim_factor: float = 1.2
) -> tuple[np.ndarray, np.ndarray]:
    """(cfg with v_lim raised to v_lim_factor · v_dc/√3, n_ticks inputs): ADC codes uniform in
    0..65535 per phase, the DC-link code uniform over the codes of cfg vdc_min..vdc_max (the
    measurement's whole range, no VDC_LOW trip), w_ref switching between ±cfg.obs.w_max every
    37 ticks, vh_cmd uniform over ±2 V (Q10)."""
    if n_ticks < 1 or not v_lim_factor > 0:
        raise ParameterError("worst_case_inputs: need n_ticks >= 1 and v_lim_factor > 0")
    rng = np.random.default_rng(seed)
    cfg = np.array(cfg, copy=True)
    cfg["v_lim"] = round(v_lim_factor * int(cfg["svpwm"]["v_dc"][0]) / np.sqrt(3.0))
    ins = np.zeros(n_ticks, dtype=ctrl.ctrl_in_t)
    ins["adc"] = rng.integers(0, 65536, (n_ticks, 3))
    w_max = int(cfg["obs"]["w_max"][0])
    ins["w_ref"] = np.where((np.arange(n_ticks) // 37) % 2 == 0, w_max, -w_max)
    ins["vh_cmd"] = rng.integers(-2048, 2049, n_ticks)
    gain = int(cfg["vdc_gain"][0]) or 1  # Q10 V per code, Q16
    lo, hi = (-(-int(cfg[k][0]) * 2**16 // gain) for k in ("vdc_min", "vdc_max"))
    ins["adc_vdc"] = rng.integers(lo, max(hi, lo + 1), n_ticks)
    return cfg, ins


@dataclass(frozen=True)
class IsrBuild:
    """fw_ctrl_step (+ the actor of an export folder) cross-built as one variant: O2, O3,
    O3-unroll (portable C) or dsp-<same> (the SMLAD kernel of fw_mlp_dsp.c); with -g."""

    image: object  # pil.Image
    variant: str
    cflags: str
    prefix: str | None  # the actor's C prefix, None: no actor

    @classmethod
    def make(cls, actor: ExportedActor | None, variant: str, build_dir: Path) -> IsrBuild:
        """Cross-build the controller with the actor's weights for ``variant``."""
        opt, dsp = variant_flags(variant)
        sources: tuple[Path, ...] = ()
        includes: tuple[Path, ...] = ()
        defines: tuple[str, ...] = ()
        if actor is not None:
            sources, includes = (actor.folder / f"{actor.prefix}_weights.c",), (actor.folder,)
        if dsp:
            sources += (firmware_dir() / "src" / "fw_mlp_dsp.c",)
            defines = ("FW_MLP_DSP",)
        flags = (*opt, "-g")
        image = ctrl_image(build_dir, flags, sources, includes, defines)
        cflags = " ".join([*flags, *(f"-D{d}" for d in defines)])
        return cls(image, variant, cflags, None if actor is None else actor.prefix)


@dataclass
class ReplayResult:
    """One replay: ticks compared, first mismatching tick (None: none), worst cycles per band
    over all ticks, over the slow-task ticks and over the others, and the executed blocks."""

    ticks: int
    first_mismatch: int | None
    cycles: dict[str, int]
    cycles_slow_tick: dict[str, int]
    cycles_fast_tick: dict[str, int]
    blocks: Counter = field(default_factory=Counter)  # (addr, size) -> executions
    edges: Counter = field(default_factory=Counter)  # (block addr, next addr) -> count

    def as_dict(self) -> dict:
        """JSON-able summary (without the block counts)."""
        return {
            "ticks": self.ticks,
            "first_mismatch_tick": self.first_mismatch,
            "bit_exact": self.first_mismatch is None,
            "cycles": self.cycles,
            "cycles_slow_tick": self.cycles_slow_tick,
            "cycles_fast_tick": self.cycles_fast_tick,
        }


def replay(
    build: IsrBuild,
    cfg: np.ndarray,
    ins: np.ndarray,
    model: mlp.MlpModel,
    trace: bool = True,
    wait_states: int = 0,
) -> ReplayResult:
    """fw_ctrl_init + fw_ctrl_step per tick of ins on ARM, compared with the golden model
    (actor ``model``, mlp.EMPTY for none) after init and after every tick: duties and every
    state byte. With ``trace`` every tick is costed (worst case kept) and its blocks counted."""
    st, init_state, hist, outs = golden_run(cfg, ins, model)
    if st != status.OK:
        raise ParameterError(f"the golden ctrl.init rejects the cfg: {status.name(st)}")
    arm = ArmCtrl.load(build.image.elf, cfg, build.prefix, wait_states)
    cm = CycleModel(arm.pil.read_code, wait_states=wait_states)
    n_state = ctrl.ctrl_state_t.itemsize
    st_arm = arm.init()
    if st_arm != status.OK:
        raise ModelFileError(f"fw_ctrl_init on ARM returned {st_arm} ({status.name(st_arm)})")
    mask = field_bytes(ctrl.ctrl_state_t)
    first = None
    if not np.array_equal(
        arm.state_bytes()[mask],
        np.frombuffer(init_state.tobytes(), np.uint8)[mask],
    ):
        first = -1
    hist_bytes = hist.view(np.uint8).reshape(len(ins), n_state)[:, mask]
    slow = np.concatenate([[init_state["slow_count"]], hist["slow_count"][:-1]]) == 0
    worst = {g: dict.fromkeys(BANDS, 0) for g in ("all", "slow", "fast")}
    res = ReplayResult(len(ins), None, worst["all"], worst["slow"], worst["fast"])
    raw_ins = np.ascontiguousarray(ins).view(np.uint8).reshape(len(ins), -1)
    for k in range(len(ins)):
        tr = arm.step(raw_ins[k], trace=trace, flash_reads=trace and wait_states > 0)
        ok = np.array_equal(arm.state_bytes()[mask], hist_bytes[k])
        if first is None and not (ok and np.array_equal(arm.duty(), outs[k]["duty"])):
            first = k
        if tr is None:
            continue
        est = cm.estimate(tr.block_addrs, tr.block_sizes, tr.return_addr, tr.flash_reads)
        for g in ("all", "slow" if slow[k] else "fast"):
            for band in BANDS:
                worst[g][band] = max(worst[g][band], est.cycles[band])
        res.blocks.update(zip(tr.block_addrs.tolist(), tr.block_sizes.tolist(), strict=True))
        nxt = np.append(tr.block_addrs[1:], tr.return_addr)
        res.edges.update(zip(tr.block_addrs.tolist(), nxt.tolist(), strict=True))
    res.first_mismatch = first
    return res


_COND = ("eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt",
         "gt", "le")  # fmt: skip


def _source_lines(elf: Path, addrs: list[int]) -> dict[int, str]:
    """addr -> "file.c:line (function)" by arm-none-eabi-addr2line (the DWARF line table; an
    inlined function's own line and name)."""
    if not addrs:
        return {}
    cmd = ["arm-none-eabi-addr2line", "-f", "-e", str(elf), *(hex(a) for a in addrs)]
    try:
        lines = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError) as e:
        raise PilError(f"arm-none-eabi-addr2line failed: {e}") from e
    return {
        a: f"{Path(lines[2 * k + 1].split(' ')[0]).name} ({lines[2 * k]})"
        for k, a in enumerate(addrs)
    }


def executed_functions(build: IsrBuild, results: list[ReplayResult]) -> list[str]:
    """The functions of the image that ran a block in the replays (address order)."""
    from pirlhfi.verify.pil import read_elf

    syms = read_elf(build.image.elf).symbols
    starts = sorted((a, n) for n, (a, sz) in syms.items() if sz > 0 and not n.startswith("pil_"))
    ran = {a for r in results for (a, _s) in r.blocks}
    out = []
    for _a, n in starts:
        lo, sz = syms[n]
        if any(lo <= x < lo + sz for x in ran):
            out.append(n)
    return out


def coverage(build: IsrBuild, results: list[ReplayResult], functions: list[str]) -> list[dict]:
    """One row per conditional branch and IT instruction in ``functions`` of the build:
    address, instruction, source line, executions (of its block), and for branches the times
    taken and not taken (fall-through edges of the block trace), over the replays."""
    import capstone

    from pirlhfi.verify.pil import read_elf

    elf = read_elf(build.image.elf)
    blocks: Counter = Counter()
    edges: Counter = Counter()
    for r in results:
        blocks.update(r.blocks)
        edges.update(r.edges)
    cs = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB + capstone.CS_MODE_MCLASS)
    seg_addr, seg_data, _ = min(elf.segments)
    rows = []
    for name in functions:
        if name not in elf.symbols:
            raise PilError(f"{name} is not in the image")
        lo, size = elf.symbols[name]
        here = [(a, s, n) for (a, s), n in blocks.items() if a < lo + size and a + s > lo]
        for insn in cs.disasm(seg_data[lo - seg_addr : lo - seg_addr + size], lo):
            m = insn.mnemonic.split(".")[0]
            if m in ("cbz", "cbnz") or (m.startswith("b") and m[1:] in _COND):
                kind = "branch"
            elif m.startswith("it"):
                kind = "IT"
            else:
                continue
            end = insn.address + insn.size
            runs = sum(n for a, s, n in here if a <= insn.address < a + s)
            row = {"function": name, "addr": insn.address, "kind": kind, "runs": int(runs),
                   "insn": f"{insn.mnemonic} {insn.op_str}"}  # fmt: skip
            if kind == "branch":
                fall = sum(
                    edges[(a, end)] for a, s, _n in here if a + s == end and a <= insn.address
                )
                row["not_taken"] = int(fall)
                row["taken"] = int(runs - fall)
            rows.append(row)
    where = _source_lines(Path(build.image.elf), [r["addr"] for r in rows])
    for r in rows:
        r["source"] = where[r["addr"]]
    return rows


def coverage_markdown(rows: list[dict], what: str) -> str:
    """The coverage table: per function the branches seen both ways / one way / never, then
    every conditional branch and IT block with its counts."""
    lines = [f"Branch coverage of fw_ctrl_step and its callees on the emulated Cortex-M4 ({what}).",
             "", "| function | cond. branches | both ways | taken only | not taken only | never run "
             "| IT blocks run / all |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for fn in dict.fromkeys(r["function"] for r in rows):
        br = [r for r in rows if r["function"] == fn and r["kind"] == "branch"]
        its = [r for r in rows if r["function"] == fn and r["kind"] == "IT"]
        both = sum(r["taken"] > 0 and r["not_taken"] > 0 for r in br)
        t_only = sum(r["taken"] > 0 and r["not_taken"] == 0 for r in br)
        n_only = sum(r["taken"] == 0 and r["not_taken"] > 0 for r in br)
        never = sum(r["runs"] == 0 for r in br)
        it_run = sum(r["runs"] > 0 for r in its)
        lines.append(f"| {fn} | {len(br)} | {both} | {t_only} | {n_only} | {never} | "
                     f"{it_run} / {len(its)} |")  # fmt: skip
    lines += ["", "| function | address | instruction | source | runs | taken | not taken |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        t = r.get("taken", "-")
        nt = r.get("not_taken", "-")
        lines.append(f"| {r['function']} | {r['addr']:#x} | `{r['insn']}` | {r['source']} | "
                     f"{r['runs']} | {t} | {nt} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def run_suite(
    actors: dict[str, ExportedActor],
    chosen: list[scenarios.Scenario],
    duration: float,
    variants: tuple[str, ...],
    build_dir: Path,
    traced_ticks: int = 300,
    worst_ticks: int = 2000,
    seed: int = 0,
    pars: SimPars | None = None,
    base: CtrlPars | None = None,
    progress: bool = True,
) -> tuple[dict, str]:
    """Every actor x scenario x build: the scenario's inputs recorded from the golden closed
    loop (duration s), through the host C (lockstep.lockstep_inputs) and the ARM build
    (``replay``) against the golden model, every tick; the first ``traced_ticks`` of each
    traced for cycles and coverage; then ``worst_ticks`` of ``worst_case_inputs`` per actor and
    build, all traced. pars / base: the plant and the controller tuning (default SimPars(),
    CtrlPars()), the actor's contract applied to base. Returns (result dict, coverage Markdown of the first actor's first
    build over all its traced ticks)."""
    from tqdm import tqdm

    from pirlhfi.verify.c_controller import actor_pointer, build_ctrl, mlp_model_from_c
    from pirlhfi.verify.lockstep import lockstep_inputs

    pars = pars or SimPars()
    out: dict = {"duration_s": duration, "traced_ticks_per_scenario": traced_ticks,
                 "worst_case_ticks": worst_ticks, "seed": seed, "actors": {}}  # fmt: skip
    cov_md = ""
    for name, exp in actors.items():
        mod = build_ctrl(build_dir / "cffi", actor=exp)
        model = mlp_model_from_c(mod, actor_pointer(mod, exp))
        cp = exp.ctrl(base or CtrlPars())
        builds = {v: IsrBuild.make(exp, v, build_dir) for v in variants}
        entry: dict = {"folder": str(exp.folder), "sizes": [int(s) for s in model.sizes],
                       "acc64": [int(a) for a in model.acc64], "scenarios": {},
                       "worst_case": {}, "builds": {v: b.cflags for v, b in builds.items()}}  # fmt: skip
        traced: dict[str, list[ReplayResult]] = {v: [] for v in variants}
        for sc in tqdm(chosen, desc=f"PIL ISR {name}", unit="scenario", disable=not progress):
            cfg, ins = scenario_inputs(pars, cp, sc, duration, seed, model)
            host = lockstep_inputs(mod, cfg, ins, exp)
            row: dict = {"ticks": len(ins), "slow_ticks": int(np.ceil(len(ins) / int(cfg["n_slow"][0]))),
                         "host_c_mismatch": None if host.mismatch is None else str(host.mismatch)}  # fmt: skip
            for v, b in builds.items():
                r = replay(b, cfg, ins[:traced_ticks], model, trace=True)
                rest = replay(b, cfg, ins, model, trace=False)  # every tick, untraced
                traced[v].append(r)
                row[v] = {**r.as_dict(), "ticks_compared": rest.ticks,
                          "first_mismatch_tick": rest.first_mismatch,
                          "bit_exact": rest.first_mismatch is None and r.first_mismatch is None}  # fmt: skip
            entry["scenarios"][sc.name] = row
        cfg0 = build_cfgs(cp, pars, 1)
        for v, b in builds.items():
            cw, iw = worst_case_inputs(cfg0, worst_ticks, seed + 1)
            r = replay(b, cw, iw, model, trace=True)
            host = lockstep_inputs(mod, cw, iw, exp)
            traced[v].append(r)
            entry["worst_case"][v] = {**r.as_dict(), "host_c_mismatch": None if host.mismatch
                                      is None else str(host.mismatch)}  # fmt: skip
            allr = traced[v]
            entry["worst_case"][v]["max_over_all_traced"] = {
                g: {band: max(getattr(x, g)[band] for x in allr) for band in BANDS}
                for g in ("cycles", "cycles_slow_tick", "cycles_fast_tick")
            }
        if not cov_md:
            v0 = variants[0]
            rows = coverage(builds[v0], traced[v0], executed_functions(builds[v0], traced[v0]))
            what = (f"actor {name}, build {v0} `{builds[v0].cflags}`: the first {traced_ticks} "
                    f"ticks of each of {len(chosen)} scenarios + {worst_ticks} worst-case ticks")  # fmt: skip
            cov_md = coverage_markdown(rows, what)
            entry["coverage_build"] = v0
        out["actors"][name] = entry
    out["bit_exact"] = all(
        (row["host_c_mismatch"] is None and all(row[v]["bit_exact"] for v in variants))
        for a in out["actors"].values()
        for row in a["scenarios"].values()
    ) and all(
        w["bit_exact"] and w["host_c_mismatch"] is None
        for a in out["actors"].values()
        for w in a["worst_case"].values()
    )
    return out, cov_md
