"""The Cortex-M4 cycle model on short hand-written sequences with counts from the TRM table."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pirlhfi.sim.errors import ParameterError
from pirlhfi.verify.cycles import BANDS, REFILL, CycleModel

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-as") is None, reason="arm-none-eabi binutils not installed"
)

HERE = Path(__file__).parent
BASE = 0x0800_0000


def assemble(text: str, tmp_path: Path) -> bytes:
    """Thumb-2 machine code of ``text`` (arm-none-eabi-as, Cortex-M4)."""
    src = tmp_path / "seq.s"
    src.write_text(".syntax unified\n.thumb\n.text\n" + text + "\n")
    obj, binf = tmp_path / "seq.o", tmp_path / "seq.bin"
    subprocess.run(
        ["arm-none-eabi-as", "-mcpu=cortex-m4", "-mthumb", str(src), "-o", str(obj)], check=True
    )
    subprocess.run(
        ["arm-none-eabi-objcopy", "-O", "binary", "-j", ".text", str(obj), str(binf)], check=True
    )
    return binf.read_bytes()


def cost(text: str, tmp_path: Path) -> dict[str, int]:
    code = assemble(text, tmp_path)
    model = CycleModel(lambda a, s: code[a - BASE : a - BASE + s])
    return model.sequence(code, BASE).base


@pytest.mark.parametrize(
    ("asm", "central"),
    [
        # TRM: "LDR R0,[R1]; LDR R1,[R2]: normally three cycles total" (the second is pipelined).
        ("ldr r0, [r1]\nldr r1, [r2]", 2 + 1),
        # The second load's address is the first one's result: no pipelining.
        ("ldr r0, [r1]\nldr r2, [r0]", 2 + 2),
        # TRM: "LDR R0,[R1,R2]; STR R0,[R3,#20]: normally three cycles total".
        ("ldr r0, [r1, r2]\nstr r0, [r3, #20]", 2 + 1),
        # Post-increment loads: the written-back base does not block pipelining.
        ("ldrh r4, [r0], #2\nldrh r5, [r0], #2\nldrh r6, [r0], #2", 2 + 1 + 1),
        # A load after a store is not pipelined.
        ("str r0, [r1]\nldr r2, [r3]", 1 + 2),
        ("push {r4, r5, r6, r7, lr}", 5 + 1),
        ("ldm r0!, {r1, r2, r3}", 3 + 1),
        ("ldrd r0, r1, [r2]", 3),
        ("smlad r0, r1, r2, r0\nsmlald r0, r1, r2, r3\nmla r0, r1, r2, r3\nmul r0, r1", 4),
        ("smlabb r0, r1, r2, r0\nsmulbb r3, r4, r5\nssat r0, #16, r0\nsxth r1, r1", 4),
        # IT folds onto a preceding 16-bit instruction, not onto a 32-bit one.
        ("adds r0, #1\nit eq\nmoveq r1, #0", 1 + 0 + 1),
        ("add.w r0, r0, #1\nit eq\nmoveq r1, #0", 1 + 1 + 1),
    ],
)
def test_sequence_central_matches_trm(asm: str, central: int, tmp_path: Path) -> None:
    band = cost(asm, tmp_path)
    assert band["central"] == central
    assert band["low"] <= band["central"] <= band["high"]


def test_division_band_spans_2_to_12(tmp_path: Path) -> None:
    band = cost("sdiv r0, r1, r2\nudiv r3, r4, r5", tmp_path)
    assert band == {"low": 4, "central": 24, "high": 24}


def test_high_band_adds_address_generation_stall(tmp_path: Path) -> None:
    band = cost("adds r1, #4\nldr r0, [r1]", tmp_path)  # address from the ALU result
    assert band["central"] == 1 + 2
    assert band["high"] == 1 + 2 + 1


@pytest.fixture(scope="module")
def kernels(tmp_path_factory: pytest.TempPathFactory):
    from pirlhfi.verify.pil import Pil, cross_build

    img = cross_build([HERE / "pil_c" / "cycles_kernels.S"], tmp_path_factory.mktemp("k"))
    return Pil(img.elf, watch_flash_data=True)


@pytest.mark.parametrize("k", [1, 2, 17])
def test_loop_taken_branches_and_refill(kernels, k: int) -> None:
    """subs+bne k times, then bx lr: k-1 taken bne, one not taken, one taken return."""
    r0, trace = kernels.call("loop_k", k, trace=True)
    assert r0 == 0
    est = CycleModel(kernels.read_code).estimate(
        trace.block_addrs, trace.block_sizes, trace.return_addr
    )
    assert est.instructions == 2 * k + 1
    assert est.taken_branches == (k - 1) + 1
    for band in BANDS:
        p = REFILL[band]
        assert est.cycles[band] == k * 1 + (k - 1) * (1 + p) + 1 + (1 + p)


def test_cycles_by_function_sum_to_the_estimate(kernels) -> None:
    """by_function charges every block to the symbol holding it: all of loop_k's cycles in
    loop_k, per band the estimate's total; a symbol table without it gives "?"."""
    _, trace = kernels.call("loop_k", 5, trace=True)
    model = CycleModel(kernels.read_code)
    est = model.estimate(trace.block_addrs, trace.block_sizes, trace.return_addr)
    syms = kernels.elf.symbols
    for band in BANDS:
        by = model.by_function(
            trace.block_addrs, trace.block_sizes, trace.return_addr, syms, band=band
        )
        assert by == {"loop_k": est.cycles[band]}
    other = {"split_loads": syms["split_loads"]}
    by = model.by_function(trace.block_addrs, trace.block_sizes, trace.return_addr, other)
    assert by == {"?": est.cycles["central"]}
    with pytest.raises(ParameterError):
        model.by_function(trace.block_addrs, trace.block_sizes, trace.return_addr, syms, "x")


def test_pairing_across_a_page_split(kernels) -> None:
    """ldr; ldr across a 1 KiB boundary (two emulator blocks): 2 + 1, then adds 1, bx lr 1+P."""
    p = kernels.put(np.array([5, 7], dtype=np.int32))
    r0, trace = kernels.call("split_loads", p, trace=True)
    assert r0 == 12
    assert len(trace.block_addrs) == 2  # the split happened
    est = CycleModel(kernels.read_code).estimate(
        trace.block_addrs, trace.block_sizes, trace.return_addr
    )
    assert est.cycles["central"] == 2 + 1 + 1 + (1 + REFILL["central"])


def test_flash_wait_states(kernels) -> None:
    """W per 16-byte fetch line of each executed block, per literal load, per new table line."""
    r0, trace = kernels.call("flash_reads", trace=True, flash_reads=True)
    assert r0 == 1 + 2 + 100
    assert len(trace.flash_reads) == 3  # three table words (the literal is in the code pages)
    w = 2
    zero = CycleModel(kernels.read_code).estimate(
        trace.block_addrs, trace.block_sizes, trace.return_addr
    )
    slow = CycleModel(kernels.read_code, wait_states=w).estimate(
        trace.block_addrs, trace.block_sizes, trace.return_addr, trace.flash_reads
    )
    fetch_lines = sum(
        (a + s - 1) // 16 - a // 16 + 1
        for a, s in zip(trace.block_addrs.tolist(), trace.block_sizes.tolist(), strict=True)
    )
    data_lines = 1 + 2  # the literal; table line 0 (two words), table line 1
    assert slow.wait_state_cycles == w * (fetch_lines + data_lines)
    for band in BANDS:
        assert slow.cycles[band] == zero.cycles[band] + slow.wait_state_cycles


def test_bad_wait_states_rejected() -> None:
    with pytest.raises(ParameterError, match="wait states"):
        CycleModel(lambda a, s: b"", wait_states=-1)
