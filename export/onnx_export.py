"""ONNX export of the float actor and its check by onnxruntime.

Exporter: torch's dynamo exporter (``torch.onnx.export(..., dynamo=True)``), chosen explicitly:
it is the maintained path since torch 2.9 (the TorchScript one is deprecated and stops at
opset 17), it exports a dynamic batch dimension from ``dynamic_shapes`` and, with
``optimize=True``, folds each nn.Linear into one Gemm. The graph for the paper's actor is
``Sub, Div`` (normalization), ``Gemm, Relu, Gemm, Relu, Gemm``, ``Tanh, Mul`` (dv_max), opset 18.

The exporter annotates the graph, its nodes and values with ``metadata_props`` for debugging:
among them each node's Python stack trace, which holds the absolute paths of the checkout and
of the interpreter's torch. ``strip_metadata`` removes them all, so the same actor exported by
the same torch gives the same bytes in any checkout on any machine (no model semantics lives
there: onnxruntime and onnx.checker ignore it).
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from pathlib import Path

import numpy as np

from pirlhfi.sim.atomic import write_bytes_atomic
from pirlhfi.sim.errors import ModelFileError

OPSET = 18
INPUT_NAME = "obs"
OUTPUT_NAME = "dv_h"


def to_onnx_bytes(actor) -> bytes:
    """Serialized ONNX model of ``actor`` (input ``obs`` [batch, n_obs] SI, output ``dv_h`` V)."""
    import torch

    actor = actor.eval()
    example = (torch.zeros(2, actor.n_obs),)
    quiet = logging.getLogger("torch.onnx")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            prog = torch.onnx.export(
                actor,
                example,
                None,
                dynamo=True,
                opset_version=OPSET,
                input_names=[INPUT_NAME],
                output_names=[OUTPUT_NAME],
                dynamic_shapes=({0: torch.export.Dim("batch")},),
                external_data=False,
                optimize=True,
                verbose=False,
            )
    finally:
        quiet.setLevel(level)
    model = prog.model_proto
    strip_metadata(model)
    return model.SerializeToString()


def strip_metadata(model) -> None:
    """Remove every ``metadata_props`` entry of ``model`` (an onnx ModelProto) in place: the
    model's, the graph's, and those of each node, input, output, value_info and initializer."""
    g = model.graph
    for item in (model, g, *g.node, *g.input, *g.output, *g.value_info, *g.initializer):
        del item.metadata_props[:]


def write_onnx(actor, path: str | Path) -> None:
    """Export ``actor`` to ``path`` atomically."""
    write_bytes_atomic(path, to_onnx_bytes(actor))


def load_checked(path: str | Path, n_obs: int):
    """Load an ONNX file, run onnx.checker, and check its one input is [batch, n_obs] float."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"ONNX file {path} does not exist")
    try:
        model = onnx.load(str(path))
        onnx.checker.check_model(model, full_check=True)
    except Exception as e:  # onnx raises DecodeError, ValidationError, ... for a bad file
        raise ModelFileError(f"{path} is not a valid ONNX model: {e}") from e
    inputs = [i for i in model.graph.input]
    if len(inputs) != 1:
        raise ModelFileError(f"{path}: expected 1 graph input (obs), found {len(inputs)}")
    dims = inputs[0].type.tensor_type.shape.dim
    if len(dims) != 2 or dims[1].dim_value != n_obs:
        shape = [d.dim_param or d.dim_value for d in dims]
        raise ModelFileError(f"{path}: input shape {shape}, expected [batch, {n_obs}]")
    return model


def run_onnx(path: str | Path, obs: np.ndarray) -> np.ndarray:
    """onnxruntime (CPU) on obs [N, n_obs] (SI, passed as float32): ΔV_h [N, 1] in V."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = np.ascontiguousarray(obs, dtype=np.float32)
    return sess.run([OUTPUT_NAME], {INPUT_NAME: x})[0].astype(np.float64)


def compare_with_torch(actor, path: str | Path, obs: np.ndarray) -> dict:
    """onnxruntime vs torch on obs [N, n_obs] (SI): max and RMS abs error (V) and the bound.

    Bound: 1e-5 of the action range 2·dv_max.
    """
    import torch

    load_checked(path, actor.n_obs)
    x = np.ascontiguousarray(obs, dtype=np.float32)
    got = run_onnx(path, x)
    with torch.no_grad():
        want = actor.eval()(torch.from_numpy(x)).numpy()
    if got.shape != want.shape:
        raise ModelFileError(f"{path}: output shape {got.shape}, torch gives {want.shape}")
    err = np.abs(got.astype(np.float64) - want.astype(np.float64))
    bound = 1e-5 * 2.0 * float(actor.dv_max)
    max_err = float(np.max(err))
    return {
        "n_inputs": len(x),
        "max_abs_error_V": max_err,
        "rms_error_V": float(np.sqrt(np.mean(err**2))),
        "bound_V": bound,
        "pass": max_err <= bound,
    }
