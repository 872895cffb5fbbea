"""The two engines: the same graph gives the same disparities in onnxruntime and OpenVINO."""
import numpy as np
import pytest

from stereo_cli import runtimes
from stereo_cli.errors import ModelError
from stereo_cli.io import read_image_rgb
from stereo_cli.runtimes import (OnnxRuntimeGraph, first_line, load_graph, physical_cores,
                                 resolve_runtime)
from stereo_cli.session import StereoModel, to_nchw
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def test_resolve_runtime_prefers_openvino_only_where_installed(monkeypatch):
    monkeypatch.setattr(runtimes, "openvino_installed", lambda: False)
    assert resolve_runtime("auto") == "onnxruntime"
    assert resolve_runtime("onnxruntime") == "onnxruntime"
    with pytest.raises(ModelError, match=r'pip install "stereo-disp\[openvino\]"'):
        resolve_runtime("openvino")
    monkeypatch.setattr(runtimes, "openvino_installed", lambda: True)
    assert resolve_runtime("auto") == "openvino"  # a long-lived model (the Python API)
    assert resolve_runtime("auto", pairs=runtimes.OPENVINO_MIN_PAIRS) == "openvino"
    # too few pairs to repay OpenVINO's compilation: onnxruntime, unless asked for
    assert resolve_runtime("auto", pairs=1) == "onnxruntime"
    assert resolve_runtime("openvino", pairs=1) == "openvino"
    with pytest.raises(ModelError, match="unknown runtime 'tensorrt'"):
        resolve_runtime("tensorrt")


def test_without_openvino_auto_loads_onnxruntime(exported_graphs, monkeypatch):
    monkeypatch.setattr(runtimes, "openvino_installed", lambda: False)
    model = StereoModel(exported_graphs[1])
    assert model.runtime == "onnxruntime" and "onnxruntime" in model.describe()


def test_the_single_pair_command_runs_onnxruntime_unless_told(tmp_path):
    pytest.importorskip("openvino")
    from click.testing import CliRunner

    from stereo_cli.cli import main

    def line(*extra):
        result = CliRunner().invoke(main, [str(SAMPLE_LEFT), str(SAMPLE_RIGHT), "-o",
                                           str(tmp_path / "d.png"), "--no-color", *extra])
        assert result.exit_code == 0, result.output
        return result.output
    assert "onnxruntime)" in line()
    assert "openvino)" in line("--runtime", "openvino")


def test_physical_cores_is_at_least_one():
    assert physical_cores() >= 1


def test_openvino_gives_onnxruntimes_disparities(exported_graphs):
    pytest.importorskip("openvino")
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    ort_graph = load_graph(exported_graphs[2], "onnxruntime")
    ov_graph = load_graph(exported_graphs[2], "openvino")
    assert ov_graph.name == "openvino" and ov_graph.metadata == ort_graph.metadata
    assert ov_graph.input_names == ort_graph.input_names == ["left", "right"]
    expected = ort_graph(to_nchw(left), to_nchw(right))
    actual = ov_graph(to_nchw(left), to_nchw(right))
    assert actual.shape == expected.shape == (1, 1, 480, 640) and expected.std() > 0.01
    assert np.abs(actual - expected).max() < 1e-2
    assert np.abs(actual - expected).mean() < 1e-4


def test_openvino_compiles_once_per_shape_and_keeps_the_last_few(exported_graphs):
    pytest.importorskip("openvino")
    graph = load_graph(exported_graphs[1], "openvino", threads=1)
    rng = np.random.default_rng(0)
    sizes = [(16 + 8 * k, 24) for k in range(runtimes.OPENVINO_SHAPES_KEPT + 1)]
    for height, width in sizes:
        image = rng.random((1, 3, height, width), dtype=np.float32) * 255
        assert graph(image, image).shape == (1, 1, height, width)
    assert len(graph.requests) == runtimes.OPENVINO_SHAPES_KEPT
    assert (1, 3, *sizes[0]) not in graph.requests and (1, 3, *sizes[-1]) in graph.requests
    request = graph.requests[(1, 3, *sizes[-1])]
    assert graph.request_for((1, 3, *sizes[-1])) is request  # reused, not recompiled


def test_int8_graphs_run_in_onnxruntime_under_auto(exported_graphs, tmp_path):
    pytest.importorskip("openvino")
    from export.quantize import calibration_feeds, quantize_graph

    target = quantize_graph(exported_graphs[1], tmp_path / "i1-int8.onnx",
                            calibration_feeds(count_synthetic=1, size_hw=(64, 128)))
    assert isinstance(load_graph(target, "auto"), OnnxRuntimeGraph)


def test_a_file_openvino_cannot_read_is_a_model_error(tmp_path):
    pytest.importorskip("openvino")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a graph")
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        load_graph(bad, "openvino")


def test_engine_errors_become_their_first_line_cut_to_120_characters():
    assert first_line(RuntimeError("\n  " + "x" * 200 + "\nsecond line")) == "x" * 120
    assert first_line(RuntimeError("short\nmore")) == "short"
    assert first_line(RuntimeError()) == "RuntimeError"
