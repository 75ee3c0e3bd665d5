"""The C firmware as a loop controller: fw_ctrl_step built for the host through cffi.

``build_ctrl`` compiles fw_ctrl and all its blocks, the MLP runtime, an exported actor's
generated weights (optional) and the host timing wrappers (firmware_c/tools/sil_timing.c)
through verify/cbuild.py. The numpy structured arrays of sim/fw_ref/ctrl.py ARE the C
structs' bytes (tests/test_struct_mirror.py proves the layout), so the C reads and writes
them in place through ``ffi.from_buffer``.

``CController`` implements the loop's Controller interface (sim/loop.py) with the C: one
fw_sil_tick per motor and tick (fill the inputs, fw_ctrl_step timed with
clock_gettime(CLOCK_MONOTONIC), duties to [0, 1]). On the ticks that ran the 1 ms task the
actor is called once more, timed apart, on the observation the task formed (fw_mlp_step on a
scratch copy); its output must equal the one the tick stored.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from pirlhfi.sim.actor_contract import CONTRACT_KEY, ActorContract, read_contract
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.verify import cbuild
from pirlhfi.verify.firmware import ctrl_headers, ctrl_sources, firmware_dir

__all__ = [
    "CController",
    "ExportedActor",
    "actor_pointer",
    "build_ctrl",
    "default_build_dir",
    "load_export",
    "mlp_model_from_c",
]

CFLAGS = ("-std=c99", "-O2", "-Wall", "-Werror=incompatible-pointer-types")
# the C struct behind each record type of the golden controller
STRUCTS = {"fw_ctrl_cfg_t": ctrl.ctrl_cfg_t, "fw_ctrl_state_t": ctrl.ctrl_state_t}
STRUCTS |= {"fw_ctrl_in_t": ctrl.ctrl_in_t, "fw_ctrl_out_t": ctrl.ctrl_out_t}


def default_build_dir() -> Path:
    """Where C builds are cached when no folder is given: ~/.cache/pirlhfi/cffi."""
    return Path.home() / ".cache" / "pirlhfi" / "cffi"


@dataclass(frozen=True)
class ExportedActor:
    """An export folder (``pirlhfi export``): its generated weights and manifest.

    prefix: the C name prefix (``<prefix>_weights.{h,c}``, ``<prefix>_model``); out_lsb: V per
    output LSB (the controller's actor_out_lsb); contract: the actor contract of its manifest
    (sim/actor_contract.py: the command, V_h range, observation layout)."""

    folder: Path
    prefix: str
    out_lsb: float
    contract: ActorContract

    @property
    def n_in(self) -> int:
        """Observation entries the actor takes (5 or 6)."""
        return self.contract.n_obs

    def ctrl(self, base: CtrlPars) -> CtrlPars:
        """The controller tuning base with policy actor for this export (its contract's
        command settings, its output LSB)."""
        return self.contract.ctrl(base).with_changes(policy="actor", actor_out_lsb=self.out_lsb)


def load_export(folder: str | Path) -> ExportedActor:
    """Read an export folder and check it fits the firmware: one ``*_weights.c``, a manifest
    with the actor contract, and input LSBs equal to the controller's observation formats
    (formats.OBS_LSB), else ModelFileError naming the entry and the --in-lsb to export with."""
    folder = Path(folder)
    man_path = folder / "manifest.json"
    try:
        man = json.loads(man_path.read_text(encoding="utf-8"))
        in_lsb = [float(v) for v in man["input"]["lsb_SI"]]
        out_lsb = float(man["output"]["lsb_V"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ModelFileError(f"{man_path}: not a readable export manifest ({e})") from e
    weights = sorted(folder.glob("*_weights.c"))
    if len(weights) != 1 or not weights[0].with_suffix(".h").is_file():
        raise ModelFileError(f"{folder}: expected one <prefix>_weights.c/.h pair, got {weights}")
    n_in = len(in_lsb)
    if n_in not in (5, 6):
        raise ModelFileError(f"{folder}: the actor has {n_in} inputs; the firmware feeds 5 or 6")
    want = list(OBS_LSB[:n_in])
    if not np.allclose(in_lsb, want, rtol=1e-12, atol=0.0):
        raise ModelFileError(
            f"{folder}: input LSBs {in_lsb} are not the firmware's observation formats {want}",
            hint="export with --in-lsb " + ",".join(repr(v) for v in want),
        )
    contract = read_contract(man.get(CONTRACT_KEY), str(man_path))
    if contract.n_obs != n_in:
        raise ModelFileError(f"{man_path}: contract n_obs {contract.n_obs} != {n_in} inputs")
    return ExportedActor(folder, weights[0].name[: -len("_weights.c")], out_lsb, contract)


def build_ctrl(
    build_dir: str | Path | None = None,
    defines: tuple[str, ...] = (),
    actor: ExportedActor | None = None,
    root: Path | None = None,
    cfg_c: Path | None = None,
) -> ModuleType:
    """Compile the controller + timing wrappers (+ the actor's weights); returns the cffi
    module (``.ffi``, ``.lib``). defines: extra ``NAME=VALUE`` preprocessor definitions (e.g.
    ``FW_PERTURB_K_ADV=1``, the deliberately wrong build of the lock-step test). root: the
    firmware folder whose include/ and src/ are built (default firmware_c; a bundle of
    verify/bundle.py). cfg_c: a generated ``ctrl_cfg.c`` to compile in, declared by the
    ``ctrl_cfg.h`` beside it (then ``lib.ctrl_cfg`` is its const cfg). Cached by a hash of
    every input."""
    fw = firmware_dir()
    sources = [*ctrl_sources(root), fw / "tools" / "sil_timing.c"]
    headers = [*ctrl_headers(root), fw / "tools" / "sil_timing.h"]
    includes = [(root or fw) / "include", fw / "tools"]
    name = "fw_ctrl_sil"
    if actor is not None:
        sources.append(actor.folder / f"{actor.prefix}_weights.c")
        headers.append(actor.folder / f"{actor.prefix}_weights.h")
        name += "_actor"
    if cfg_c is not None:
        sources.append(cfg_c)
        headers.append(cfg_c.with_suffix(".h"))
        name += "_cfg"
    if defines:
        name += "_def"
    return cbuild.build(
        name,
        sources,
        includes,
        headers,
        cflags=CFLAGS + tuple(f"-D{d}" for d in defines),
        build_dir=build_dir or default_build_dir(),
    )


def actor_pointer(mod: ModuleType, actor: ExportedActor | None):
    """A ``fw_mlp_model_t *`` to the built actor (cffi cannot take the address of a const
    global: a copy of the model struct, pointing at the same const tables), or NULL."""
    if actor is None:
        return mod.ffi.NULL
    return mod.ffi.new("fw_mlp_model_t *", getattr(mod.lib, f"{actor.prefix}_model"))


def mlp_model_from_c(mod: ModuleType, ptr) -> mlp.MlpModel:
    """The golden mlp.MlpModel of a compiled fw_mlp_model_t, read from the C's own tables (so
    both sides run the very same integers; the weights back to row-major from the C's
    block-interleaved layout)."""
    ffi = mod.ffi
    m = ptr[0]
    sizes = [m.n_in] + [m.layers[k].n_out for k in range(m.n_layers)]
    ws, bs, sh, strides, w_off, b_off, acc64 = [], [], [], [], [], [], []
    nw = nb = 0
    for k in range(m.n_layers):
        L = m.layers[k]
        w = np.array(ffi.unpack(L.w, L.n_out * L.stride), dtype=np.int16)
        ws.append(mlp.deinterleave_rows(w, L.n_out, L.stride))
        bs.append(np.array(ffi.unpack(L.b, L.n_out), dtype=np.int32))
        sh.append(np.array(ffi.unpack(L.shift, L.n_out), dtype=np.int32))
        strides.append(L.stride)
        w_off.append(nw)
        b_off.append(nb)
        acc64.append(L.acc64)
        nw += L.n_out * L.stride
        nb += L.n_out
    return mlp.MlpModel(
        sizes=np.array(sizes, dtype=np.int32),
        stride=np.array(strides, dtype=np.int32),
        w=np.concatenate(ws),
        w_off=np.array(w_off, dtype=np.int32),
        b=np.concatenate(bs),
        shift=np.concatenate(sh),
        b_off=np.array(b_off, dtype=np.int32),
        acc64=np.array(acc64, dtype=np.uint8),
        in_lo=np.array(ffi.unpack(m.in_lo, m.n_in), dtype=np.int16),
        in_hi=np.array(ffi.unpack(m.in_hi, m.n_in), dtype=np.int16),
        tanh_table=np.array(ffi.unpack(m.tanh_table, m.tanh_len), dtype=np.int16),
        tanh_frac_bits=int(m.tanh_frac_bits),
        out_mul=int(m.out_mul),
        out_shift=int(m.out_shift),
        out_max=int(m.out_max),
    )


class CController:
    """The C controller of len(cfgs) motors (sim/loop.py's Controller interface).

    ``CController(mod, cfgs, actor)``: mod from build_ctrl (built with the same actor, if
    any). ``model`` is the golden mlp.MlpModel of that actor (read from the C tables; None
    without an actor), for a golden twin. After ticks: ``tick_ns`` / ``slow_ns`` / ``actor_ns``
    (C-timed host durations of every fw_ctrl_step, of those that ran the 1 ms task, of the
    extra actor calls) and ``actor_mismatch`` (tick, stored output, timed call's output) of the
    first extra actor call whose output differs from the one the tick stored, or None.
    """

    def __init__(
        self, mod: ModuleType, cfgs: np.ndarray, actor: ExportedActor | None = None
    ) -> None:
        self.mod = mod
        self.cfgs = cfgs
        self.n = int(cfgs.shape[0])
        self.states = np.zeros(self.n, dtype=ctrl.ctrl_state_t)
        self.ins = np.zeros(self.n, dtype=ctrl.ctrl_in_t)
        self.outs = np.zeros(self.n, dtype=ctrl.ctrl_out_t)
        ffi = mod.ffi
        self._ap = actor_pointer(mod, actor)
        self.model = None if actor is None else mlp_model_from_c(mod, self._ap)
        ps = ffi.from_buffer("fw_ctrl_state_t *", self.states, True)
        pc = ffi.from_buffer("fw_ctrl_cfg_t *", self.cfgs)
        pin = ffi.from_buffer("fw_ctrl_in_t *", self.ins, True)
        pout = ffi.from_buffer("fw_ctrl_out_t *", self.outs, True)
        self._ptrs = [(ps + k, pc + k, pin + k, pout + k) for k in range(self.n)]
        self._slow_count = self.states["slow_count"]  # a view: 0 = this tick runs the slow task
        self._scratch = np.zeros(2 * ctrl.MLP_MAX_WIDTH, dtype=np.int16)
        self._y = np.zeros(1, dtype=np.int32)
        self._pscr = ffi.from_buffer("int16_t *", self._scratch, True)
        self._py = ffi.from_buffer("int32_t *", self._y, True)
        self._bufs: tuple = (None, None, None, None)  # adc, duty and their cffi pointers
        self._clear_timing()

    def _clear_timing(self) -> None:
        self._ns: list[int] = []  # every fw_ctrl_step's duration, motor-major per tick
        self._slow_before: list[list[int]] = []  # slow_count of every motor before each tick
        self._actor_ns: list[int] = []
        self.actor_mismatch: tuple[int, int, int] | None = None
        self._k = 0

    def _point(self, adc: np.ndarray, duty: np.ndarray) -> None:
        """Make the cffi pointers into the loop's ADC and duty buffers (once per buffer)."""
        for a, dtype in ((adc, np.int32), (duty, np.float64)):
            if a.dtype != dtype or not a.flags.c_contiguous or a.shape != (self.n, 3):
                raise ValueError(f"c_controller: need a C-contiguous {dtype.__name__} (n, 3) array")
        ffi = self.mod.ffi
        self._bufs = (
            adc,
            duty,
            ffi.from_buffer("int32_t *", adc),
            ffi.from_buffer("double *", duty, True),
        )

    def init(self, mask: np.ndarray) -> np.ndarray:
        """fw_ctrl_init on the masked motors; their status (int32 (n,)). Initializing every
        motor also clears the latency record."""
        mask = np.asarray(mask, dtype=bool)
        if mask.all():
            self._clear_timing()
        status = np.zeros(self.n, dtype=np.int32)
        init = self.mod.lib.fw_ctrl_init
        for k in np.flatnonzero(mask):
            ps, pc, _, _ = self._ptrs[k]
            status[k] = int(init(ps, pc, self._ap))
        return status

    def tick(self, adc, adc_vdc, w_ref, cmd, duty) -> None:
        """fw_ctrl_step of every motor (see sim/loop.py Controller.tick), each timed. adc and
        duty must be C-contiguous int32 / float64 (n, 3) arrays (the loop reuses its buffers:
        their cffi pointers are made once)."""
        if adc is not self._bufs[0] or duty is not self._bufs[1]:
            self._point(adc, duty)
        padc, pduty = self._bufs[2], self._bufs[3]
        slow = self._slow_count.tolist()
        tick, ap, ns = self.mod.lib.fw_sil_tick, self._ap, self._ns
        wl, dl, vl = w_ref.tolist(), cmd.tolist(), adc_vdc.tolist()
        for k, (ps, pc, pin, pout) in enumerate(self._ptrs):
            ns.append(tick(ps, pc, ap, pin, pout, padc + 3 * k, vl[k], wl[k], dl[k], pduty + 3 * k))
        self._slow_before.append(slow)
        if self.model is not None and 0 in slow:
            self._time_actor([k for k, c in enumerate(slow) if c == 0])
        self._k += 1

    def _time_actor(self, motors: list[int]) -> None:
        """Time the actor (C clock) on each slow motor's observation of this tick, on a scratch
        copy; its output must be the one the tick stored."""
        ffi, lib = self.mod.ffi, self.mod.lib
        for k in motors:
            ps = self._ptrs[k][0]
            obs = ffi.cast("int16_t *", ffi.addressof(ps[0], "obs_vec"))
            self._actor_ns.append(int(lib.fw_sil_actor_timed(self._ap, obs, self._pscr, self._py)))
            stored = int(self.states[k]["actor_out"][0])
            if int(self._y[0]) != stored and self.actor_mismatch is None:
                self.actor_mismatch = (self._k, stored, int(self._y[0]))

    def load_states(self, raw: np.ndarray) -> None:
        """Overwrite the states with raw bytes."""
        self.states.view(np.uint8)[:] = raw

    @property
    def tick_ns(self) -> np.ndarray:
        """Host duration (ns) of every fw_ctrl_step since init (motor-major within a tick)."""
        return np.array(self._ns, dtype=np.int64)

    @property
    def slow_ns(self) -> np.ndarray:
        """Host duration (ns) of the fw_ctrl_step calls that ran the 1 ms slow task."""
        slow = np.array(self._slow_before, dtype=np.int64).ravel() == 0
        return self.tick_ns[slow]

    @property
    def actor_ns(self) -> np.ndarray:
        """Host duration (ns) of every extra actor call (fw_mlp_step on the formed obs)."""
        return np.array(self._actor_ns, dtype=np.int64)
