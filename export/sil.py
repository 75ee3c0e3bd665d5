"""Software in the loop: the C controller (firmware_c) against the golden model (sim/fw_ref).

``build_ctrl`` compiles fw_ctrl and all its blocks, the MLP runtime, an exported actor's
generated weights (optional) and the host timing wrappers (firmware_c/tools/sil_timing.c)
through export/cbuild.py. The numpy structured arrays of sim/fw_ref/ctrl.py ARE the C
structs' bytes (tests/test_struct_mirror.py proves the layout), so the C reads and writes
them in place through ``ffi.from_buffer``.

Two modes:
- ``lockstep_inputs``: a given sequence of controller inputs (e.g. fuzzed ADC codes) through
  both, the C in one call (``fw_sil_run``), the golden in one numba loop; every output and
  every state field compared after every tick.
- ``SilRunner`` / ``run``: the closed loop of the Python plant and the C controller, the
  golden model fed the same inputs (ADC samples, references) of every tick (lock-step,
  evaluated per block of ticks) and the same trace keys as ``closed_loop.run`` (so the trace
  and metrics files of ``pirlhfi simulate``).
The first mismatch is a ``Mismatch`` (tick, field path, golden and C values). Host latency is
measured in C with clock_gettime(CLOCK_MONOTONIC) around every fw_ctrl_step and every actor
call (fw_mlp_step on the observation the slow task formed, timed apart from the tick).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import NamedTuple

import numba
import numpy as np

from pirlhfi.export import cbuild
from pirlhfi.sim import closed_loop
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref import ctrl, mlp
from pirlhfi.sim.fw_ref.formats import OBS_LSB, Q_V

CTRL_BLOCKS = ("qmath", "pi", "bpf", "carrier", "demod", "observer", "transforms", "svpwm")
CTRL_BLOCKS += ("vh_law", "mlp", "ctrl")
# headers whose cffi blocks declare the C API, in dependency order
CDEF_HEADERS = ("fw_types.h", "fw_formats.h", "fw_qmath.h", "fw_pi.h", "fw_bpf.h")
CDEF_HEADERS += ("fw_carrier.h", "fw_demod.h", "fw_observer.h", "fw_transforms.h")
CDEF_HEADERS += ("fw_svpwm.h", "fw_vh_law.h", "fw_mlp.h", "fw_ctrl.h")
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Werror=incompatible-pointer-types")
# the C struct behind each record type of the golden controller
STRUCTS = {"fw_ctrl_cfg_t": ctrl.ctrl_cfg_t, "fw_ctrl_state_t": ctrl.ctrl_state_t}
STRUCTS |= {"fw_ctrl_in_t": ctrl.ctrl_in_t, "fw_ctrl_out_t": ctrl.ctrl_out_t}


def firmware_dir() -> Path:
    """The packaged firmware_c folder (include/, src/, tools/)."""
    return Path(str(resources.files("pirlhfi.firmware_c")))


def default_build_dir() -> Path:
    """Where C builds are cached when no folder is given: ~/.cache/pirlhfi/cffi."""
    return Path.home() / ".cache" / "pirlhfi" / "cffi"


@dataclass(frozen=True)
class ExportedActor:
    """An export folder (``pirlhfi export``): its generated weights and manifest.

    prefix: the C name prefix (``<prefix>_weights.{h,c}``, ``<prefix>_model``); out_lsb: V per
    output LSB (the controller's actor_out_lsb); n_in: observation entries (5 or 6)."""

    folder: Path
    prefix: str
    out_lsb: float
    n_in: int


def load_export(folder: str | Path) -> ExportedActor:
    """Read an export folder and check it fits the firmware: one ``*_weights.c``, and input
    LSBs equal to the controller's observation formats (formats.OBS_LSB), else
    ModelFileError naming the entry and the --in-lsb to export with."""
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
    return ExportedActor(folder, weights[0].name[: -len("_weights.c")], out_lsb, n_in)


def build_ctrl(
    build_dir: str | Path | None = None,
    defines: tuple[str, ...] = (),
    actor: ExportedActor | None = None,
) -> ModuleType:
    """Compile the controller + timing wrappers (+ the actor's weights); returns the cffi
    module (``.ffi``, ``.lib``). defines: extra ``NAME=VALUE`` preprocessor definitions (e.g.
    ``FW_PERTURB_K_ADV=1``, the deliberately wrong build of the lock-step test). Cached by a
    hash of every input."""
    fw = firmware_dir()
    sources = [fw / "src" / f"fw_{b}.c" for b in CTRL_BLOCKS] + [fw / "tools" / "sil_timing.c"]
    headers = [fw / "include" / h for h in CDEF_HEADERS] + [fw / "tools" / "sil_timing.h"]
    includes = [fw / "include", fw / "tools"]
    name = "fw_ctrl_sil"
    if actor is not None:
        sources.append(actor.folder / f"{actor.prefix}_weights.c")
        headers.append(actor.folder / f"{actor.prefix}_weights.h")
        name += "_actor"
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
    both sides run the very same integers)."""
    ffi = mod.ffi
    m = ptr[0]
    sizes = [m.n_in] + [m.layers[k].n_out for k in range(m.n_layers)]
    ws, bs, sh, strides, w_off, b_off, acc64 = [], [], [], [], [], [], []
    nw = nb = 0
    for k in range(m.n_layers):
        L = m.layers[k]
        ws.append(np.array(ffi.unpack(L.w, L.n_out * L.stride), dtype=np.int16))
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


class Mismatch(NamedTuple):
    """The first difference of a lock-step run: tick index (-1: after init), field path
    (``state.obs.theta``, ``out.duty[1]``, ``status``), the golden and the C value."""

    tick: int
    field: str
    golden: int
    c: int

    def __str__(self) -> str:
        return f"tick {self.tick}: {self.field} golden {self.golden} != C {self.c}"


def first_difference(a: np.void, b: np.void, path: str) -> tuple[str, int, int] | None:
    """The first field (in declaration order, nested) where records a and b differ, as
    (path, a value, b value), or None when every field is equal (padding is ignored)."""
    for name in a.dtype.names:
        sub = f"{path}.{name}"
        x, y = a[name], b[name]
        if a.dtype.fields[name][0].names is not None:
            d = first_difference(x, y, sub)
            if d is not None:
                return d
        elif np.ndim(x) == 0:
            if x != y:
                return sub, int(x), int(y)
        else:
            xs, ys = np.ravel(x), np.ravel(y)
            for j in np.flatnonzero(xs != ys)[:1]:
                return f"{sub}[{j}]", int(xs[j]), int(ys[j])
    return None


def _compare(sg, sc, og, oc, tick: int) -> Mismatch | None:
    """Compare golden and C state and output records of one tick."""
    for a, b, root in ((sg, sc, "state"), (og, oc, "out")):
        if a.tobytes() != b.tobytes():
            d = first_difference(a, b, root)
            if d is not None:
                return Mismatch(tick, *d)
    return None


def _first_mismatch(hist_g, hist_c, outs_g, outs_c, k0: int) -> Mismatch | None:
    """First tick (numbered from k0) where golden and C states or outputs differ."""
    n = hist_g.shape[0]
    bg, bc = hist_g.view(np.uint8).reshape(n, -1), hist_c.view(np.uint8).reshape(n, -1)
    og, oc = outs_g.view(np.uint8).reshape(n, -1), outs_c.view(np.uint8).reshape(n, -1)
    bad = np.flatnonzero(np.any(bg != bc, axis=1) | np.any(og != oc, axis=1))
    for k in bad:
        m = _compare(hist_g[k], hist_c[k], outs_g[k], outs_c[k], k0 + int(k))
        if m is not None:
            return m
    return None


def latency_stats(ns: np.ndarray) -> dict:
    """median, p99 and max of durations given in ns, as µs; n = count."""
    ns = np.asarray(ns, dtype=np.float64)
    if ns.size == 0:
        return {"n": 0}
    return {
        "n": int(ns.size),
        "median_us": float(np.median(ns)) * 1e-3,
        "p99_us": float(np.percentile(ns, 99)) * 1e-3,
        "max_us": float(ns.max()) * 1e-3,
    }


@numba.njit(cache=True, nogil=True)
def _golden_run(state, cfg, actor, ins, outs, state_bytes, hist_bytes) -> None:
    """ctrl.step over ins; after tick k the state's bytes are copied to hist_bytes[k]."""
    for k in range(ins.shape[0]):
        ctrl.step(state[0], cfg[0], actor, ins[k], outs[k])
        hist_bytes[k, :] = state_bytes[:]


def golden_run(cfg: np.ndarray, ins: np.ndarray, actor: mlp.MlpModel = mlp.EMPTY):
    """The golden controller over ins (ctrl_in_t array) from ctrl.init with cfg (one
    ctrl_cfg_t record) and actor: (init status, state after init, states (n,) after every
    tick, outputs (n,)). The ticks run only when the status is 0."""
    cfg = np.ascontiguousarray(np.atleast_1d(cfg), dtype=ctrl.ctrl_cfg_t)[:1]
    ins = np.ascontiguousarray(ins, dtype=ctrl.ctrl_in_t)
    n = ins.shape[0]
    sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
    status = int(ctrl.init(sg[0], cfg[0], actor))
    init_state = sg.copy()
    hist = np.zeros(n, dtype=ctrl.ctrl_state_t)
    outs = np.zeros(n, dtype=ctrl.ctrl_out_t)
    if status == 0 and n > 0:
        size = ctrl.ctrl_state_t.itemsize
        hb = hist.view(np.uint8).reshape(n, size)
        _golden_run(sg, cfg, actor, ins, outs, sg.view(np.uint8), hb)
    return status, init_state[0], hist, outs


@dataclass
class LockstepResult:
    """Outcome of ``lockstep_inputs``: the first mismatch (None: identical), the number of
    ticks compared, the C's per-tick host latency (ns) and the init status of both sides."""

    mismatch: Mismatch | None
    n_ticks: int
    ns: np.ndarray
    status_golden: int
    status_c: int


def lockstep_inputs(
    mod: ModuleType, cfg: np.ndarray, ins: np.ndarray, actor: ExportedActor | None = None
) -> LockstepResult:
    """Init both controllers with cfg (one ctrl_cfg_t record) and the actor (if any), run ins
    (ctrl_in_t array) through both, compare every output and state field after every tick
    (and the state after init). A cfg the inits reject is compared on the status only."""
    cfg = np.ascontiguousarray(np.atleast_1d(cfg), dtype=ctrl.ctrl_cfg_t)[:1]
    ins = np.ascontiguousarray(ins, dtype=ctrl.ctrl_in_t)
    n = ins.shape[0]
    ffi, lib = mod.ffi, mod.lib
    ap = actor_pointer(mod, actor)
    model = mlp.EMPTY if actor is None else mlp_model_from_c(mod, ap)
    st_g, init_g, hist_g, outs_g = golden_run(cfg, ins, model)
    sc = np.zeros(1, dtype=ctrl.ctrl_state_t)
    pc = ffi.from_buffer("fw_ctrl_cfg_t *", cfg)
    ps = ffi.from_buffer("fw_ctrl_state_t *", sc, True)
    st_c = int(lib.fw_ctrl_init(ps, pc, ap))
    empty = np.zeros(0, dtype=np.int64)
    if st_g != st_c:
        return LockstepResult(Mismatch(-1, "status", st_g, st_c), 0, empty, st_g, st_c)
    if st_g != 0:
        return LockstepResult(None, 0, empty, st_g, st_c)
    d = first_difference(init_g, sc[0], "state")
    if d is not None:
        return LockstepResult(Mismatch(-1, *d), 0, empty, st_g, st_c)
    hist_c = np.zeros(n, dtype=ctrl.ctrl_state_t)
    outs_c = np.zeros(n, dtype=ctrl.ctrl_out_t)
    ns = np.zeros(n, dtype=np.int64)
    lib.fw_sil_run(
        ps,
        pc,
        ap,
        ffi.from_buffer("fw_ctrl_in_t *", ins),
        n,
        ffi.from_buffer("fw_ctrl_out_t *", outs_c, True),
        ffi.from_buffer("fw_ctrl_state_t *", hist_c, True),
        ffi.from_buffer("int64_t *", ns, True),
    )
    m = _first_mismatch(hist_g, hist_c, outs_g, outs_c, 0)
    return LockstepResult(m, n, ns, st_g, st_c)


class SilRunner(closed_loop.Runner):
    """closed_loop.Runner with the C controller driving the plant; the golden controller (the
    base class's states) runs on the same inputs when ``lockstep``.

    ``SilRunner(mod, pars, ctrl_pars, n, seed, plant_overrides, actor=ExportedActor|None,
    lockstep=True)``: mod from build_ctrl (built with the same actor); all motors start
    together (no ``reset(mask=...)``, no get_state/set_state). After ``advance``:
    ``mismatch`` (the first, or None), ``tick_ns`` / ``slow_ns`` / ``actor_ns`` (C-timed
    durations of every fw_ctrl_step, of those that ran the 1 ms task, of the actor calls).
    """

    def __init__(
        self,
        mod: ModuleType,
        pars,
        ctrl_pars=None,
        n: int = 1,
        seed: int = 0,
        plant_overrides: dict | None = None,
        actor: ExportedActor | None = None,
        lockstep: bool = True,
    ) -> None:
        self.mod = mod
        self._ap = actor_pointer(mod, actor)
        model = None if actor is None else mlp_model_from_c(mod, self._ap)
        super().__init__(pars, ctrl_pars, n, seed, plant_overrides, None, model)
        self.lockstep = lockstep
        self.c_states = np.zeros(self.n, dtype=ctrl.ctrl_state_t)
        self.c_outs = np.zeros(self.n, dtype=ctrl.ctrl_out_t)
        ffi = mod.ffi
        self._ps = ffi.from_buffer("fw_ctrl_state_t *", self.c_states, True)
        self._pc = ffi.from_buffer("fw_ctrl_cfg_t *", self.cfgs)
        self._pin = ffi.from_buffer("fw_ctrl_in_t *", self.inps)
        self._pout = ffi.from_buffer("fw_ctrl_out_t *", self.c_outs, True)
        self._actor_scratch = np.zeros(2 * ctrl.MLP_MAX_WIDTH, dtype=np.int16)
        self._actor_y = np.zeros(1, dtype=np.int32)
        self._pscr = ffi.from_buffer("int16_t *", self._actor_scratch, True)
        self._py = ffi.from_buffer("int32_t *", self._actor_y, True)
        self.mismatch: Mismatch | None = None
        self._ns: list[np.ndarray] = []
        self._slow: list[np.ndarray] = []
        self._actor_ns: list[int] = []

    def reset(self, theta_e=0.0, w_m=0.0, seed: int | None = None, *, vh0=None) -> None:
        """As Runner.reset (all motors), and the C controller initialized: its status must be
        0 and its state the golden's (a difference is the mismatch of tick -1)."""
        super().reset(theta_e, w_m, seed, vh0=vh0)
        self.mismatch = None
        self._ns, self._slow, self._actor_ns = [], [], []
        for k in range(self.n):
            st = int(self.mod.lib.fw_ctrl_init(self._ps + k, self._pc + k, self._ap))
            if st != 0:
                raise ParameterError(f"sil: fw_ctrl_init rejected motor {k}'s cfg: status {st}")
            d = first_difference(self.states[k], self.c_states[k], "state")
            if d is not None and self.mismatch is None:
                self.mismatch = Mismatch(-1, *d)

    def observation(self, out: np.ndarray | None = None) -> np.ndarray:
        """As Runner.observation, from the C controller's state."""
        if out is None:
            out = np.zeros((self.n, 6), dtype=np.int16)
        ctrl.form_obs_all(self.c_states, self.cfgs, out)
        return out

    @property
    def tick_ns(self) -> np.ndarray:
        """Host duration (ns) of every fw_ctrl_step so far (motor-major within a tick)."""
        return np.concatenate(self._ns) if self._ns else np.zeros(0, np.int64)

    @property
    def slow_ns(self) -> np.ndarray:
        """Host duration (ns) of the fw_ctrl_step calls that ran the 1 ms slow task."""
        if not self._ns:
            return np.zeros(0, np.int64)
        return np.concatenate(self._ns)[np.concatenate(self._slow)]

    @property
    def actor_ns(self) -> np.ndarray:
        """Host duration (ns) of every actor call (fw_mlp_step on the formed observation)."""
        return np.array(self._actor_ns, dtype=np.int64)

    def advance(self, n_ticks: int, w_ref_rpm=0.0, T_L=0.0, dvh_ext=0.0, record: bool = True):
        """As Runner.advance (same inputs, same record), the C controller driving the plant."""
        if self._meas is None:
            raise ParameterError("sil.SilRunner: call reset() before advance()")
        n_ticks = int(n_ticks)
        if n_ticks < 1:
            raise ParameterError(f"sil.advance: n_ticks must be >= 1, got {n_ticks}")
        w_ref = closed_loop._per_tick(w_ref_rpm, n_ticks, self.n, "w_ref_rpm") * self._rpm_to_bapt
        w_ref = np.floor(w_ref + 0.5).astype(np.int32)
        load = closed_loop._per_tick(T_L, n_ticks, self.n, "T_L")
        dvh = np.floor(closed_loop._per_tick(dvh_ext, n_ticks, self.n, "dvh_ext") * 2**Q_V + 0.5)
        dvh = np.clip(dvh, -(2**31), 2**31 - 1).astype(np.int32)
        rec = self._new_record(n_ticks) if record else None
        ns = np.zeros((n_ticks, self.n), dtype=np.int64)
        check = self.lockstep and self.mismatch is None
        if check:  # histories written through byte views (a structured copy is ~50x slower)
            ins_hist = np.zeros((n_ticks, self.n), dtype=ctrl.ctrl_in_t)
            c_hist = np.zeros((n_ticks, self.n), dtype=ctrl.ctrl_state_t)
            out_hist = np.zeros((n_ticks, self.n), dtype=ctrl.ctrl_out_t)
            views = [(h.view(np.uint8).reshape(n_ticks, -1), x.view(np.uint8).ravel())
                     for h, x in ((ins_hist, self.inps), (c_hist, self.c_states),
                                  (out_hist, self.c_outs))]  # fmt: skip
        k0 = self.k
        n_slow = int(self.cfgs[0]["n_slow"])
        timed_actor = self._ap != self.mod.ffi.NULL
        ffi, cs, n = self.mod.ffi, self.c_states, self.n
        tick = self.mod.lib.fw_sil_tick
        ptrs = [(self._ps + k, self._pc + k, self._pin + k, self._pout + k) for k in range(n)]
        pduty = ffi.from_buffer("double *", self._duty, True)
        w_list, dvh_list = w_ref.tolist(), dvh.tolist()
        adc_obj, padc = None, None
        for i in range(n_ticks):
            if rec is not None:
                self._record_plant(rec, i, load[i])
                self._theta_used[:] = cs["obs"]["theta"]
            if self._meas.adc is not adc_obj:  # the plant's buffer is reused: point at it once
                a = np.ascontiguousarray(self._meas.adc, np.int32)
                padc = ffi.from_buffer("int32_t *", a)
                adc_obj = self._meas.adc if a is self._meas.adc else None
            for k, (ps, pc, pin, pout) in enumerate(ptrs):
                ns[i, k] = tick(ps, pc, self._ap, pin, pout, padc + 3 * k, w_list[i][k],
                                dvh_list[i][k], pduty + 3 * k)  # fmt: skip
            if timed_actor and (k0 + i) % n_slow == 0:
                self._time_actor()
            if check:
                for hist_bytes, now_bytes in views:
                    hist_bytes[i] = now_bytes
            if rec is not None:
                closed_loop._record_ctrl(cs, self._theta_used, i, rec["ctrl"], self._w_lsb)
                rec["w_ref"][i] = w_ref[i] * self._w_lsb
            self._meas = self.plant.step(self._duty, load[i])
            if rec is not None:
                rec["v_alpha"][i] = self.plant.v_alpha
                rec["v_beta"][i] = self.plant.v_beta
            self.k += 1
        if check:
            self.mismatch = self._golden_check(ins_hist, c_hist, out_hist, k0)
        self._ns.append(ns.ravel())
        self._slow.append(np.repeat((k0 + np.arange(n_ticks)) % n_slow == 0, self.n))
        return rec

    def _time_actor(self) -> None:
        """Time the actor (C clock) on each motor's observation of this slow task, on a scratch
        copy; its output must be the one the tick stored (else a mismatch at actor_out)."""
        ffi, lib = self.mod.ffi, self.mod.lib
        for k in range(self.n):
            obs = ffi.cast("int16_t *", ffi.addressof(self._ps[k], "obs_vec"))
            self._actor_ns.append(int(lib.fw_sil_actor_timed(self._ap, obs, self._pscr, self._py)))
            stored = int(self.c_states[k]["actor_out"][0])
            if int(self._actor_y[0]) != stored and self.mismatch is None:
                self.mismatch = Mismatch(self.k, "timed actor call vs state.actor_out[0]",
                                         stored, int(self._actor_y[0]))  # fmt: skip

    def _golden_check(self, ins_hist, c_hist, out_hist, k0: int) -> Mismatch | None:
        """Run the golden controller over the recorded inputs of every motor and compare its
        state and output after every tick with the C's; the first mismatch or None."""
        n_ticks = ins_hist.shape[0]
        size = ctrl.ctrl_state_t.itemsize
        first = self.mismatch
        for k in range(self.n):
            sg = self.states[k : k + 1]
            hist = np.zeros(n_ticks, dtype=ctrl.ctrl_state_t)
            outs = np.zeros(n_ticks, dtype=ctrl.ctrl_out_t)
            ins = np.ascontiguousarray(ins_hist[:, k])
            hb = hist.view(np.uint8).reshape(n_ticks, size)
            _golden_run(sg, self.cfgs[k : k + 1], self.actor, ins, outs, sg.view(np.uint8), hb)
            m = _first_mismatch(hist, np.ascontiguousarray(c_hist[:, k]), outs,
                                np.ascontiguousarray(out_hist[:, k]), k0)  # fmt: skip
            if m is not None and (first is None or m.tick < first.tick):
                first = m
        return first


@dataclass
class SilResult:
    """One SIL scenario: trace (closed_loop.run's keys, 't' (K,), others (K, 1)) or None, the
    first lock-step mismatch (None: identical), C-timed latencies (latency_stats of every
    tick, of the slow-task ticks, of the actor calls), the wall-clock speed (simulated s per
    s, the whole loop: plant, C, lock-step, recording; the first run in a process includes
    numba's compilation of the lock-step loop) and the tick count."""

    trace: dict | None
    mismatch: Mismatch | None
    latency_tick: dict
    latency_slow: dict
    latency_actor: dict
    realtime_factor: float
    n_ticks: int


def run(
    mod: ModuleType,
    pars,
    ctrl_pars,
    speed_profile,
    load_profile,
    duration: float,
    seed: int = 0,
    record: bool = True,
    plant_overrides: dict | None = None,
    theta_e0: float = 0.0,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
    progress: bool = False,
) -> SilResult:
    """One scenario in SIL (one motor), the arguments as closed_loop.run; the same trace."""
    runner = SilRunner(mod, pars, ctrl_pars, 1, seed, plant_overrides, actor, lockstep)
    runner.reset(theta_e=theta_e0)
    t0 = time.perf_counter()
    trace = closed_loop.drive(
        runner, speed_profile, load_profile, duration, record, progress, "SIL"
    )
    wall = time.perf_counter() - t0
    K = round(duration / pars.timing.T_s)
    return SilResult(
        trace,
        runner.mismatch,
        latency_stats(runner.tick_ns),
        latency_stats(runner.slow_ns),
        latency_stats(runner.actor_ns),
        K * pars.timing.T_s / wall,
        K,
    )


def scenario_overrides(pars, scenario) -> tuple[dict, object]:
    """(plant_overrides, plant pars) of an evaluation scenario (train/scenarios.py): its R_s and
    noise factors applied to the plant only (the controller keeps the nominal model)."""
    from dataclasses import replace

    m = replace(pars.motor, R_s=pars.motor.R_s * scenario.R_s_factor)
    s = replace(pars.sensors, sigma_i=pars.sensors.sigma_i * scenario.noise_factor)
    over = {"R_s": np.array([m.R_s]), "sigma_i": np.array([s.sigma_i])}
    return over, pars.with_changes(motor=m, sensors=s)


def run_scenario(
    mod: ModuleType,
    pars,
    ctrl_pars,
    scenario,
    duration: float,
    seed: int = 0,
    actor: ExportedActor | None = None,
    lockstep: bool = True,
    record: bool = True,
    progress: bool = False,
) -> SilResult:
    """An evaluation scenario (train/scenarios.Scenario) in SIL for duration s."""
    over, _ = scenario_overrides(pars, scenario)
    return run(
        mod, pars, ctrl_pars, scenario.speed, scenario.load, duration, seed=seed, record=record,
        plant_overrides=over, actor=actor, lockstep=lockstep, progress=progress,
    )  # fmt: skip
