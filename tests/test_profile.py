"""bench/profile.py: per-operator time tables from both engines' profilers."""
import numpy as np
import pytest

from bench.profile import by_op_type, onnxruntime_node_times, openvino_node_times


def test_by_op_type_sums_nodes_and_sorts_slowest_first():
    times = {("a", "Conv"): 3.0, ("b", "Conv"): 4.0, ("c", "Pad"): 5.0}
    assert by_op_type(times) == [("Conv", 7.0, 2), ("Pad", 5.0, 1)]


def feed():
    rng = np.random.default_rng(0)
    left = (rng.random((1, 3, 64, 128)) * 255).astype(np.float32)
    return {"left": left, "right": np.roll(left, -4, axis=3)}


def test_onnxruntime_profile_names_the_convolutions(exported_graphs):
    times = onnxruntime_node_times(str(exported_graphs[1]), feed(), runs=2)
    assert {"Conv", "FusedConv"} & {op for _, op in times} and sum(times.values()) > 0


def test_openvino_profile_names_the_convolutions(exported_graphs):
    pytest.importorskip("openvino")
    times = openvino_node_times(str(exported_graphs[1]), feed(), runs=2)
    assert any(op.startswith("Convolution (") for _, op in times) and sum(times.values()) > 0


def test_int8_graphs_are_benched_in_onnxruntime_only():
    from bench.variants import graph_runtimes

    pairs = graph_runtimes(["a-i2.onnx", "a-i2-int8.onnx"], ["onnxruntime", "openvino"])
    assert pairs == [("a-i2.onnx", "onnxruntime"), ("a-i2.onnx", "openvino"),
                     ("a-i2-int8.onnx", "onnxruntime")]
