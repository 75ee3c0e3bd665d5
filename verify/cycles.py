"""Cortex-M4 cycle model: an executed-block trace (verify/pil.py) -> cycles, as a band.

Each distinct basic block is disassembled once with capstone (Thumb-2, M-profile) and costed
with the instruction timings of the ARM Cortex-M4 TRM (r0p1, "Instruction set summary",
"Cortex-M4 instructions timing"; the load/store pairing rules are the same text as in the
Cortex-M3 TRM "Load/store timings"). Per instruction class, in cycles (low / central / high):

=====================================  ==================  =====================================
class                                  cycles              notes
=====================================  ==================  =====================================
alu (data processing, moves, shifts,   1                   +P if it writes the PC
saturate, bit-field, extend, pack)
mul (MUL, MLA, MLS, SMULxy, SMLAxy,    1                   the TRM lists every M4 multiply and
SMLAD, SMUAD, SMULL, UMULL, ...)                           MAC (32- and 64-bit result) as 1
mul64acc (SMLAL, SMLALxy, SMLALD,      1 / 1 / 2           the M3 TRM gives long MACs 4-7
SMLSLD, UMLAL, UMAAL)                                      cycles; the M4 TRM says 1; the high
                                                           band allows a second cycle
div (SDIV, UDIV)                       2 / 12 / 12         2-12 by operand values (early exit);
                                                           not seen in a block trace, so the
                                                           central value is the worst case
load (LDR, LDRB/H, LDRSB/H, LDREX)     2, or 1 pipelined   pipelined: directly after a single
                                                           LDR whose results are not the new
                                                           address (low: after any single LDR;
                                                           high: never); high +1 for a literal
                                                           (PC-relative) load; +P if it loads PC
store (STR, STRB, STRH, STREX)         1 / 1 / 2           buffered; high: write-buffer stall
load/store double (LDRD, STRD)         3                   N + 1 with N = 2
multiple (LDM, STM, PUSH, POP)         N + 1               +P if PC is in the list
branch (B, B<cc>, CBZ, CBNZ)           1                   +P when taken
call/return (BL, BLX, BX)              1                   +P (taken unless a failed condition)
table branch (TBB, TBH)                2 / 2 / 3           +P
it (IT)                                0 / 0 or 1 / 1      central: folded (0) when the previous
                                                           instruction of the block is 16-bit
other (NOP, barriers, MRS, ...)        1
=====================================  ==================  =====================================

P, the pipeline refill after a taken branch, is 1 / 2 / 3 (low / central / high). A branch is
taken when the next executed block does not start where this block ends. The high band also
adds the address-generation stall of the TRM: +1 for a load/store whose address register was
written by the instruction just before it (no forwarding path). Instructions of an IT block are
costed as executed (the trace does not show which conditions failed). Pairing and folding look
at the previous instruction, also across a block the emulator split without a branch (it splits
at 1 KiB page boundaries); after a branch nothing pairs.

Flash wait states W (default 0): W cycles per 16-byte flash line that a block's instructions
span, every time the block runs (no instruction cache: a pessimistic prefetch model); W per
literal-pool load (PC-relative, found in the disassembly); and W per read from the const tables
(.rodata, recorded by the harness) that leaves the 16-byte line of the previous table read (one
line of data buffer). W is added to all three bands.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pirlhfi.sim.errors import ParameterError

BANDS = ("low", "central", "high")
REFILL = {"low": 1, "central": 2, "high": 3}  # P per band
FLASH_LINE_BYTES = 16

_MUL = {
    "mul", "mla", "mls", "umull", "smull", "smmul", "smmulr", "smmla", "smmlar", "smmls",
    "smmlsr", "smlad", "smladx", "smlsd", "smlsdx", "smuad", "smuadx", "smusd", "smusdx",
    "smulbb", "smulbt", "smultb", "smultt", "smulwb", "smulwt", "smlabb", "smlabt", "smlatb",
    "smlatt", "smlawb", "smlawt",
}  # fmt: skip
_MUL64ACC = {
    "smlal", "smlalbb", "smlalbt", "smlaltb", "smlaltt", "smlald", "smlaldx", "smlsld",
    "smlsldx", "umlal", "umaal",
}  # fmt: skip
_DIV = {"sdiv", "udiv"}
_LOAD = {"ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "ldrt", "ldrbt", "ldrht", "ldrsbt", "ldrsht",
         "ldrex", "ldrexb", "ldrexh"}  # fmt: skip
_STORE = {"str", "strb", "strh", "strt", "strbt", "strht", "strex", "strexb", "strexh"}
_DUAL = {"ldrd", "strd"}
_MULTIPLE = {"ldm", "ldmdb", "stm", "stmdb", "push", "pop"}
_BRANCH = {"b", "cbz", "cbnz"}
_CALL = {"bl", "blx", "bx"}
_TABLE = {"tbb", "tbh"}
_OTHER = {"nop", "bkpt", "dmb", "dsb", "isb", "mrs", "msr", "cpsid", "cpsie", "wfi", "wfe",
          "sev", "svc", "udf", "yield"}  # fmt: skip


@dataclass(frozen=True)
class BlockCost:
    """Static cost of one basic block per band, without the taken-branch refill."""

    instructions: int
    base: dict[str, int]  # band -> cycles
    ends_in_pc_write: bool  # the last instruction can branch (P is added when it does)
    classes: dict[str, int]  # class -> instruction count
    flash_lines: int  # 16-byte flash lines the block spans (0 outside flash)
    literal_loads: int  # PC-relative loads (literal pool in flash)
    last: tuple | None  # (class, registers written, size) of the last instruction


@dataclass(frozen=True)
class CycleEstimate:
    """Cycles of one traced call: per band, with the instruction count and class mix."""

    instructions: int
    cycles: dict[str, int]  # band -> cycles, wait states included
    taken_branches: int
    wait_state_cycles: int
    classes: dict[str, int]

    def as_dict(self) -> dict:
        """JSON-able form."""
        return {
            "instructions": self.instructions,
            "cycles": dict(self.cycles),
            "taken_branches": self.taken_branches,
            "wait_state_cycles": self.wait_state_cycles,
            "classes": dict(sorted(self.classes.items())),
        }


def _classify(name: str) -> str:
    for cls, names in (
        ("mul", _MUL),
        ("mul64acc", _MUL64ACC),
        ("div", _DIV),
        ("load", _LOAD),
        ("store", _STORE),
        ("dual", _DUAL),
        ("multiple", _MULTIPLE),
        ("branch", _BRANCH),
        ("call", _CALL),
        ("table", _TABLE),
        ("other", _OTHER),
    ):
        if name in names:
            return cls
    return "it" if name == "it" else "alu"


class CycleModel:
    """Costs executed-block traces of one image; caches each block's disassembly and cost."""

    def __init__(
        self,
        read_code: Callable[[int, int], bytes],
        wait_states: int = 0,
        flash_range: tuple[int, int] = (0x0800_0000, 0x0808_0000),
    ) -> None:
        """``read_code(addr, size)`` returns instruction bytes; ``wait_states`` W >= 0 cycles."""
        import capstone

        if not (isinstance(wait_states, int) and 0 <= wait_states <= 15):
            raise ParameterError(f"flash wait states must be an int in 0..15, got {wait_states!r}")
        self.read_code = read_code
        self.wait_states = wait_states
        self.flash_range = flash_range
        self._cs = capstone.Cs(
            capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB + capstone.CS_MODE_MCLASS
        )
        self._cs.detail = True
        self._cache: dict[tuple[int, int], BlockCost] = {}

    def block(self, addr: int, size: int, carry: tuple | None = None) -> BlockCost:
        """Static cost of the block of ``size`` bytes at ``addr`` (cached); ``carry`` is the
        ``last`` of the block that fell through into this one (pairing across the split)."""
        key = (int(addr), int(size), carry)
        cost = self._cache.get(key)
        if cost is None:
            cost = self.sequence(self.read_code(key[0], key[1]), key[0], carry)
            self._cache[key] = cost
        return cost

    def sequence(self, code: bytes, addr: int, carry: tuple | None = None) -> BlockCost:
        """Cost of straight-line ``code`` at ``addr`` per band (refill P not included), after
        the instruction described by ``carry`` (BlockCost.last), if any."""
        from capstone import arm_const

        insns = list(self._cs.disasm(code, addr))
        if sum(i.size for i in insns) != len(code):
            raise ParameterError(f"cannot disassemble all {len(code)} bytes at {addr:#x}")
        base = dict.fromkeys(BANDS, 0)
        classes: Counter[str] = Counter()
        prev = carry  # (class, registers it wrote, size) of the previous instruction
        last_writes_pc = False
        literals = 0
        pc = arm_const.ARM_REG_PC
        for insn in insns:
            name = insn.insn_name()
            cls = _classify(name)
            classes[cls] += 1
            _reads, writes = insn.regs_access()
            writes = set(writes)
            mem = [o.mem for o in insn.operands if o.type == arm_const.ARM_OP_MEM]
            addr_regs = {r for m in mem for r in (m.base, m.index) if r}
            nregs = sum(1 for o in insn.operands if o.type == arm_const.ARM_OP_REG)
            writes_pc = pc in writes or cls in ("branch", "call", "table")
            c = {"low": 1, "central": 1, "high": 1}
            if cls == "mul64acc":
                c["high"] = 2
            elif cls == "div":
                c = {"low": 2, "central": 12, "high": 12}
            elif cls == "load":
                literals += pc in addr_regs
                after_ldr = prev is not None and prev[0] == "load"
                dependent = after_ldr and bool(addr_regs & prev[1])
                c = {
                    "low": 1 if after_ldr else 2,
                    "central": 1 if after_ldr and not dependent else 2,
                    "high": 2 + (1 if pc in addr_regs else 0),
                }
            elif cls == "store":
                c["high"] = 2
            elif cls == "dual":
                c = dict.fromkeys(BANDS, 3)
            elif cls == "multiple":
                n = nregs - (0 if name in ("push", "pop") else 1)
                c = dict.fromkeys(BANDS, n + 1)
            elif cls == "table":
                c = {"low": 2, "central": 2, "high": 3}
            elif cls == "it":
                folded = prev is not None and prev[2] == 2 and prev[0] != "it"
                c = {"low": 0, "central": 0 if folded else 1, "high": 1}
            if (
                cls in ("load", "store", "dual")
                and prev is not None
                and prev[0] not in ("load", "store", "dual", "multiple")
                and addr_regs & prev[1]
            ):
                c["high"] += 1  # address-generation stall: no forwarding from the ALU
            for band in BANDS:
                base[band] += c[band]
            if insn.writeback:  # a written-back base register is ready for the next address
                writes -= {m.base for m in mem}
            prev = (cls, frozenset(writes), insn.size)
            last_writes_pc = writes_pc
        lo, hi = self.flash_range
        end = addr + len(code)
        lines = 0
        if lo <= addr < hi and code:
            lines = (end - 1) // FLASH_LINE_BYTES - addr // FLASH_LINE_BYTES + 1
        return BlockCost(len(insns), base, last_writes_pc, dict(classes), lines, literals, prev)

    def _costed(self, block_addrs: np.ndarray, block_sizes: np.ndarray, return_addr: int):
        """The trace's distinct (block, fell-through-from) pairs costed: (addresses, sizes,
        costs per pair, pair index per executed block, executions per pair, taken branch per
        executed block)."""
        a = np.asarray(block_addrs, dtype=np.int64)
        s = np.asarray(block_sizes, dtype=np.int64)
        if a.shape != s.shape or a.ndim != 1:
            raise ParameterError("block addresses and sizes must be 1-D arrays of equal length")
        keys, inverse = np.unique((a << 16) | s, return_inverse=True)
        alone = [self.block(int(k >> 16), int(k & 0xFFFF)) for k in keys]
        # A block entered by falling through (the emulator splits blocks at page boundaries)
        # is costed after the previous block's last instruction.
        fell = np.zeros(len(a), dtype=bool)
        fell[1:] = a[1:] == a[:-1] + s[:-1]
        prev = np.where(fell, np.roll(inverse, 1), -1)
        pairs, inverse = np.unique(inverse * (len(keys) + 1) + prev + 1, return_inverse=True)
        costs = []
        for pr in pairs.tolist():
            k, before = divmod(pr, len(keys) + 1)
            carry = alone[before - 1].last if before > 0 else None
            costs.append(self.block(int(keys[k] >> 16), int(keys[k] & 0xFFFF), carry))
        counts = np.bincount(inverse, minlength=len(pairs))
        nxt = np.append(a[1:], return_addr)
        pc_write = np.array([c.ends_in_pc_write for c in costs], dtype=bool)
        taken_at = (nxt != a + s) & pc_write[inverse]
        return a, s, costs, inverse, counts, taken_at

    def by_function(
        self,
        block_addrs: np.ndarray,
        block_sizes: np.ndarray,
        return_addr: int,
        functions: dict[str, tuple[int, int]],
        band: str = "central",
    ) -> dict[str, int]:
        """Cycles of a traced call per function in ``band`` (self cycles: each executed block
        and its taken-branch refill charged to the function whose [address, address + size)
        holds it; code the compiler inlined counts in its caller). ``functions``: name ->
        (address, size), e.g. the ELF symbols; blocks outside all of them go to "?". Without
        flash wait states the values sum to ``estimate``'s cycles in that band."""
        if band not in BANDS:
            raise ParameterError(f"band must be one of {BANDS}, got {band!r}")
        a, _s, costs, inverse, _counts, taken_at = self._costed(
            block_addrs, block_sizes, return_addr
        )
        spans = sorted((lo, lo + size, name) for name, (lo, size) in functions.items() if size > 0)
        starts = np.array([lo for lo, _hi, _n in spans], dtype=np.int64)
        base = np.array([c.base[band] for c in costs], dtype=np.int64)[inverse]
        per_block = base + taken_at * REFILL[band]
        out: Counter[str] = Counter()
        j = np.searchsorted(starts, a, side="right") - 1
        for addr, k, cyc in zip(a.tolist(), j.tolist(), per_block.tolist(), strict=True):
            inside = k >= 0 and addr < spans[k][1]
            out[spans[k][2] if inside else "?"] += int(cyc)
        return dict(out.most_common())

    def estimate(
        self,
        block_addrs: np.ndarray,
        block_sizes: np.ndarray,
        return_addr: int,
        flash_reads: np.ndarray | None = None,
    ) -> CycleEstimate:
        """Cycles of a call that executed these blocks in order and then went to return_addr.

        ``flash_reads`` (addresses of the const-table reads, in order) feeds the wait-state
        model; it is required when wait_states > 0.
        """
        _a, _s, costs, _inv, counts, taken_at = self._costed(block_addrs, block_sizes, return_addr)
        if self.wait_states and flash_reads is None:
            raise ParameterError("flash wait states need the trace's flash data reads")
        taken = int(np.count_nonzero(taken_at))
        ws = 0
        if self.wait_states:
            fetch_lines = int(np.dot(counts, [c.flash_lines for c in costs]))
            literals = int(np.dot(counts, [c.literal_loads for c in costs]))
            line = np.asarray(flash_reads, dtype=np.int64) // FLASH_LINE_BYTES
            table_lines = int(np.count_nonzero(np.diff(line, prepend=-1)))
            ws = self.wait_states * (fetch_lines + literals + table_lines)
        cycles = {
            band: int(np.dot(counts, [c.base[band] for c in costs])) + taken * REFILL[band] + ws
            for band in BANDS
        }
        classes: Counter[str] = Counter()
        for c, n in zip(costs, counts, strict=True):
            for k, v in c.classes.items():
                classes[k] += int(v * n)
        insns = int(np.dot(counts, [c.instructions for c in costs]))
        return CycleEstimate(insns, cycles, taken, ws, dict(classes))
