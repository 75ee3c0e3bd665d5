"""The firmware on a 16-bit-int target: built by avr-gcc, run on an emulated AVR (simavr).

A C2000 DSP has 16-bit int (and char); an AVR has 16-bit int too and is the 16-bit-int
target with a free compiler and emulator. Fixed-point C written for a 32-bit int can be
wrong there without a warning (an int16 x int16 product computed in 16 bits), so compiling
is not enough: the code runs, and its results are compared with the host C and the golden
model bit for bit.

- ``check_sources``: each source compiled alone with ``avr-gcc -mmcu=atmega1284 -std=c99
  -Wall -Wextra -Wpedantic -Wconversion -Werror``; the compiler's messages per source.
- ``lockstep_ctrl``: fw_ctrl_step on the AVR over ``CtrlRun`` windows of recorded inputs
  (firmware_c/tools/avr_driver.c prints the state and the output after every tick), beside the
  host C (cffi, verify/c_controller.py) and the golden model on the same inputs, each
  starting from the same state; every state field and output compared after every tick.
- ``lockstep_actor``: fw_mlp_step on the AVR over ``mlp_inputs`` (the driver generates the
  same inputs), beside the host C and the golden mlp.step_batch.

The AVR lays structs out without padding (every alignment 1) and little-endian: its bytes of
a struct are those of ``packed`` (the golden dtype without padding), which the driver's first
line confirms with the sizes it was compiled with.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ParameterError, PirlhfiError, ToolMissingError
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.verify import cbuild, cfg_codegen
from pirlhfi.verify.c_controller import ExportedActor, actor_pointer, build_ctrl, mlp_model_from_c
from pirlhfi.verify.firmware import ctrl_sources, firmware_dir
from pirlhfi.verify.lockstep import Mismatch, first_difference
from pirlhfi.verify.pil_actor import ActorSources

__all__ = [
    "AVR_CC",
    "AVR_FLAGS",
    "MCU",
    "SIMAVR",
    "AvrError",
    "CtrlRun",
    "check_sources",
    "have_tools",
    "lockstep_actor",
    "lockstep_ctrl",
    "mlp_inputs",
    "packed",
    "require_tools",
    "run_image",
    "scenario_runs",
]

AVR_CC = "avr-gcc"
SIMAVR = "simavr"
MCU = "atmega1284"  # 16 KiB RAM, 128 KiB flash: the controller state, cfg and tables fit
AVR_FLAGS = (f"-mmcu={MCU}", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion")
AVR_FLAGS += ("-Werror", "-O2")
LDFLAGS = ("-Wl,--section-start=.mmcu=0x910000",)  # simavr's metadata, not in the flash
INSTALL_HINT = "apt-get install gcc-avr avr-libc simavr (.ci/install does)"
TIMEOUT_S = 600.0  # a run that does not end by then is an emulator hang (the driver's bug)


class AvrError(PirlhfiError):
    """The AVR build failed, or the emulated run did not end or printed something unexpected."""

    exit_code = 1


def have_tools() -> bool:
    """True when avr-gcc and simavr are on PATH."""
    return shutil.which(AVR_CC) is not None and shutil.which(SIMAVR) is not None


def require_tools() -> None:
    """ToolMissingError (with the install hint) unless avr-gcc and simavr are installed."""
    missing = [t for t in (AVR_CC, SIMAVR) if shutil.which(t) is None]
    if missing:
        raise ToolMissingError(f"{', '.join(missing)} not installed", hint=INSTALL_HINT)


def check_sources(
    sources: Sequence[Path], include_dirs: Sequence[Path], defines: Sequence[str] = ()
) -> dict[str, str]:
    """Compile every source alone (``-c``, AVR_FLAGS, no output kept): {file name: the
    compiler's messages}, "" for a source that compiles without one."""
    require_tools()
    res = {}
    inc = [f"-I{d}" for d in include_dirs]
    for src in sources:
        cmd = [AVR_CC, *AVR_FLAGS, *inc, *(f"-D{d}" for d in defines), "-c", str(src)]
        r = subprocess.run([*cmd, "-o", "/dev/null"], capture_output=True, text=True, check=False)
        res[Path(src).name] = (r.stdout + r.stderr).strip() if r.returncode or r.stderr else ""
    return res


def packed(dtype: np.dtype) -> np.dtype:
    """The dtype with the same fields (nested, arrays included) and no padding: the layout of
    a compiler whose alignments are all 1 (avr-gcc)."""
    if dtype.names is None:
        return dtype
    fields = []
    for name in dtype.names:
        sub = dtype.fields[name][0]
        fields.append((name, packed(sub.base), sub.shape) if sub.shape else (name, packed(sub)))
    return np.dtype(fields, align=False)


def _to_packed(a: np.ndarray) -> np.ndarray:
    """Records of an aligned structured dtype as the same values in ``packed`` layout."""
    return np.ascontiguousarray(a).astype(packed(a.dtype))  # structured astype: field by field


@dataclass(frozen=True)
class CtrlRun:
    """One window of controller ticks: the cfg (one ctrl_cfg_t record), the inputs
    (ctrl_in_t array), the state to start from (a ctrl_state_t record; None: the one
    fw_ctrl_init makes) and whether the actor runs in it (policy actor: the cfg must have
    it)."""

    name: str
    cfg: np.ndarray
    ins: np.ndarray
    start: np.ndarray | None = None
    actor: bool = False


def _int_lit(v: int) -> str:
    return "INT32_MIN" if v == -(1 << 31) else str(v)


def _bytes_init(b: bytes) -> str:
    return "{" + ", ".join(str(x) for x in b) + "}"


def _ctrl_data(runs: Sequence[CtrlRun]) -> str:
    """avr_data.h of the controller mode: the runs' cfgs, start states and inputs in flash."""
    n_state = packed(ctrl.ctrl_state_t).itemsize
    cfgs = ",\n".join(cfg_codegen.initializer(np.atleast_1d(r.cfg)[0]) for r in runs)
    starts = []
    for r in runs:
        raw = bytes(n_state) if r.start is None else _to_packed(np.atleast_1d(r.start)).tobytes()
        starts.append(_bytes_init(raw))
    ins = [
        f"{{{{{', '.join(_int_lit(int(v)) for v in rec['adc'])}}}, {_int_lit(int(rec['w_ref']))}, "
        f"{_int_lit(int(rec['vh_cmd']))}, {_int_lit(int(rec['adc_vdc']))}}}"
        for r in runs
        for rec in r.ins
    ]
    lines = [
        "/* avr_data.h: GENERATED by pirlhfi.verify.avr; the runs of avr_driver.c. */",
        "#include <avr/pgmspace.h>",
        "#define AVR_MODE_CTRL 1",
        f"#define AVR_N_RUNS {len(runs)}",
        f"typedef char avr_state_size_check[(sizeof(fw_ctrl_state_t) == {n_state}u) ? 1 : -1];",
        f"static const fw_ctrl_cfg_t avr_cfg[{len(runs)}] PROGMEM = {{\n{cfgs}}};",
        f"static const uint8_t avr_has_start[{len(runs)}] PROGMEM = "
        + _bytes_init(bytes(int(r.start is not None) for r in runs))
        + ";",
        f"static const uint8_t avr_use_actor[{len(runs)}] PROGMEM = "
        + _bytes_init(bytes(int(r.actor) for r in runs))
        + ";",
        f"static const uint16_t avr_n_ticks[{len(runs)}] PROGMEM = "
        + "{"
        + ", ".join(f"{len(r.ins)}u" for r in runs)
        + "};",
        f"static const uint8_t avr_start[{len(runs)}][{n_state}] PROGMEM = {{\n"
        + ",\n".join(starts)
        + "};",
        f"static const fw_ctrl_in_t avr_in[{max(len(ins), 1)}] PROGMEM = {{\n"
        + (",\n".join(ins) or "{{0, 0, 0}, 0, 0, 0}")
        + "};",
    ]
    return "\n".join(lines) + "\n"


def _build_image(
    sources: Sequence[Path],
    include_dirs: Sequence[Path],
    data_h: str,
    defines: Sequence[str],
    build_dir: Path,
) -> Path:
    """avr_driver.c + sources + the generated avr_data.h linked into one ELF, cached in
    build_dir under the sha256 of every input."""
    require_tools()
    driver = firmware_dir() / "tools" / "avr_driver.c"
    h = hashlib.sha256()
    for item in (*AVR_FLAGS, *defines, data_h):
        h.update(item.encode() + b"\0")
    files = [driver, *sources]
    for d in include_dirs:
        files += sorted(Path(d).glob("*.h"))
    for f in files:
        h.update(Path(f).name.encode() + b"\0" + Path(f).read_bytes() + b"\0")
    out = Path(build_dir) / f"avr-{h.hexdigest()[:20]}"
    elf = out / "image.elf"
    if elf.is_file():
        return elf
    out.mkdir(parents=True, exist_ok=True)
    (out / "avr_data.h").write_text(data_h, encoding="utf-8")
    inc = [f"-I{out}", *(f"-I{d}" for d in include_dirs)]
    tmp = out / "image.elf.tmp"
    cmd = [AVR_CC, *AVR_FLAGS, *inc, *(f"-D{d}" for d in defines), str(driver)]
    cmd += [*map(str, sources), *LDFLAGS, "-o", str(tmp)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise AvrError(f"avr-gcc failed:\n{r.stderr.strip()}")
    tmp.replace(elf)
    return elf


class _Emulation:
    """simavr running an avr_driver image in the background (its output to a file, so the
    host side can compute meanwhile); ``lines()`` waits for it."""

    def __init__(self, elf: Path, timeout_s: float = TIMEOUT_S) -> None:
        require_tools()
        self.elf, self.timeout_s = elf, timeout_s
        self._out = tempfile.TemporaryFile()
        self.t0 = time.perf_counter()
        self._proc = subprocess.Popen(
            [SIMAVR, str(elf)], stdout=self._out, stderr=subprocess.STDOUT
        )

    def lines(self) -> tuple[list[str], float]:
        """(the console lines, without simavr's "O:" prefix; the wall-clock seconds the run
        took, from its start)."""
        try:
            self._proc.wait(timeout=max(1.0, self.timeout_s - (time.perf_counter() - self.t0)))
        except subprocess.TimeoutExpired as e:
            self._proc.kill()
            self._proc.wait()
            raise AvrError(
                f"simavr did not stop within {self.timeout_s:g} s running {self.elf}"
            ) from e
        seconds = time.perf_counter() - self.t0
        self._out.seek(0)
        text = self._out.read().decode("utf-8", "replace")
        self._out.close()
        lines = [ln[2:] for ln in text.splitlines() if ln.startswith("O:")]
        if not lines or lines[-1] != "E":
            tail = text.strip().splitlines()[-5:]
            raise AvrError(f"the AVR run of {self.elf} did not end with its E line: {tail}")
        return lines, seconds


def run_image(elf: Path, timeout_s: float = TIMEOUT_S) -> tuple[list[str], float]:
    """Run an avr_driver image in simavr until it stops: (the console lines it printed, without
    simavr's "O:" prefix; the wall-clock seconds the emulation took)."""
    return _Emulation(elf, timeout_s).lines()


def _check_sizes(line: str) -> None:
    """The driver's Z line against the packed dtypes (the layout assumption of this module)."""
    want = [packed(d).itemsize for d in (ctrl.ctrl_state_t, ctrl.ctrl_cfg_t)]
    want += [packed(d).itemsize for d in (ctrl.ctrl_in_t, ctrl.ctrl_out_t)]
    got = [int(line[1 + 4 * k : 5 + 4 * k], 16) for k in range(4)]
    if line[0] != "Z" or got != want:
        raise AvrError(f"AVR struct sizes {got} (state, cfg, in, out) != packed dtypes {want}")


def _first(a: np.ndarray, b: np.ndarray, root: str, tick: int) -> Mismatch | None:
    """The first differing field of two records of one dtype as a Mismatch, or None."""
    d = first_difference(a, b, root)
    return None if d is None else Mismatch(tick, *d)


def lockstep_ctrl(
    runs: Sequence[CtrlRun],
    build_dir: Path,
    actor: ExportedActor | None = None,
    root: Path | None = None,
) -> dict:
    """Every run on the AVR, on the host C and on the golden model, compared after init and
    after every tick (every state field, the duties). actor: the export whose model runs in
    the runs with ``actor`` set (built into all three); root: the firmware folder to build
    (default firmware_c; e.g. a bundle or a patched copy). Returns {"runs": {name: {"ticks",
    "actor", "golden_modes" (the modes the golden state went through), "golden_lock_events"
    (lock losses it detected), "mismatches_avr_vs_golden", "mismatches_host_vs_golden",
    "first_mismatch", "first_mismatch_host" (str or None)}},
    "ticks", "mismatches_avr_vs_golden", "mismatches_host_vs_golden", "avr_seconds"}; a tick
    counts once however many fields differ, init counts as a tick."""
    if any(r.actor for r in runs) and actor is None:
        raise ParameterError("a run uses the actor but no actor export was given")
    fw = root or firmware_dir()
    sources = list(ctrl_sources(root))
    include_dirs = [fw / "include"]
    defines: list[str] = []
    if actor is not None:
        sources.append(actor.folder / f"{actor.prefix}_weights.c")
        include_dirs.append(actor.folder)
        defines.append(f"AVR_ACTOR={actor.prefix}_model")
    elf = _build_image(sources, include_dirs, _ctrl_data(runs), defines, build_dir)
    emulation = _Emulation(elf)  # runs while the host C is built and stepped
    mod = build_ctrl(Path(build_dir) / "cffi", actor=actor, root=root)
    lines, seconds = emulation.lines()
    _check_sizes(lines[0])
    ffi, lib = mod.ffi, mod.lib
    ap = actor_pointer(mod, actor)
    model = mlp.EMPTY if actor is None else mlp_model_from_c(mod, ap)
    st_p = packed(ctrl.ctrl_state_t)
    out_p = packed(ctrl.ctrl_out_t)  # == ctrl_out_t (three uint16, no padding)
    pos = 1
    res: dict = {"runs": {}}
    for run in runs:
        cfg = np.ascontiguousarray(np.atleast_1d(run.cfg), dtype=ctrl.ctrl_cfg_t)[:1].copy()
        ins = np.ascontiguousarray(run.ins, dtype=ctrl.ctrl_in_t)
        m_run = model if run.actor else mlp.EMPTY
        ap_run = ap if run.actor else ffi.NULL
        sg = np.zeros(1, ctrl.ctrl_state_t)
        og = np.zeros(1, ctrl.ctrl_out_t)
        sh = np.zeros(1, ctrl.ctrl_state_t)
        oh = np.zeros(1, ctrl.ctrl_out_t)
        pc = ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
        ps = ffi.from_buffer("fw_ctrl_state_t *", sh, True)
        pout = ffi.from_buffer("fw_ctrl_out_t *", oh, True)
        pin = ffi.from_buffer("fw_ctrl_in_t *", ins)
        st_g = int(ctrl.init(sg[0], cfg[0], m_run))
        st_h = int(lib.fw_ctrl_init(ps, pc, ap_run))
        line = lines[pos]
        pos += 1
        if line[0] != "I":
            raise AvrError(f"run {run.name}: expected the AVR's init line, got {line[:20]!r}")
        raw = bytes.fromhex(line[1:])
        st_a = int(np.frombuffer(raw[:2], np.int16)[0])
        sa = np.frombuffer(raw[2:], st_p).copy()
        bad_a = bad_h = 0
        first = None
        if st_a != st_g:
            first = Mismatch(-1, "status", st_g, st_a)
        else:
            first = _first(_to_packed(sg)[0], sa[0], "state", -1)
        bad_a += first is not None
        m_h = None if st_h == st_g else Mismatch(-1, "status", st_g, st_h)
        m_h = m_h or _first(sg[0], sh[0], "state", -1)
        bad_h += m_h is not None
        if run.start is not None:
            start = np.atleast_1d(run.start).astype(ctrl.ctrl_state_t)
            sg[:] = start
            sh[:] = start
        events0 = int(sg[0]["lock"]["events"])
        modes = []
        for k in range(len(ins)):
            ctrl.step(sg[0], cfg[0], m_run, ins[k], og[0])
            modes.append(int(sg[0]["mode"]))
            lib.fw_ctrl_step(ps, pc, ap_run, pin + k, pout)
            line = lines[pos]
            pos += 1
            if line[0] != "T":
                raise AvrError(f"run {run.name} tick {k}: expected a T line, got {line[:20]!r}")
            raw = bytes.fromhex(line[1:])
            gold = _to_packed(sg).tobytes() + og.tobytes()
            if raw != gold:
                sa = np.frombuffer(raw[: st_p.itemsize], st_p)[0]
                oa = np.frombuffer(raw[st_p.itemsize :], out_p)[0]
                m_a = _first(_to_packed(sg)[0], sa, "state", k) or _first(og[0], oa, "out", k)
                bad_a += 1
                first = first or m_a or Mismatch(k, "bytes", 0, 0)
            if _to_packed(sh).tobytes() + oh.tobytes() != gold:
                m = _first(sg[0], sh[0], "state", k) or _first(og[0], oh[0], "out", k)
                bad_h += 1
                m_h = m_h or m or Mismatch(k, "bytes", 0, 0)
        res["runs"][run.name] = {
            "ticks": len(ins),
            "actor": run.actor,
            "golden_modes": sorted(set(modes)),
            "golden_lock_events": int(sg[0]["lock"]["events"]) - events0,
            "mismatches_avr_vs_golden": bad_a,
            "mismatches_host_vs_golden": bad_h,
            "first_mismatch": None if first is None else str(first),
            "first_mismatch_host": None if m_h is None else str(m_h),
        }
    if lines[pos] != "E":
        raise AvrError(f"the AVR printed more lines than the runs have ticks: {lines[pos][:20]!r}")
    per = res["runs"].values()
    res["ticks"] = sum(r["ticks"] for r in per)
    res["mismatches_avr_vs_golden"] = sum(r["mismatches_avr_vs_golden"] for r in per)
    res["mismatches_host_vs_golden"] = sum(r["mismatches_host_vs_golden"] for r in per)
    res["avr_seconds"] = round(seconds, 2)
    return res


def _xorshift32(x: int) -> int:
    x ^= (x << 13) & 0xFFFFFFFF
    x ^= x >> 17
    return x ^ ((x << 5) & 0xFFFFFFFF)


def mlp_inputs(n: int, in_lo: np.ndarray, in_hi: np.ndarray, seed: int) -> np.ndarray:
    """int16 [n, n_in]: the inputs avr_driver.c's actor mode makes (its header comment): the
    2^n_in corners of the int16 box, then xorshift32 draws, over the whole int16 range on
    even records (low 16 bits - 32768), inside [in_lo, in_hi] on odd ones (in_lo + the high 16
    bits times the box width, >> 16)."""
    n_in = len(in_lo)
    if not 0 < seed < 2**32:
        raise ParameterError(f"seed {seed}: xorshift32 needs 0 < seed < 2^32")
    out = np.zeros((n, n_in), dtype=np.int16)
    x = seed
    for k in range(n):
        for j in range(n_in):
            if k < 2**n_in:
                out[k, j] = 32767 if (k >> j) & 1 else -32768
                continue
            x = _xorshift32(x)
            if k % 2 == 0:
                out[k, j] = (x & 0xFFFF) - 32768
            else:
                lo, hi = int(in_lo[j]), int(in_hi[j])
                out[k, j] = lo + ((x >> 16) * (hi - lo + 1) >> 16)
    return out


def lockstep_actor(src: ActorSources, n: int, build_dir: Path, seed: int = 0x2545F491) -> dict:
    """The actor on the AVR over mlp_inputs(n, ...), beside the same C on the host (cffi) and
    the golden mlp.step_batch on the model read from the host build's tables. Returns
    {"inputs", "golden_distinct_outputs", "mismatches_avr_vs_golden", "mismatches_avr_vs_host",
    "mismatches_host_vs_golden" (inputs whose outputs differ), "first_mismatch" (index, golden,
    AVR) or None, "avr_seconds"}."""
    mod = cbuild.build(
        "avr_host_actor", src.sources, src.include_dirs, src.headers, build_dir=build_dir / "cffi"
    )
    ptr = mod.ffi.new("fw_mlp_model_t *", getattr(mod.lib, f"{src.prefix}_model"))
    model = mlp_model_from_c(mod, ptr)
    xs = mlp_inputs(n, model.in_lo, model.in_hi, seed)
    n_in, n_out = src.sizes[0], src.sizes[-1]
    data_h = (
        "/* avr_data.h: GENERATED by pirlhfi.verify.avr; the actor mode of avr_driver.c. */\n"
        f"#define AVR_MODE_MLP 1\n#define AVR_MLP_N {n}ul\n#define AVR_MLP_SEED {seed}ul\n"
        f"#define AVR_MLP_N_IN {n_in}\n#define AVR_MLP_N_OUT {n_out}\n"
        f"#define AVR_MLP_WIDEST {max(src.sizes)}u\n"
    )
    fw = firmware_dir()
    # the controller's fw_types / fw_formats headers for the driver; the actor's own first
    include_dirs = [*src.include_dirs, fw / "include"]
    elf = _build_image(
        src.sources, include_dirs, data_h, [f"AVR_ACTOR={src.prefix}_model"], build_dir
    )
    emulation = _Emulation(elf)  # runs while the golden model and the host C compute
    golden = mlp.step_batch(model, xs)
    host = np.zeros((n, n_out), dtype=np.int32)
    out = mod.ffi.new("int32_t[]", n_out)
    xin = mod.ffi.new("int16_t[]", n_in)
    scratch = mod.ffi.new("int16_t[]", 2 * (max(src.sizes) + 1))
    for k, x in enumerate(xs.tolist()):
        xin[0:n_in] = x
        mod.lib.fw_mlp_step(ptr, xin, scratch, out)
        host[k] = list(out)
    lines, seconds = emulation.lines()
    _check_sizes(lines[0])
    body = lines[1:-1]
    if len(body) != n or any(not ln.startswith("A") for ln in body):
        raise AvrError(f"the AVR printed {len(body)} lines for {n} actor inputs")
    avr = np.frombuffer(bytes.fromhex("".join(ln[1:] for ln in body)), "<i4").reshape(n, n_out)
    bad = np.flatnonzero(np.any(avr != golden, axis=1))
    first = None if not len(bad) else (int(bad[0]), golden[bad[0]].tolist(), avr[bad[0]].tolist())
    return {
        "inputs": n,
        "golden_distinct_outputs": len(np.unique(golden, axis=0)),
        "mismatches_avr_vs_golden": len(bad),
        "mismatches_avr_vs_host": int(np.sum(np.any(avr != host, axis=1))),
        "mismatches_host_vs_golden": int(np.sum(np.any(host != golden, axis=1))),
        "first_mismatch": first,
        "avr_seconds": round(seconds, 2),
    }


class _Upset:
    """A state array as the loop controller loop.upset_estimate turns (states, load_states)."""

    def __init__(self, state: np.ndarray) -> None:
        self.states = state

    def load_states(self, raw: np.ndarray) -> None:
        self.states.view(np.uint8)[:] = raw


def scenario_runs(pars, cp, n_ticks: int, actor_cp=None, seed: int = 0) -> list[CtrlRun]:
    """Windows of n_ticks of two recorded closed-loop runs of the range set (sim/scenarios.py,
    the golden controller tuned by cp on the plant pars, as pil_isr.scenario_inputs):
    ``startup`` from init (the start-up pulses, DETECT -> HFI), ``handover`` from the golden
    state just before the HFI/EMF blend begins (the load step at the handover band's middle),
    ``lockloss`` from the state at the provoked lock loss (the 180° estimate upset applied).
    With actor_cp (cp with policy actor: ExportedActor.ctrl), the first two again with its cfg
    and the actor running (``actor-startup``, ``actor-handover``)."""
    from pirlhfi.sim import loop, scenarios
    from pirlhfi.sim.ctrl_pars import build_cfg
    from pirlhfi.sim.scenario_run import upset_tick
    from pirlhfi.verify.lockstep import golden_run
    from pirlhfi.verify.pil_isr import scenario_inputs

    by_name = {s.name.split("_")[0]: s for s in scenarios.speed_range(pars, cp).scenarios}
    step, lost = by_name["loadstep"], by_name["lockloss"]
    # the blend starts well before the load step (at 0.31 s with the default tuning)
    cfg, ins = scenario_inputs(pars, cp, step, min(step.event_s, 0.5), seed)
    _, _, hist, _ = golden_run(cfg, ins)
    blend = np.flatnonzero(hist["mode"] == ctrl.BLEND)
    if not len(blend) or blend[0] < 1 or blend[0] + n_ticks > len(ins):
        raise ParameterError(f"the {step.name} run never blends HFI and EMF within its window")
    k0 = int(blend[0]) - n_ticks // 4
    runs = [
        CtrlRun("startup", cfg, ins[:n_ticks]),
        CtrlRun("handover", cfg, ins[k0 : k0 + n_ticks], hist[k0 - 1].copy()),
    ]
    angle = lost.upset[1]
    k_up = upset_tick(pars, lost)
    cfg_l, ins_l = scenario_inputs(pars, cp, lost, (k_up + n_ticks) * pars.timing.T_s, seed)
    _, _, hist_l, _ = golden_run(cfg_l, ins_l[:k_up])
    start = hist_l[k_up - 1 : k_up].copy()
    loop.upset_estimate(_Upset(start), np.ones(1, dtype=bool), angle)
    runs.append(CtrlRun("lockloss", cfg_l, ins_l[k_up : k_up + n_ticks], start[0].copy()))
    if actor_cp is not None:
        cfg_a = build_cfg(actor_cp, pars, 1)[:1]
        runs.append(CtrlRun("actor-startup", cfg_a, ins[:n_ticks], actor=True))
        runs.append(
            CtrlRun("actor-handover", cfg_a, ins[k0 : k0 + n_ticks], hist[k0 - 1].copy(), True)
        )
    return runs
