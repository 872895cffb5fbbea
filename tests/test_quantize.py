"""INT8 graphs: made from an exported graph, loadable by the CLI's session, close to fp32."""
import numpy as np
import onnx

from export.quantize import calibration_feeds, quantize_graph
from stereo_cli.network.session import StereoModel


def test_int8_graph_quantises_convolutions_only_and_stays_close(exported_graphs, tmp_path):
    feeds = calibration_feeds(count_synthetic=2, size_hw=(64, 128))
    target = quantize_graph(exported_graphs[1], tmp_path / "i1-int8.onnx", feeds)
    graph = onnx.load(str(target))
    ops = {node.op_type for node in graph.graph.node}
    assert "DequantizeLinear" in ops and "GridSample" not in ops
    producer = {out: node.op_type for node in graph.graph.node for out in node.output}
    def weight_source(op_type):
        return [producer.get(node.input[1], "initializer") for node in graph.graph.node
                if node.op_type == op_type]
    assert set(weight_source("Conv")) == {"DequantizeLinear"}  # int8 weights
    assert weight_source("ConvTranspose")  # the one-hot interleaves stay float
    assert "DequantizeLinear" not in weight_source("ConvTranspose")
    fp32, int8 = StereoModel(exported_graphs[1]), StereoModel(target)
    assert int8.precision == "int8" and fp32.precision == "fp32"
    assert int8.iterations == 1  # the metadata came along
    rng = np.random.default_rng(0)
    left = (rng.random((64, 128, 3)) * 255).astype(np.float32)
    right = np.roll(left, -5, axis=1)
    a, b = fp32.run(left, right), int8.run(left, right)
    assert a.shape == b.shape == (64, 128)
    assert np.abs(a - b).mean() < 0.05 * max(1.0, float(np.abs(a).mean()))
