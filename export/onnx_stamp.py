"""Every ONNX graph we build names its versions: opset `GRAPH_OPSET`, IR `GRAPH_IR_VERSION`.

onnx's `helper.make_model` otherwise stamps the newest versions the installed onnx knows
(onnx 1.24: opset 29, IR 14), which older onnxruntime and OpenVINO releases refuse to load.
"""
from __future__ import annotations

from stereo_cli.network.graph_versions import GRAPH_IR_VERSION, GRAPH_OPSET


def stamped(model):
    """`model` (an onnx ModelProto) with its default domain at GRAPH_OPSET and its IR version
    at GRAPH_IR_VERSION; returned for chaining.  (Unchecked: a hand-made graph may leave its
    outputs' shapes open, which onnx's checker refuses and the engines take.)"""
    import onnx

    for entry in model.opset_import:
        if entry.domain in ("", "ai.onnx"):
            entry.version = GRAPH_OPSET
    if not any(entry.domain in ("", "ai.onnx") for entry in model.opset_import):
        model.opset_import.append(onnx.helper.make_opsetid("", GRAPH_OPSET))
    model.ir_version = GRAPH_IR_VERSION
    return model


def stamped_model(graph):
    """A ModelProto of the GraphProto `graph`, stamped with our versions."""
    from onnx import helper

    return stamped(helper.make_model(graph))
