"""Lock-step: the C controller and the golden model on the same inputs, compared every tick.

Two ways in:
- ``lockstep_inputs``: a given sequence of controller inputs (e.g. fuzzed ADC codes) through
  both, the C in one call (``fw_sil_run``), the golden in one numba loop; every output and
  every state field compared after every tick.
- ``Lockstep``: a loop controller (sim/loop.py) that runs a primary controller (the C) in the
  closed loop and the golden model on the inputs the primary saw, every tick, comparing states
  and outputs (in chunks of ticks, so the loop pays only for copying bytes).
The first difference is a ``Mismatch`` (tick, field path, golden and C values).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple

import numba
import numpy as np

from pirlhfi.sim.fw_ref import ctrl, mlp, status
from pirlhfi.sim.loop import Controller, GoldenController
from pirlhfi.verify.c_controller import ExportedActor, actor_pointer, mlp_model_from_c

__all__ = [
    "Lockstep",
    "LockstepResult",
    "Mismatch",
    "first_difference",
    "golden_run",
    "lockstep_inputs",
]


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


@numba.njit(cache=True, nogil=True)
def _golden_run(state, cfg, actor, ins, outs, state_bytes, hist_bytes) -> None:
    """ctrl.step over ins; after tick k the state's bytes are copied to hist_bytes[k]."""
    for k in range(ins.shape[0]):
        ctrl.step(state[0], cfg[0], actor, ins[k], outs[k])
        hist_bytes[k, :] = state_bytes[:]


def _golden_history(state, cfg, actor, ins) -> tuple[np.ndarray, np.ndarray]:
    """The golden controller from state (a (1,) record, advanced in place) over ins: the
    states (n,) after every tick and the outputs (n,)."""
    n = ins.shape[0]
    hist = np.zeros(n, dtype=ctrl.ctrl_state_t)
    outs = np.zeros(n, dtype=ctrl.ctrl_out_t)
    if n:
        hb = hist.view(np.uint8).reshape(n, ctrl.ctrl_state_t.itemsize)
        _golden_run(state, cfg, actor, ins, outs, state.view(np.uint8), hb)
    return hist, outs


def golden_run(cfg: np.ndarray, ins: np.ndarray, actor: mlp.MlpModel = mlp.EMPTY):
    """The golden controller over ins (ctrl_in_t array) from ctrl.init with cfg (one
    ctrl_cfg_t record) and actor: (init status, state after init, states (n,) after every
    tick, outputs (n,)). The ticks run only when the status is status.OK."""
    cfg = np.ascontiguousarray(np.atleast_1d(cfg), dtype=ctrl.ctrl_cfg_t)[:1]
    ins = np.ascontiguousarray(ins, dtype=ctrl.ctrl_in_t)
    sg = np.zeros(1, dtype=ctrl.ctrl_state_t)
    st = int(ctrl.init(sg[0], cfg[0], actor))
    init_state = sg.copy()
    if st != status.OK:
        n = ins.shape[0]
        return st, init_state[0], np.zeros(n, ctrl.ctrl_state_t), np.zeros(n, ctrl.ctrl_out_t)
    hist, outs = _golden_history(sg, cfg, actor, ins)
    return st, init_state[0], hist, outs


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
    if st_g != status.OK:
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


class Lockstep:
    """A loop controller: ``primary`` (with ``ins``/``outs`` records, e.g. CController) drives
    the loop; ``reference`` (a GoldenController on the same cfgs array) is run on the inputs
    the primary saw and compared with it after init and after every tick (every ``chunk``
    ticks, and whenever ``mismatch`` is read). ``mismatch``: the first difference, or None."""

    def __init__(self, primary: Controller, reference: GoldenController, chunk: int = 1000):
        if reference.cfgs is not primary.cfgs:
            raise ValueError("lockstep: primary and reference must share one cfgs array")
        self.primary, self.reference = primary, reference
        self.n, self.cfgs, self.states = primary.n, primary.cfgs, primary.states
        shape = (int(chunk), self.n)
        self._hist = [np.zeros(shape, dtype=a.dtype) for a in (primary.ins, primary.states)]
        self._hist.append(np.zeros(shape, dtype=primary.outs.dtype))
        self._views = [
            (h.view(np.uint8).reshape(chunk, -1), x.view(np.uint8).ravel())
            for h, x in zip(self._hist, (primary.ins, primary.states, primary.outs), strict=True)
        ]
        self._first: Mismatch | None = None
        self._row = 0
        self._k0 = 0  # tick number of history row 0

    def init(self, mask: np.ndarray) -> np.ndarray:
        """Init both; a status or post-init state difference is the mismatch of tick -1.
        Initializing every motor starts a new comparison."""
        mask = np.asarray(mask, dtype=bool)
        self._check()
        if mask.all():
            self._first, self._k0 = None, 0
        st = self.primary.init(mask)
        st_ref = self.reference.init(mask)
        for k in np.flatnonzero(mask):
            if st[k] != st_ref[k]:
                self._note(Mismatch(-1, "status", int(st_ref[k]), int(st[k])))
            else:
                d = first_difference(self.reference.states[k], self.primary.states[k], "state")
                if d is not None:
                    self._note(Mismatch(-1, *d))
        return st

    def tick(self, adc, adc_vdc, w_ref, cmd, duty) -> None:
        """The primary's tick; its inputs, state and output kept for the comparison."""
        self.primary.tick(adc, adc_vdc, w_ref, cmd, duty)
        for hist_bytes, now_bytes in self._views:
            hist_bytes[self._row] = now_bytes
        self._row += 1
        if self._row == self._hist[0].shape[0]:
            self._check()

    def load_states(self, raw: np.ndarray) -> None:
        """Both controllers continue from raw state bytes."""
        self._check()
        self.primary.load_states(raw)
        self.reference.load_states(raw)

    @property
    def mismatch(self) -> Mismatch | None:
        """The first mismatch so far (ticks numbered from the last full init), or None."""
        self._check()
        return self._first

    def _note(self, m: Mismatch) -> None:
        if self._first is None or m.tick < self._first.tick:
            self._first = m

    def _check(self) -> None:
        """Run the reference over the recorded rows, motor by motor, and compare."""
        rows, k0 = self._row, self._k0
        self._row, self._k0 = 0, k0 + rows
        if rows == 0 or self._first is not None:
            return
        ins, states, outs = (h[:rows] for h in self._hist)
        ref = self.reference
        for k in range(self.n):
            sg = ref.states[k : k + 1]
            hist_g, outs_g = _golden_history(
                sg, ref.cfgs[k : k + 1], ref.actor, np.ascontiguousarray(ins[:, k])
            )
            m = _first_mismatch(
                hist_g, np.ascontiguousarray(states[:, k]), outs_g,
                np.ascontiguousarray(outs[:, k]), k0,
            )  # fmt: skip
            if m is not None:
                self._note(m)
