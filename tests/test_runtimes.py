"""The two engines: the same graph gives the same disparities in onnxruntime and OpenVINO."""
from pathlib import Path

import numpy as np
import pytest

from stereo_cli.network import runtimes
from stereo_cli.errors import ModelError
from stereo_cli.io.files import read_image_rgb
from stereo_cli.network.runtimes import (OnnxRuntimeGraph, cores_of, first_line, load_graph,
                                 physical_cores, resolve_runtime)
from stereo_cli.network.session import StereoModel, to_nchw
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
    with pytest.raises(ModelError) as caught:
        resolve_runtime("tensorrt")
    assert str(caught.value) == ("unknown runtime 'tensorrt'; choose one of auto, onnxruntime, "
                                 "openvino")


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


@pytest.mark.parametrize("usable, siblings, cores", [
    (8, "0,4\n", 4),   # two hyper-threads per core, listed
    (8, "0-1\n", 4),   # two, as a range
    (8, "0-3\n", 2),   # four per core
    (8, "0\n", 8),     # no hyper-threading
    (1, "0-1\n", 1),   # one CPU of a core allowed: still one core
    (8, None, 8),      # no topology file
    (8, "", 8),
    (8, "0-x\n", 8),  # unreadable: every CPU a core
    (None, "0-1\n", 1),
    (None, None, 1),
    (None, "0\n", 1),
    (8, "4-5\n", 4),    # a range away from 0 (another CPU's list)
    (8, "0-1,4-5\n", 8),  # not a form cpu0 has: every CPU a core
])
def test_physical_cores_from_the_siblings_list_by_hand(usable, siblings, cores):
    assert cores_of(usable, siblings) == cores


def test_physical_cores_reads_this_machine(monkeypatch):
    monkeypatch.setattr(runtimes.os, "sched_getaffinity", lambda pid: set(range(6)))
    siblings = runtimes.SIBLINGS_LIST
    assert siblings == Path("/sys/devices/system/cpu/cpu0/topology/thread_siblings_list")
    expected = cores_of(6, siblings.read_text() if siblings.exists() else None)
    assert physical_cores() == expected

    def only_the_siblings_list(path):
        if path != siblings:
            raise FileNotFoundError(path)
        return "0-2\n"
    monkeypatch.setattr(runtimes.Path, "read_text", only_the_siblings_list)
    assert physical_cores() == 2


def test_onnxruntime_sessions_get_our_settings():
    import onnxruntime as ort

    options = runtimes.session_options(3)
    assert options.graph_optimization_level == ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED
    assert (options.intra_op_num_threads, options.inter_op_num_threads) == (3, 1)
    assert options.log_severity_level == 3
    assert options.get_session_config_entry("session.set_denormal_as_zero") == "1"
    assert options.get_session_config_entry("session.force_spinning_stop") == "1"
    assert runtimes.session_options().intra_op_num_threads == physical_cores()


def test_openvino_compiles_in_float32_with_the_threads_asked_for():
    ov = pytest.importorskip("openvino")
    from stereo_cli.network.session import bundled_model_path

    graph = runtimes.OpenVinoGraph(bundled_model_path(1), threads=1)
    assert graph.input_names == ["left", "right"] and graph.metadata["stereo_disp.format"] == "1"
    compiled = graph.request_for((1, 3, 32, 32)).get_compiled_model()
    assert compiled.get_property("INFERENCE_PRECISION_HINT") == ov.Type.f32
    assert compiled.get_property("INFERENCE_NUM_THREADS") == 1
    assert str(compiled.get_property("PERFORMANCE_HINT")) == "LATENCY"
    assert compiled.get_property("CPU_DENORMALS_OPTIMIZATION") is True


def test_onnxruntime_graph_reads_the_metadata_and_inputs():
    from stereo_cli.network.session import bundled_model_path

    graph = OnnxRuntimeGraph(bundled_model_path(1), threads=1)
    assert graph.input_names == ["left", "right"]
    assert graph.metadata["stereo_disp.iterations"] == "1"
    left = np.zeros((1, 3, 32, 48), np.float32)
    assert graph(left, left).shape == (1, 1, 32, 48)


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
    graph = load_graph(target, "auto", threads=3)
    assert isinstance(graph, OnnxRuntimeGraph)
    assert graph.session.get_session_options().intra_op_num_threads == 3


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


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino", "auto"])
def test_load_graph_hands_the_threads_to_the_engine(runtime):
    from stereo_cli.network.session import bundled_model_path

    if runtime != "onnxruntime":
        pytest.importorskip("openvino")
    graph = load_graph(bundled_model_path(1), runtime, threads=3, pairs=100)
    if graph.name == "onnxruntime":
        assert graph.session.get_session_options().intra_op_num_threads == 3
    else:
        assert graph.config["INFERENCE_NUM_THREADS"] == 3
    assert graph.name == ("onnxruntime" if runtime == "onnxruntime" else "openvino")
