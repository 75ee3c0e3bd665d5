"""Closed-loop trace files: one ``<name>.npz`` of arrays sampled at T_s plus a ``<name>.json``
sidecar (format, units, every parameter, seed, controller), both written atomically.

Arrays: ``t`` has shape (K,); every other key (K,) for one motor or (K, N) for N motors, row k
being the sample at t[k]. Keys and units are TRACE_KEYS, SI throughout. The .npz holds plain
float arrays (read with ``allow_pickle=False``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pirlhfi.sim.atomic import write_atomic, write_text_atomic
from pirlhfi.sim.errors import ModelFileError, ParameterError

FORMAT = "pirlhfi-trace"
VERSION = 1

# key -> (unit, meaning)
TRACE_KEYS: dict[str, tuple[str, str]] = {
    "t": ("s", "sample instant; row k holds the values at t[k]"),
    "i_d": ("A", "true d current, rotor frame"),
    "i_q": ("A", "true q current, rotor frame"),
    "i_d_meas": ("A", "d current the controller sees (ADC, estimated frame)"),
    "i_q_meas": ("A", "q current the controller sees (ADC, estimated frame)"),
    "v_d": ("V", "commanded d voltage, estimated frame, carrier included"),
    "v_q": ("V", "commanded q voltage, estimated frame"),
    "v_alpha": ("V", "voltage the inverter applies over [t, t + T_s), stationary frame"),
    "v_beta": ("V", "voltage the inverter applies over [t, t + T_s), stationary frame"),
    "V_h": ("V", "HF carrier amplitude applied (the policy's V_h times 1 - blend)"),
    "w_e": ("rad/s", "true electrical speed"),
    "w_m": ("rad/s", "true mechanical speed"),
    "theta_e": ("rad", "true electrical angle in [0, 2π)"),
    "theta_e_hat": ("rad", "estimated electrical angle in [0, 2π)"),
    "T_e": ("N·m", "true electromagnetic torque"),
    "T_L": ("N·m", "load torque"),
}
# Controller-internal signals a closed-loop run records beside TRACE_KEYS (written by
# ``write_run`` to ctrl_trace.npz): key -> (unit, meaning).
CTRL_KEYS: dict[str, tuple[str, str]] = {
    "v_alpha_cmd": ("V", "commanded stationary-frame voltage (delay-compensated angle)"),
    "v_beta_cmd": ("V", "commanded stationary-frame voltage (delay-compensated angle)"),
    "w_e_hat": ("rad/s", "estimated electrical speed"),
    "w_ref": ("rad/s", "electrical speed reference"),
    "T_e_hat": ("N·m", "controller's torque estimate"),
    "T_L_hat": ("N·m", "controller's load-torque estimate"),
    "i_q_ref": ("A", "q current reference i_q* of the speed loop"),
    "err_demod": ("rad", "demodulated, normalized angle error"),
    "carrier_phase": ("rad", "carrier phase of the tick (its d command carries V_h sin of it)"),
    "mode": ("1", "controller mode: 0 detect (start-up pulses), 1 HFI, 2 blend, 3 EMF, 4 fault"),
    "blend": ("1", "handover weight of the back-EMF angle (0 HFI alone, 1 EMF alone)"),
    "lock_events": ("1", "lock losses the controller has detected (and acted on) so far"),
    "theta_emf": ("rad", "back-EMF observer's angle (active flux)"),
    "V_h_policy": ("V", "the amplitude policy's V_h (the carrier applied is V_h (1 - blend))"),
    "fault": (
        "1",
        "fault code: 0 none, 1 overspeed, 2 lock unrecovered, 3 disagreement, "
        "4 wrong way, 5 dc link low (fw_ref/fault.py NAMES)",
    ),
}
META_REQUIRED = ("pars", "seed", "controller")


def _paths(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def _check_arrays(arrays: dict[str, np.ndarray], where: str, error: type) -> tuple[int, int]:
    """Keys exactly TRACE_KEYS, float arrays, consistent shapes; returns (K, N)."""
    missing = sorted(set(TRACE_KEYS) - set(arrays))
    extra = sorted(set(arrays) - set(TRACE_KEYS))
    if missing or extra:
        raise error(f"{where}: trace keys wrong (missing {missing}, unknown {extra})")
    t = np.asarray(arrays["t"])
    if t.ndim != 1:
        raise error(f"{where}: 't' must be 1-D, got shape {t.shape}")
    K = t.shape[0]
    shape = None
    for key, a in arrays.items():
        a = np.asarray(a)
        if not np.issubdtype(a.dtype, np.floating):
            raise error(f"{where}: {key!r} must be a float array, got {a.dtype}")
        if key == "t":
            continue
        if a.ndim not in (1, 2) or a.shape[0] != K:
            raise error(f"{where}: {key!r} must have shape ({K},) or ({K}, N), got {a.shape}")
        if shape is not None and a.shape != shape:
            raise error(f"{where}: {key!r} has shape {a.shape}, others {shape}")
        shape = a.shape
    return K, (1 if len(shape) == 1 else shape[1])


def write_trace(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``<name>.npz`` and ``<name>.json`` (path with or without .npz); returns the .npz.

    meta must hold ``pars`` (SimPars or a dict; stored via dataclasses.asdict), ``seed`` and
    ``controller`` (a string or dict describing it); other JSON-able entries are kept too.
    """
    npz, side = _paths(path)
    K, N = _check_arrays(arrays, f"write_trace {npz}", ParameterError)
    missing = [k for k in META_REQUIRED if k not in meta]
    if missing:
        raise ParameterError(f"write_trace {npz}: meta needs {missing}")
    meta = dict(meta)
    if is_dataclass(meta["pars"]):
        meta["pars"] = asdict(meta["pars"])
    sidecar = {
        "format": FORMAT,
        "version": VERSION,
        "n_ticks": K,
        "n_motors": N,
        "units": {k: u for k, (u, _) in TRACE_KEYS.items()},
        **meta,
    }
    try:
        text = json.dumps(sidecar, indent=2, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ParameterError(f"write_trace {npz}: meta is not JSON-able: {e}") from e
    data = {k: np.ascontiguousarray(arrays[k], dtype=np.float64) for k in TRACE_KEYS}

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **data)

    write_atomic(npz, save)
    write_text_atomic(side, text + "\n")
    return npz


def read_trace(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a trace written by write_trace (path to the .npz, the .json or the bare name);
    returns (arrays, sidecar). ModelFileError if a file is missing, corrupt or inconsistent."""
    npz, side = _paths(path)
    for f in (npz, side):
        if not f.is_file():
            raise ModelFileError(f"trace file {f} does not exist")
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ModelFileError(f"trace sidecar {side}: not valid JSON: {e}") from e
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise ModelFileError(
            f"trace sidecar {side}: expected format {FORMAT!r} version {VERSION}, "
            f"got {meta.get('format')!r} version {meta.get('version')!r}"
        )
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise ModelFileError(f"trace file {npz}: cannot read: {e}") from e
    K, N = _check_arrays(arrays, f"trace file {npz}", ModelFileError)
    if (K, N) != (meta.get("n_ticks"), meta.get("n_motors")):
        raise ModelFileError(
            f"trace {npz}: arrays are {K} ticks × {N} motors, sidecar says "
            f"{meta.get('n_ticks')} × {meta.get('n_motors')}"
        )
    return arrays, meta


def write_run(
    folder: str | Path,
    trace: dict[str, np.ndarray],
    meta: dict[str, Any],
    pars,
    settle_s: float,
    kind: str = "sim",
) -> dict:
    """The files of one single-motor closed-loop run in ``folder``: trace.npz + trace.json
    (TRACE_KEYS, write_trace), ctrl_trace.npz (CTRL_KEYS) and metrics.json
    (metrics.summarize of the run with the plant's pars after settle_s, with its provenance of
    ``kind``: pirlhfi.sim.provenance); trace holds 1-D arrays of every key. Returns the
    metrics."""
    from pirlhfi.sim import metrics
    from pirlhfi.sim.provenance import write_result_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_trace(folder / "trace.npz", {k: trace[k] for k in TRACE_KEYS}, meta)
    extra = {k: np.ascontiguousarray(trace[k], dtype=np.float64) for k in CTRL_KEYS}

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **extra)

    write_atomic(folder / "ctrl_trace.npz", save)
    summary = metrics.summarize(trace, pars, settle_s)
    write_result_json(folder / "metrics.json", summary, kind, sort_keys=True)
    return summary
