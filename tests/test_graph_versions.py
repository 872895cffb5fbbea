"""stereo_cli/network/graph_versions.py and export/onnx_stamp.py: a graph's versions read
without onnx, every graph we build stamped with what the supported engines load, and a graph
newer than the engine reported with the upgrade it needs."""
import io

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper

from export.onnx_stamp import stamped, stamped_model
from export.quantize import calibration_feeds, quantize_graph
from stereo_cli.network.graph_versions import (GRAPH_IR_VERSION, GRAPH_OPSET, NotAGraph,
                                               refusal, versions_of, versions_of_file)
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT
from tests.test_cli import run

# By hand, protobuf's wire format: tag = field number << 3 | wire type.
IR_8 = bytes([0x08, 0x08])  # field 1 (ir_version), varint 8
GRAPH_SKIPPED = bytes([0x3A, 0x03, 0xFF, 0xFF, 0xFF])  # field 7 (graph), 3 bytes
DEFAULT_17 = bytes([0x42, 0x02, 0x10, 0x11])  # field 8 (opset_import) {version: 17}
ML_3 = bytes([0x42, 0x0E, 0x0A, 0x0A]) + b"ai.onnx.ml" + bytes([0x10, 0x03])
IR_300 = bytes([0x08, 0xAC, 0x02])  # 300 = 0b10_0101100: 0xAC, 0x02


def identity_graph():
    return helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                             [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                             [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])


def test_versions_read_by_hand_from_the_wire_format():
    found = versions_of(io.BytesIO(IR_8 + GRAPH_SKIPPED + DEFAULT_17 + ML_3))
    assert found.ir_version == 8 and found.opsets == {"": 17, "ai.onnx.ml": 3}
    assert found.opset == 17
    assert versions_of(io.BytesIO(IR_300)).ir_version == 300
    assert versions_of(io.BytesIO(IR_8)).opset == 0  # names no operator set


@pytest.mark.parametrize("data", [
    b"",  # nothing
    DEFAULT_17,  # no IR version
    IR_8 + GRAPH_SKIPPED[:-1],  # a field cut short
    IR_8 + bytes([0x0B]),  # wire type 3 (a group)
    IR_8 + bytes([0x08, 0x80]),  # a varint cut short
    bytes([0x00, 0x01]),  # field number 0
])
def test_what_is_not_a_model_is_refused(data):
    with pytest.raises(NotAGraph):
        versions_of(io.BytesIO(data))


def test_versions_agree_with_onnx_on_every_shipped_graph_and_they_load_everywhere():
    shipped = sorted((REPO / "models").glob("*.onnx"))
    assert shipped
    for path in shipped:
        ours = versions_of_file(path)
        theirs = onnx.load(str(path), load_external_data=False)
        assert ours.ir_version == theirs.ir_version == GRAPH_IR_VERSION
        assert ours.opsets == {entry.domain: entry.version for entry in theirs.opset_import}
        assert ours.opset == GRAPH_OPSET


def test_a_file_that_is_not_onnx_has_no_versions(tmp_path):
    (tmp_path / "notes.onnx").write_text("hello, this is text")
    assert versions_of_file(tmp_path / "notes.onnx") is None
    assert versions_of_file(tmp_path / "missing.onnx") is None


def test_hand_made_graphs_are_stamped_whatever_onnx_defaults_to(tmp_path):
    model = stamped_model(identity_graph())
    assert model.ir_version == GRAPH_IR_VERSION
    assert [(e.domain, e.version) for e in model.opset_import] == [("", GRAPH_OPSET)]
    newest = helper.make_model(identity_graph())  # the installed onnx's defaults
    assert stamped(newest).ir_version == GRAPH_IR_VERSION
    onnx.save(model, str(tmp_path / "id.onnx"))
    session = ort.InferenceSession(str(tmp_path / "id.onnx"), providers=["CPUExecutionProvider"])
    assert session.run(None, {"x": np.array([2.5], np.float32)})[0] == 2.5


def test_exported_and_quantised_graphs_are_stamped(exported_graphs, tmp_path):
    for path in exported_graphs.values():
        found = versions_of_file(path)
        assert (found.ir_version, found.opset) == (GRAPH_IR_VERSION, GRAPH_OPSET)
    feeds = calibration_feeds(count_synthetic=1, size_hw=(64, 128))
    quantised = quantize_graph(exported_graphs[1], tmp_path / "int8.onnx", feeds)
    found = versions_of_file(quantised)
    assert (found.ir_version, found.opset) == (GRAPH_IR_VERSION, GRAPH_OPSET)


def newer_graph(path, ir_version=99, opset=99):
    model = helper.make_model(identity_graph())
    model.ir_version, model.opset_import[0].version = ir_version, opset
    onnx.save(model, str(path))
    return path


def test_refusal_names_the_versions_and_the_upgrade_only_for_a_newer_graph(tmp_path):
    newer = newer_graph(tmp_path / "newer.onnx")
    line = refusal(newer, "onnxruntime", "1.17.0", "Unsupported model IR version: 99")
    assert "opset 99, IR version 99" in line and "installed 1.17.0" in line
    assert "pip install -U onnxruntime" in line
    # the engine complained of something else, or the graph is no newer than ours
    assert refusal(newer, "onnxruntime", "1.17.0", "Protobuf parsing failed") is None
    ours = tmp_path / "ours.onnx"
    onnx.save(stamped_model(identity_graph()), str(ours))
    assert refusal(ours, "onnxruntime", "1.17.0", "opset 17 is fine") is None
    (tmp_path / "text.onnx").write_text("not a graph")
    assert refusal(tmp_path / "text.onnx", "onnxruntime", "1.17.0", "opset") is None


def test_the_command_says_which_upgrade_loads_a_newer_graph(tmp_path):
    newer = newer_graph(tmp_path / "newer.onnx")
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--model", newer, "--runtime", "onnxruntime",
                  "-o", tmp_path / "d.png"])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert f"newer onnxruntime than the installed {ort.__version__}" in lines[0]
    assert "opset 99" in lines[0] and "pip install -U onnxruntime" in lines[0]
    assert not (tmp_path / "d.png").exists()


def test_openvino_reports_a_graph_of_another_shape_as_not_ours(tmp_path):
    path = tmp_path / "id.onnx"
    onnx.save(stamped_model(identity_graph()), str(path))
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--model", path, "--runtime", "openvino",
                  "-o", tmp_path / "d.png"])
    assert result.exit_code == 1 and "not a stereo-disp model" in result.output, result.output
