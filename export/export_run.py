"""End to end export: checkpoint -> actor.onnx, generated C + runtime sources, the integer model
(actor_model.safetensors, what the golden controller runs), manifest.json.

Checkpoint format: train/actor_io.py (``load_actor``/``save_actor``, re-exported here).
Defaults fit the golden controller: input LSBs formats.OBS_LSB (its int16 observation, first
n_obs entries), output LSB 2^-Q_V V (its V_h format, so it adds the output unshifted).

The export is built in a temporary folder beside ``out`` and renamed over it at the end, so a
failure leaves no partial output (an existing export folder is replaced only on success).
"""

from __future__ import annotations

import hashlib
import itertools
from dataclasses import asdict
from importlib import resources
from pathlib import Path

import numpy as np

from pirlhfi.sim.actor_contract import CONTRACT_KEY, contract_dict
from pirlhfi.sim.atomic import write_bytes_atomic, write_dir_atomic, write_text_atomic
from pirlhfi.sim.errors import ModelFileError, ParameterError
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.sim.provenance import write_result_json
from pirlhfi.train.actor_io import MODEL_FILE, actor_meta, load_actor, model_bytes, save_actor

__all__ = ["export", "load_actor", "save_actor"]

# the MLP runtime the generated weights need (fw_mlp.h includes fw_types.h, fw_mlp.c fw_qmath.h,
# fw_qmath.h the sine table's declaration for its inline sine)
RUNTIME_FILES = ("include/fw_types.h", "include/fw_mlp.h", "include/fw_qmath.h",
                 "include/fw_sin_table.h", "src/fw_mlp.c")  # fmt: skip
N_BOX = 100_000  # uniform samples of the declared input box checked against the bound
N_SYNTHETIC = 8192  # calibration states drawn when no recorded states are given


def default_in_lsb(actor) -> np.ndarray:
    """The golden controller's observation LSBs (formats.OBS_LSB, SI), first n_obs entries."""
    if actor.n_obs > len(OBS_LSB):
        raise ParameterError(
            f"the actor takes {actor.n_obs} inputs; the controller's observation has "
            f"{len(OBS_LSB)}: give in_lsb"
        )
    return np.array(OBS_LSB[: actor.n_obs], dtype=np.float64)


def synthetic_states(actor, n: int, seed: int) -> np.ndarray:
    """n observations (SI) drawn from N(obs_mean, obs_scale²), seeded: the stand-in calibration
    set when no recorded states are given."""
    rng = np.random.default_rng(seed)
    mean = actor.obs_mean.double().numpy()
    scale = actor.obs_scale.double().numpy()
    return mean + scale * rng.standard_normal((n, mean.shape[0]))


def load_calibration(path: str | Path, n_obs: int) -> np.ndarray:
    """Recorded observations [N, n_obs] in SI units from a .npy file (no pickle)."""
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ParameterError(f"calibration file {path} is not a readable .npy array: {e}") from e
    if arr.ndim != 2 or arr.shape[1] != n_obs or arr.shape[0] < 1:
        raise ParameterError(f"calibration file {path}: shape {arr.shape}, expected [N, {n_obs}]")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"calibration file {path} contains NaN or infinite values")
    return arr.astype(np.float64)


def _error_stats(q, x_int) -> dict:
    from pirlhfi.export.quantize import fixed_minus_float

    d = fixed_minus_float(q, x_int)
    return {
        "n_inputs": len(x_int),
        "max_abs_error_V": float(np.max(np.abs(d))),
        "rms_error_V": float(np.sqrt(np.mean(d**2))),
    }


def box_samples(lo, hi, n: int, seed: int) -> np.ndarray:
    """int16 inputs of the box [lo, hi] (LSBs): its 2^n_in corners, then n drawn uniformly
    over the integers (seeded)."""
    lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))), dtype=np.int64)
    rand = np.random.default_rng(seed).integers(lo, hi + 1, size=(n, len(lo)))
    return np.concatenate([corners, rand]).astype(np.int16)


def box_check(q, onnx_path: Path, x_box: np.ndarray, exact: float, stated: float) -> dict:
    """The bounds against box samples: the integer reference (bit-exact with the C) vs the
    float actor in float64 within ``exact`` (the proven bound) and vs onnxruntime within
    ``stated`` (the proven bound + the ONNX check's allowance for float32); ``pass`` if both."""
    from pirlhfi.export.onnx_export import run_onnx
    from pirlhfi.export.quantize import fixed_action

    stats = _error_stats(q, x_box)
    fixed = fixed_action(q, x_box)
    ort = run_onnx(onnx_path, x_box.astype(np.float64) * np.array(q.in_lsb))
    vs_onnx = float(np.max(np.abs(fixed - ort)))
    stats["max_abs_error_vs_onnx_V"] = vs_onnx
    stats["pass"] = stats["max_abs_error_V"] <= exact and vs_onnx <= stated
    return stats


def measured_max(man: dict) -> float:
    """The largest C-vs-float error (V) an export measured: over its uniform box samples and,
    where the manifest has it, the worst-case search's end points (export/worst_case.py)."""
    f = man["fixed_vs_float"]
    checks = [f["box_samples"], f.get("worst_case_search", f["box_samples"])]
    return max(c["max_abs_error_V"] for c in checks)


def bound_over_measured(man: dict) -> float | None:
    """How far the proven C-vs-float bound (exact arithmetic, V) is above the largest error
    measured against the same float actor (``measured_max``, V): their ratio, the one
    tightness figure of an export (issue 22 item 8 asks <= 5); None when nothing was measured."""
    measured = measured_max(man)
    return man["fixed_vs_float"]["bound_exact_V"] / measured if measured > 0 else None


def bound_failure(man: dict) -> str | None:
    """Why an export's box check failed (a sampled or searched input beyond the stated bound),
    or None."""
    f = man["fixed_vs_float"]
    for name, box in (
        ("box samples", f["box_samples"]),
        ("searched inputs", f.get("worst_case_search")),
    ):
        if box is None or box["pass"]:
            continue
        return (
            f"C vs float {box['max_abs_error_V']:.3g} V (vs onnxruntime "
            f"{box['max_abs_error_vs_onnx_V']:.3g} V) on {box['n_inputs']} {name} exceeds the "
            f"proven bound {f['bound_exact_V']:.3g} V (stated vs onnxruntime {f['bound_V']:.3g} V)"
        )
    return None


def manifest(
    q, actor, src_name, src_sha, calib_name, calib, x_cal, box, onnx_check, onnx_ops, files,
    algo="",
):  # fmt: skip
    """The manifest.json content (deterministic for the same inputs: no times, no paths)."""
    from pirlhfi.export.codegen import GENERATOR, format_lines, model_sha256
    from pirlhfi.export.onnx_export import OPSET
    from pirlhfi.export.quantize import BOUND_OVER_FOUND, tanh_max_error

    m = q.model
    n_layers = len(m.sizes) - 1
    lo_si = (m.in_lo.astype(np.float64) * q.in_lsb).tolist()
    hi_si = (m.in_hi.astype(np.float64) * q.in_lsb).tolist()
    clipped = np.mean((calib < np.array(lo_si)) | (calib > np.array(hi_si)), axis=0)
    return {
        "generator": GENERATOR,
        CONTRACT_KEY: contract_dict(actor.contract),
        "source": {
            "file": src_name,
            "sha256": src_sha,
            "n_obs": actor.n_obs,
            "hidden": list(actor.hidden),
            "dv_max_V": float(actor.dv_max),
            "algo": algo,  # the training run's algorithm ("" when its actor.json does not say)
        },
        "model_sha256": model_sha256(m),
        "formats": format_lines(q),
        "input": {
            "type": "int16",
            "lsb_SI": q.in_lsb,
            "range_lsb": [m.in_lo.tolist(), m.in_hi.tolist()],
            "range_SI": [lo_si, hi_si],
            "range_source": q.box_source,
            "outside_range": "clamped to it by the firmware (fw_mlp_clamp_input)",
        },
        "output": {
            "type": "int32",
            "lsb_V": q.opts.out_lsb,
            "out_mul": m.out_mul,
            "out_shift": m.out_shift,
            "out_max": m.out_max,
        },
        "layers": [
            {
                "n_in": int(m.sizes[li]),
                "n_out": int(m.sizes[li + 1]),
                "stride": int(m.stride[li]),
                "input_q": q.act_frac[li],
                "weight_q": q.weight_frac[li],
                "output_q": q.act_frac[li + 1],
                "activation": "relu" if li < n_layers - 1 else "tanh",
                "dropped_weight_bits": q.dropped_bits[li],
            }
            for li in range(n_layers)
        ],
        "weight_scale": {"chosen": q.weight_scale, "max_error_V": q.variant_max_error},
        "tanh": {
            "input_q": q.opts.tanh_in_frac,
            "entries": len(m.tanh_table),
            "step": 2.0 ** -(q.opts.tanh_in_frac - m.tanh_frac_bits),
            "max_error": tanh_max_error(m.tanh_table, m.tanh_frac_bits, q.opts.tanh_in_frac),
        },
        "overflow_proof": [asdict(p) for p in q.proof],
        "calibration": {
            "source": calib_name,
            "n": len(calib),
            "input_min_SI": calib.min(axis=0).tolist(),
            "input_max_SI": calib.max(axis=0).tolist(),
            "input_mean_SI": calib.mean(axis=0).tolist(),
            "clipped_fraction": clipped.tolist(),
            "activation_max": q.act_max,
        },
        "activations": {
            "proven_max": [float(np.max(b)) for b in q.act_bound],
            "format_range": [32767.0 * 2.0**-f for f in q.act_frac[1:]],
            "method": f"interval propagation over {_sub_boxes(q)} sub-boxes of the input range",
        },
        "fixed_vs_float": {
            "bound_V": box["bound_V"],
            "bound_exact_V": box["bound_exact_V"],
            "bound_covers": "every int16 input inside input.range_lsb (any other input is "
            "clamped into it first): |C - onnxruntime| <= bound_V, |C - float actor in exact "
            "arithmetic| <= bound_exact_V (proven; bound_V adds onnx.bound_V for float32)",
            "bound_method": "affine arithmetic (zonotopes) per sub-box, branch and bound over at "
            f"most {q.opts.bound_boxes} sub-boxes of the input range (export/affine.py), stopped "
            f"within {BOUND_OVER_FOUND:g} x the worst-case search's maximum",
            "box_samples": box["samples"],
            "worst_case_search": box["search"],
            "calibration": _error_stats(q, x_cal),
        },
        "onnx": {
            **onnx_check,
            "exporter": "torch.onnx.export(dynamo=True)",
            "opset": OPSET,
            "ops": onnx_ops,
        },
        "files_sha256": files,
    }


def _sub_boxes(q) -> int:
    from pirlhfi.export.intervals import splits_for

    n = int(q.model.sizes[0])
    return splits_for(n, q.opts.max_sub_boxes) ** n


def export(
    source: str | Path,
    out: str | Path,
    calib: str | Path | None = None,
    in_lsb=None,
    in_range=None,
    opts=None,
    prefix: str = "actor",
    seed: int = 0,
    progress: bool = False,
) -> dict:
    """Export a checkpoint to folder ``out``; returns the manifest. See the module docstring.

    calib: recorded observations (.npy [N, n_obs], SI); default: synthetic states (seed).
    in_lsb: int16 observation LSBs (SI); default ``default_in_lsb``. in_range: declared input
    range [2, n_obs] (SI); default the calibration range widened by opts.box_margin. opts: quantize.QuantOptions (default
    QuantOptions(): the controller's output LSB).
    """
    from tqdm import tqdm

    from pirlhfi.export import codegen, quantize

    out = Path(out)
    if out.exists() and (
        not out.is_dir() or (any(out.iterdir()) and not (out / "manifest.json").is_file())
    ):
        raise ParameterError(f"{out} exists and is not an export folder; choose another --out")
    codegen.check_prefix(prefix)
    actor, src_sha = load_actor(source)
    lsb = default_in_lsb(actor) if in_lsb is None else np.asarray(in_lsb, dtype=np.float64)
    if calib is None:
        states = synthetic_states(actor, N_SYNTHETIC, seed)
        calib_name = f"synthetic: {N_SYNTHETIC} states from N(obs_mean, obs_scale^2), seed {seed}"
    else:
        states, calib_name = load_calibration(calib, actor.n_obs), Path(calib).name
    with tqdm(total=3, desc="export", disable=not progress, unit="step") as bar:
        q = quantize.quantize(actor, lsb, states, in_range, opts or quantize.QuantOptions())
        bar.update()
        algo = str(actor_meta(source).get("algo", ""))
        man = write_dir_atomic(
            out,
            lambda tmp: _write_export(
                tmp, q, actor, Path(source).name, src_sha, states, calib_name, prefix, seed, bar,
                algo,
            ),
        )  # fmt: skip
        bar.update()
    return man


def _write_export(tmp, q, actor, src_name, src_sha, states, calib_name, prefix, seed, bar, algo):
    """Write every export file into tmp; returns the manifest."""
    from pirlhfi.export import codegen, onnx_export, quantize, worst_case

    x_cal = quantize.quantize_inputs(states, np.array(q.in_lsb), q.model.in_lo, q.model.in_hi)
    onnx_path = tmp / "actor.onnx"
    onnx_export.write_onnx(actor, onnx_path)
    x_box = box_samples(q.model.in_lo, q.model.in_hi, N_BOX, seed + 1)
    obs_check = np.concatenate([x_cal, x_box]).astype(np.float64) * np.array(q.in_lsb)
    onnx_check = onnx_export.compare_with_torch(actor, onnx_path, obs_check)
    if not onnx_check["pass"]:
        raise ModelFileError(
            f"onnxruntime differs from torch by {onnx_check['max_abs_error_V']:.3g} V "
            f"(bound {onnx_check['bound_V']:.3g} V)"
        )
    ops = [n.op_type for n in onnx_export.load_checked(onnx_path, actor.n_obs).graph.node]
    x_worst, e_worst = worst_case.worst_inputs(q, x_box, seed + 2)
    exact = quantize.error_bound(q, float(e_worst.max()))
    stated = exact + onnx_check["bound_V"]
    samples = box_check(q, onnx_path, x_box, exact, stated)
    samples["seed"] = seed + 1
    search = box_check(q, onnx_path, x_worst, exact, stated)
    search["seed"] = seed + 2
    box = {"bound_V": stated, "bound_exact_V": exact, "samples": samples, "search": search}
    bar.update()
    made = (
        f"weight scales {q.weight_scale}; calibration {calib_name} (N = {len(states)}); "
        f"out_lsb {q.opts.out_lsb!r} V; input range {q.box_source}"
    )
    texts = codegen.generate(q, prefix, src_sha, made)
    fw = resources.files("pirlhfi.firmware_c")
    for rel in RUNTIME_FILES:
        texts[Path(rel).name] = (fw / rel).read_text(encoding="utf-8")
    for name, text in sorted(texts.items()):
        write_text_atomic(tmp / name, text)
    write_bytes_atomic(tmp / MODEL_FILE, model_bytes(q.model, q.opts.out_lsb, actor.contract))
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(tmp.iterdir())}
    man = manifest(
        q, actor, src_name, src_sha, calib_name, states, x_cal, box, onnx_check, ops, files,
        algo,
    )  # fmt: skip
    # no command in the manifest: the same model exported to two folders gives the same bytes
    path = tmp / "manifest.json"
    return write_result_json(path, man, "export", sort_keys=True, with_command=False)
