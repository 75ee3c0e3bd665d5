"""Processor-in-the-loop in emulation: build C for Cortex-M4, run functions of it in Unicorn.

``cross_build`` compiles C (or assembly) sources with arm-none-eabi-gcc, links them with
firmware_c/port/startup_pil.c and firmware_c/port/cortex_m4.ld (flash 0x08000000, SRAM
0x20000000, no HAL) into an ELF and reports flash and RAM per object (arm-none-eabi-size).
``Pil`` loads that ELF into a Unicorn Cortex-M4 the way a flash programmer would, runs
``pil_init`` (copy .data, zero .bss) and then calls functions by symbol with AAPCS arguments in
r0-r3. Inputs are copied into an arena in SRAM above the static data; the stack grows down from
the top of SRAM; every call returns to ``pil_halt``, where the emulation stops. With
``trace=True`` a call also records the executed basic blocks (address, size) for the cycle model
in verify/cycles.py, and, on request, the addresses of data reads from flash.
"""

from __future__ import annotations

import hashlib
import shutil
import struct
import subprocess
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ModelFileError, ParameterError, PirlhfiError, ToolMissingError

FLASH_BASE = 0x0800_0000
FLASH_SIZE = 512 * 1024
SRAM_BASE = 0x2000_0000
SRAM_SIZE = 128 * 1024
STACK_BYTES = 8 * 1024  # reserved below the top of SRAM; the arena must stay below it
STACK_ARGS = 8  # arguments after r0-r3 that a call may pass on the stack

# Compiler flags common to every PIL build (the optimization level is passed separately).
BASE_CFLAGS = (
    "-std=c99",
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=soft",
    "-ffreestanding",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Wconversion",
    "-Werror",
)
# Named optimization variants compared by the latency bench.
OPT_VARIANTS: dict[str, tuple[str, ...]] = {
    "O2": ("-O2",),
    "O3": ("-O3",),
    "O3-unroll": ("-O3", "-funroll-loops"),
}
# Build variants: an OPT_VARIANTS name (the portable C) or dsp-<name> (the SMLAD kernel,
# firmware_c/src/fw_mlp_dsp.c with -DFW_MLP_DSP).
BUILD_VARIANTS = (*OPT_VARIANTS, *(f"dsp-{o}" for o in OPT_VARIANTS))


def variant_flags(variant: str) -> tuple[tuple[str, ...], bool]:
    """(compiler flags, DSP kernel on) of a build variant (BUILD_VARIANTS); ParameterError
    naming the choices."""
    if variant not in BUILD_VARIANTS:
        raise ParameterError(
            f"unknown build variant {variant!r}; choose from {list(BUILD_VARIANTS)}"
        )
    return OPT_VARIANTS[variant.removeprefix("dsp-")], variant.startswith("dsp-")


class PilError(PirlhfiError):
    """A cross build failed, or an emulated call faulted or did not return."""

    exit_code = 1


def port_dir() -> Path:
    """firmware_c/port: the linker script and the start-up file of the PIL image."""
    return Path(str(resources.files("pirlhfi.firmware_c") / "port"))


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ToolMissingError(
            f"{name} not found on PATH", hint="install the Arm GNU toolchain (gcc-arm-none-eabi)"
        )
    return path


def _run(cmd: list[str], what: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise PilError(f"{what} failed:\n{' '.join(cmd)}\n{proc.stderr.strip()}")
    return proc.stdout


@dataclass(frozen=True)
class Image:
    """A linked PIL image: the ELF file, its objects and their flash/RAM use in bytes."""

    elf: Path
    objects: tuple[Path, ...]
    sizes: dict[str, dict[str, int]]


def object_sizes(paths: list[Path] | tuple[Path, ...]) -> dict[str, dict[str, int]]:
    """Per file (object or ELF) from arm-none-eabi-size: text, data, bss, flash, ram in bytes.

    text includes .rodata (the const weight tables); flash = text + data (the .data image is
    stored in flash); ram = data + bss.
    """
    out = _run([_tool("arm-none-eabi-size"), "-B", *map(str, paths)], "arm-none-eabi-size")
    sizes: dict[str, dict[str, int]] = {}
    for line in out.splitlines()[1:]:
        text, data, bss, _dec, _hex, name = line.split(maxsplit=5)
        t, d, b = int(text), int(data), int(bss)
        sizes[Path(name).name] = {"text": t, "data": d, "bss": b, "flash": t + d, "ram": d + b}
    return sizes


def cross_build(
    sources: list[Path] | tuple[Path, ...],
    build_dir: Path,
    include_dirs: list[Path] | tuple[Path, ...] = (),
    opt: tuple[str, ...] = OPT_VARIANTS["O2"],
    defines: tuple[str, ...] = (),
) -> Image:
    """Compile ``sources`` (.c, .s, .S) for Cortex-M4 and link them into a PIL image.

    The result is cached in ``build_dir/<hash of sources, headers, flags, port files>/``, so a
    repeated build of the same inputs only re-reads the sizes. Compiler errors raise PilError
    with the compiler's message; a missing toolchain raises ToolMissingError.
    """
    gcc = _tool("arm-none-eabi-gcc")
    port = port_dir()
    all_sources = [Path(s) for s in sources] + [port / "startup_pil.c"]
    ld = port / "cortex_m4.ld"
    cflags = [*BASE_CFLAGS, *opt, *(f"-D{d}" for d in defines)]
    cflags += [f"-I{Path(d)}" for d in include_dirs]
    h = hashlib.sha256()
    h.update("\0".join(cflags).encode())
    for f in [*all_sources, ld, *sorted(p for d in include_dirs for p in Path(d).glob("*.h"))]:
        if not Path(f).is_file():
            raise ParameterError(f"PIL build input {f} does not exist")
        h.update(str(Path(f).name).encode() + b"\0" + Path(f).read_bytes())
    out_dir = Path(build_dir) / h.hexdigest()[:16]
    elf = out_dir / "pil.elf"
    names = [f"{i:02d}_{s.stem}.o" for i, s in enumerate(all_sources)]
    objects = tuple(out_dir / n for n in names)
    if not elf.is_file():
        Path(build_dir).mkdir(parents=True, exist_ok=True)
        # a private folder, renamed into place whole: concurrent identical builds (pytest -n)
        # never see each other's half-written objects; the first rename wins
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=build_dir))
        try:
            for src, name in zip(all_sources, names, strict=True):
                _run([gcc, *cflags, "-c", str(src), "-o", str(tmp / name)], f"compiling {src.name}")
            link = [
                gcc,
                *BASE_CFLAGS[1:4],
                "-nostdlib",
                "-T",
                str(ld),
                f"-Wl,-Map,{tmp / 'pil.map'}",
            ]
            _run(
                [*link, *(str(tmp / n) for n in names), "-lgcc", "-o", str(tmp / "pil.elf")], "link"
            )
            if out_dir.is_dir() and not elf.is_file():  # left by an interrupted older build
                shutil.rmtree(out_dir, ignore_errors=True)
            try:
                tmp.rename(out_dir)
            except OSError:  # a concurrent identical build renamed its folder first
                if not elf.is_file():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    sizes = object_sizes([*objects, elf])
    return Image(elf=elf, objects=objects, sizes=sizes)


@dataclass(frozen=True)
class Elf:
    """The parts of an ELF32 ARM executable the harness needs."""

    segments: tuple[tuple[int, bytes, int], ...]  # (load address, file bytes, memory size)
    symbols: dict[str, tuple[int, int]]  # name -> (address, size); functions without Thumb bit


def read_elf(path: Path) -> Elf:
    """Parse the load segments (at their physical = load address) and the symbol table."""
    try:
        raw = Path(path).read_bytes()
    except OSError as e:
        raise ModelFileError(f"cannot read ELF {path}: {e}") from e
    if raw[:4] != b"\x7fELF" or raw[4] != 1 or raw[5] != 1:
        raise ModelFileError(f"{path} is not a little-endian ELF32 file")
    (_, _, machine, _, _, phoff, shoff, _, _, phentsize, phnum, shentsize, shnum, _) = (
        struct.unpack_from("<16sHHIIIIIHHHHHH", raw, 0)
    )
    if machine != 40:  # EM_ARM
        raise ModelFileError(f"{path} is not an ARM ELF (e_machine {machine})")
    segments = []
    for i in range(phnum):
        p_type, off, _vaddr, paddr, filesz, memsz, _, _ = struct.unpack_from(
            "<8I", raw, phoff + i * phentsize
        )
        if p_type == 1 and memsz > 0:  # PT_LOAD
            segments.append((paddr, raw[off : off + filesz], memsz))
    sections = [struct.unpack_from("<10I", raw, shoff + i * shentsize) for i in range(shnum)]
    symbols: dict[str, tuple[int, int]] = {}
    for sh in sections:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        strtab = sections[sh[6]]
        strings = raw[strtab[4] : strtab[4] + strtab[5]]
        for j in range(sh[5] // 16):
            name_off, value, size, info, _, shndx = struct.unpack_from(
                "<IIIBBH", raw, sh[4] + 16 * j
            )
            if shndx == 0 or (info & 0xF) not in (0, 1, 2):  # defined NOTYPE, OBJECT, FUNC
                continue
            name = strings[name_off : strings.index(b"\0", name_off)].decode()
            if name and not name.startswith("$"):
                symbols[name] = (value & ~1 if info & 0xF == 2 else value, size)
    return Elf(segments=tuple(segments), symbols=symbols)


@dataclass
class Trace:
    """What one traced call executed: basic blocks in order, and data reads from flash."""

    block_addrs: np.ndarray  # uint32, start address of each executed block
    block_sizes: np.ndarray  # uint32, its size in bytes
    return_addr: int  # where the last block went (pil_halt)
    flash_reads: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))


class Pil:
    """A Cortex-M4 in Unicorn with one PIL image loaded; call its functions by name.

    ``watch_flash_data=True`` maps the image's .rodata pages (cortex_m4.ld puts them on their
    own 1 KiB pages) as MMIO served from a copy, so a traced call can record every data read
    from the const tables, for the wait-state model. Unicorn's memory-read hooks are not used
    for that: with one installed, Unicorn 2.1 mis-executes instructions after a hooked load
    inside an IT block (seen as a skipped load and a fault). Literal-pool loads stay in the
    code pages; verify/cycles.py counts them from the disassembly.
    """

    def __init__(self, elf_path: Path, watch_flash_data: bool = False) -> None:
        from unicorn import UC_ARCH_ARM, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn.arm_const import UC_CPU_ARM_CORTEX_M4

        self.elf = read_elf(elf_path)
        for name in (
            "pil_init",
            "pil_halt",
            "_estack",
            "_end_of_static_ram",
            "_srodata",
            "_erodata",
        ):
            if name not in self.elf.symbols:
                raise ModelFileError(f"{elf_path} lacks the PIL symbol {name}")
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M4)
        self.uc.mem_map(FLASH_BASE, FLASH_SIZE)
        self.uc.mem_map(SRAM_BASE, SRAM_SIZE)
        for addr, data, _memsz in self.elf.segments:
            if not FLASH_BASE <= addr < FLASH_BASE + FLASH_SIZE - len(data):
                raise ModelFileError(f"load segment at {addr:#x} lies outside flash")
            self.uc.mem_write(addr, data)
        self._flash_reads: list[int] | None = None
        self._bad_write: int | None = None
        self.watch_flash_data = watch_flash_data
        if watch_flash_data:
            self._watch_rodata()
        self.halt = self.elf.symbols["pil_halt"][0]
        self.stack_top = self.elf.symbols["_estack"][0]
        self.arena_base = (self.elf.symbols["_end_of_static_ram"][0] + 7) & ~7
        self.arena_end = self.stack_top - STACK_BYTES
        if self.arena_base >= self.arena_end:
            raise PilError("static RAM leaves no room for the call arena and the stack")
        self._arena_next = self.arena_base
        self.call("pil_init")

    def _watch_rodata(self) -> None:
        lo, hi = self.elf.symbols["_srodata"][0], self.elf.symbols["_erodata"][0]
        if hi <= lo:
            return
        data = bytes(self.uc.mem_read(lo, hi - lo))
        self.uc.mem_unmap(lo, hi - lo)

        def read(_uc: object, offset: int, size: int, _d: object) -> int:
            if self._flash_reads is not None:
                self._flash_reads.append(lo + offset)
            return int.from_bytes(data[offset : offset + size], "little")

        def write(uc: object, offset: int, _size: int, _value: int, _d: object) -> None:
            self._bad_write = lo + offset
            uc.emu_stop()

        self.uc.mmio_map(lo, hi - lo, read, None, write, None)

    def symbol(self, name: str) -> int:
        """Address of a symbol (of a function: without the Thumb bit)."""
        try:
            return self.elf.symbols[name][0]
        except KeyError:
            raise PilError(f"symbol {name!r} is not in the PIL image") from None

    def alloc(self, nbytes: int) -> int:
        """Reserve ``nbytes`` (8-byte aligned) in the SRAM arena; returns the address."""
        addr = self._arena_next
        end = addr + ((int(nbytes) + 7) & ~7)
        if end > self.arena_end:
            raise PilError(f"PIL arena full: {nbytes} B requested, {self.arena_end - addr} B left")
        self._arena_next = end
        return addr

    def put(self, array: np.ndarray) -> int:
        """Copy a numpy array into a fresh arena block; returns its address."""
        data = np.ascontiguousarray(array).tobytes()
        addr = self.alloc(len(data))
        self.uc.mem_write(addr, data)
        return addr

    def write(self, addr: int, array: np.ndarray) -> None:
        """Overwrite memory at ``addr`` with the bytes of ``array``."""
        self.uc.mem_write(addr, np.ascontiguousarray(array).tobytes())

    def read(self, addr: int, dtype: np.dtype | type, count: int) -> np.ndarray:
        """``count`` values of ``dtype`` read from emulated memory at ``addr``."""
        dt = np.dtype(dtype)
        return np.frombuffer(bytes(self.uc.mem_read(addr, dt.itemsize * count)), dtype=dt).copy()

    def read_code(self, addr: int, size: int) -> bytes:
        """Instruction bytes at ``addr`` (for the cycle model's disassembler)."""
        return bytes(self.uc.mem_read(addr, size))

    def call(
        self, name: str, *args: int, trace: bool = False, flash_reads: bool = False
    ) -> tuple[int, Trace | None]:
        """Call function ``name`` with int arguments per AAPCS; returns r0.

        Arguments are 32-bit values or arena addresses: the first four in r0-r3, the rest on
        the stack (at most STACK_ARGS); r0 comes back as an unsigned 32-bit int. With ``trace``
        the executed blocks are recorded (``flash_reads`` adds the reads from the const tables,
        on a ``watch_flash_data`` instance), otherwise the Trace is None.
        """
        from unicorn import UC_HOOK_BLOCK, UcError
        from unicorn.arm_const import (
            UC_ARM_REG_LR,
            UC_ARM_REG_PC,
            UC_ARM_REG_R0,
            UC_ARM_REG_R1,
            UC_ARM_REG_R2,
            UC_ARM_REG_R3,
            UC_ARM_REG_SP,
        )

        if len(args) > 4 + STACK_ARGS:
            raise ParameterError(
                f"PIL calls take at most {4 + STACK_ARGS} arguments, got {len(args)} for {name}"
            )
        entry = self.symbol(name)
        uc = self.uc
        for reg, value in zip(
            (UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2, UC_ARM_REG_R3), args, strict=False
        ):
            uc.reg_write(reg, int(value) & 0xFFFF_FFFF)
        stacked = [int(v) & 0xFFFF_FFFF for v in args[4:]]
        sp = (self.stack_top - 4 * len(stacked)) & ~7  # 8-byte aligned at the call
        if stacked:
            uc.mem_write(sp, struct.pack(f"<{len(stacked)}I", *stacked))
        uc.reg_write(UC_ARM_REG_SP, sp)
        uc.reg_write(UC_ARM_REG_LR, self.halt | 1)
        if flash_reads and not (trace and self.watch_flash_data):
            raise ParameterError("flash_reads needs trace=True and Pil(watch_flash_data=True)")
        hooks = []
        addrs: list[int] = []
        sizes: list[int] = []
        reads: list[int] = []
        self._flash_reads = reads if flash_reads else None
        if trace:

            def on_block(_uc: object, address: int, size: int, _data: object) -> None:
                addrs.append(address)
                sizes.append(size)

            hooks.append(uc.hook_add(UC_HOOK_BLOCK, on_block))
            uc.ctl_flush_tb()  # code translated without the hook would not call it
        try:
            uc.emu_start(entry | 1, self.halt)
        except UcError as e:
            pc = uc.reg_read(UC_ARM_REG_PC)
            raise PilError(f"emulated call {name} faulted at pc={pc:#010x}: {e}") from e
        finally:
            self._flash_reads = None
            for hk in hooks:
                uc.hook_del(hk)
            if hooks:
                uc.ctl_flush_tb()
        if self._bad_write is not None:
            addr, self._bad_write = self._bad_write, None
            raise PilError(f"emulated call {name} wrote to const flash data at {addr:#x}")
        pc = uc.reg_read(UC_ARM_REG_PC)
        if pc != self.halt:
            raise PilError(f"emulated call {name} stopped at pc={pc:#010x}, not at pil_halt")
        result = int(uc.reg_read(UC_ARM_REG_R0))
        if not trace:
            return result, None
        a = np.asarray(addrs, dtype=np.uint32)
        s = np.asarray(sizes, dtype=np.uint32)
        keep = a != self.halt  # the stop block itself is not executed
        return result, Trace(
            a[keep], s[keep], self.halt, flash_reads=np.asarray(reads, dtype=np.uint32)
        )
