"""ONNX export: what the dynamo exporter emits, onnxruntime vs torch, malformed files."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import helper, numpy_helper

from pirlhfi.export import onnx_export
from pirlhfi.sim.errors import ModelFileError


@pytest.fixture(scope="module")
def exported(make_actor, tmp_path_factory):
    actor = make_actor(5, (64, 64), seed=1)
    path = tmp_path_factory.mktemp("onnx") / "actor.onnx"
    onnx_export.write_onnx(actor, path)
    return actor, path


def test_graph_has_normalization_gemms_tanh_and_scaling(exported):
    actor, path = exported
    model = onnx_export.load_checked(path, 5)
    ops = [n.op_type for n in model.graph.node]
    assert ops == ["Sub", "Div", "Gemm", "Relu", "Gemm", "Relu", "Gemm", "Tanh", "Mul"]
    assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 17
    dims = model.graph.input[0].type.tensor_type.shape.dim
    assert dims[0].dim_param and not dims[0].dim_value  # symbolic batch
    assert dims[1].dim_value == 5
    consts = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    for node in model.graph.node:
        for name in node.input:
            if name in consts and node.op_type == "Sub":
                np.testing.assert_array_equal(consts[name], actor.obs_mean.numpy())
            if name in consts and node.op_type == "Div":
                np.testing.assert_array_equal(consts[name], actor.obs_scale.numpy())
            if name in consts and node.op_type == "Mul":
                assert float(consts[name]) == pytest.approx(0.5)
    assert {"Sub", "Div", "Mul"} <= {
        n.op_type for n in model.graph.node if any(i in consts for i in n.input)
    }


def test_exported_bytes_hold_no_path_of_this_machine(exported):
    """The same actor must give the same actor.onnx in any checkout: the dynamo exporter's
    stack traces (absolute paths of the source and of torch) are stripped."""
    from pathlib import Path

    import torch

    from pirlhfi.train import networks

    data = exported[1].read_bytes()
    checkout = Path(networks.__file__).resolve().parent.parent
    for where in (checkout, Path(torch.__file__).resolve().parent):
        assert str(where).encode() not in data, f"{where} is in actor.onnx"
    model = onnx.load_from_string(data)
    g = model.graph
    items = (model, g, *g.node, *g.input, *g.output, *g.value_info, *g.initializer)
    assert not [p.key for item in items for p in item.metadata_props]


def test_onnxruntime_matches_torch_on_rollouts_and_random_inputs(exported, rollouts):
    actor, path = exported
    rng = np.random.default_rng(2)
    mean, scale = actor.obs_mean.numpy(), actor.obs_scale.numpy()
    wide = mean + scale * rng.uniform(-10, 10, size=(6000, 5))
    obs = np.concatenate([rollouts(6000, 5, seed=3), wide])
    res = onnx_export.compare_with_torch(actor, path, obs)
    assert res["n_inputs"] == 12_000
    assert res["max_abs_error_V"] <= 1e-5 * 2 * 0.5 == res["bound_V"]
    assert res["pass"]


def test_export_is_deterministic(exported):
    actor, path = exported
    assert onnx_export.to_onnx_bytes(actor) == path.read_bytes()


def test_malformed_and_mismatched_files_are_rejected(exported, tmp_path):
    _, path = exported
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a protobuf\x00\xff" * 10)
    with pytest.raises(ModelFileError, match="not a valid ONNX model"):
        onnx_export.load_checked(junk, 5)
    with pytest.raises(ModelFileError, match=r"expected \[batch, 6\]"):
        onnx_export.load_checked(path, 6)
    with pytest.raises(ModelFileError, match="does not exist"):
        onnx_export.load_checked(tmp_path / "none.onnx", 5)
    a = helper.make_tensor_value_info("a", onnx.TensorProto.FLOAT, ["batch", 5])
    b = helper.make_tensor_value_info("b", onnx.TensorProto.FLOAT, ["batch", 5])
    y = helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, ["batch", 5])
    graph = helper.make_graph([helper.make_node("Add", ["a", "b"], ["y"])], "two", [a, b], [y])
    two = tmp_path / "two.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)]), two)
    with pytest.raises(ModelFileError, match="expected 1 graph input"):
        onnx_export.load_checked(two, 5)
