"""bench/roofline.py: MACs counted from an ONNX graph, and the roofline's bound."""
import numpy as np
import pytest

from bench.roofline import (bound_macs_per_s, conv_class, conv_macs, conv_transpose_macs,
                            counted_nodes, graph_row, matmul_macs, op_class)
from export.onnx_stamp import stamped_model


def test_conv_macs_are_outputs_times_the_kernel_volume():
    # 8 x 10 x 12 outputs, each summing 4 channels x 3 x 3 taps
    assert conv_macs((1, 8, 10, 12), (8, 4, 3, 3)) == 960 * 36


def test_conv_transpose_macs_are_inputs_times_their_scatter():
    # 4 x 5 x 6 inputs, each scattered into 2 channels x 4 x 4 outputs
    assert conv_transpose_macs((1, 4, 5, 6), (4, 2, 4, 4)) == 120 * 32


def test_matmul_macs_broadcast_the_batch():
    assert matmul_macs((2, 3, 4, 5), (5, 6)) == 2 * 3 * 4 * 5 * 6
    assert matmul_macs((1, 3, 4, 5), (2, 1, 5, 6)) == 6 * 4 * 5 * 6


def test_convolutions_are_classed_by_their_output_scale():
    assert conv_class(480, 480) == "convolution, full resolution"
    assert conv_class(480, 240) == "convolution, 1/2"
    assert conv_class(375, 96) == "convolution, 1/4"  # the padded network's 1/4 of 375
    assert conv_class(480, 60) == "convolution, 1/8"
    assert op_class("FusedConv") == "convolution" and op_class("Pad") == "padding (Pad)"
    assert op_class("LeakyRelu") == "element-wise and other"


def test_the_roofline_is_the_lower_of_peak_and_intensity_times_bandwidth():
    peak, bandwidth = 100e9, 10e9  # ridge at 10 MACs per byte
    assert bound_macs_per_s(2e9, 1e9, peak, bandwidth) == pytest.approx(20e9)  # 2 MACs/byte
    assert bound_macs_per_s(50e9, 1e9, peak, bandwidth) == peak  # 50 MACs/byte: compute bound
    assert bound_macs_per_s(1e9, 0, peak, bandwidth) == peak


def tiny_graph(path):
    """left -> Conv (4 out, 3x3, stride 2, pad 1) -> ConvTranspose (2 out, 2x2, stride 2);
    right -> MatMul by a (10, 6) matrix."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    weights = [numpy_helper.from_array(rng.standard_normal(shape).astype(np.float32), name)
               for name, shape in (("w", (4, 3, 3, 3)), ("wt", (4, 2, 2, 2)), ("m", (10, 6)))]
    nodes = [helper.make_node("Conv", ["left", "w"], ["c"], name="conv", strides=[2, 2],
                              pads=[1, 1, 1, 1], kernel_shape=[3, 3]),
             helper.make_node("ConvTranspose", ["c", "wt"], ["t"], name="deconv",
                              strides=[2, 2], kernel_shape=[2, 2]),
             helper.make_node("MatMul", ["right", "m"], ["p"], name="matmul")]
    graph = helper.make_graph(
        nodes, "tiny", [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, 8, 10])
                        for n in ("left", "right")],
        [helper.make_tensor_value_info("t", TensorProto.FLOAT, None),
         helper.make_tensor_value_info("p", TensorProto.FLOAT, None)], weights)
    model = stamped_model(graph)
    onnx.save(model, str(path))
    return path


def test_counted_nodes_read_the_shapes_of_a_run(tmp_path):
    feed = {n: np.ones((1, 3, 8, 10), np.float32) for n in ("left", "right")}
    nodes = {n["name"]: n for n in counted_nodes(str(tiny_graph(tmp_path / "t.onnx")), feed)}
    # conv: output (1, 4, 4, 5) x 3 x 3 x 3; deconv: its 80 inputs x 2 x 2 x 2;
    # matmul: 3 x 8 rows of 10 by 10 x 6
    assert nodes["conv"]["macs"] == 80 * 27 and nodes["conv"]["class"] == "convolution, 1/2"
    assert nodes["deconv"]["macs"] == 80 * 8
    assert nodes["matmul"]["macs"] == 3 * 8 * 10 * 6
    # bytes: float32 input + weight + output
    assert nodes["conv"]["bytes"] == 4 * (240 + 108 + 80)


def test_graph_rows_of_the_network_count_more_for_more_refinements(exported_graphs):
    rng = np.random.default_rng(0)
    left = (rng.random((1, 3, 64, 128)) * 255).astype(np.float32)
    feed = {"left": left, "right": np.roll(left, -4, axis=3)}
    rows = {it: graph_row(str(exported_graphs[it]), feed, threads=1, runs=1) for it in (1, 2)}
    assert rows[2]["macs"] > rows[1]["macs"] > 0
    for row in rows.values():
        assert sum(c["macs"] for c in row["classes"].values()) == row["macs"]
        assert sum(c["seconds"] for c in row["classes"].values()) == \
            pytest.approx(row["node_seconds"])
        assert "convolution, full resolution" in row["classes"]
