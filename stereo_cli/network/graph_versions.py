"""Which ONNX versions a graph file is stamped with, read without the `onnx` package.

A graph names its IR version and one operator-set version per domain.  An engine older than
the graph refuses it, so every graph we build names `GRAPH_OPSET` and `GRAPH_IR_VERSION`
(what every supported onnxruntime and OpenVINO loads), and a refused graph is reported with
its versions and the upgrade that would load it.
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

# The versions every graph stereo-disp builds is stamped with (export/onnx_export.py, the
# tests' and benches' hand-made graphs): opset 17 and IR 8 load in onnxruntime >= 1.14 and
# OpenVINO >= 2023, older than the oldest versions pyproject.toml allows.
GRAPH_OPSET = 17
GRAPH_IR_VERSION = 8

# ModelProto's field numbers (onnx.proto): ir_version, opset_import; and OperatorSetIdProto's.
IR_VERSION_FIELD = 1
OPSET_IMPORT_FIELD = 8
DOMAIN_FIELD, VERSION_FIELD = 1, 2
# protobuf wire types: varint, fixed 64-bit, length-delimited, fixed 32-bit (bytes of each
# fixed one)
VARINT, FIXED64, LENGTH_DELIMITED, FIXED32 = 0, 1, 2, 5
FIXED_SIZES = {FIXED64: 8, FIXED32: 4}
# what an engine says when a graph's versions are beyond it
VERSION_COMPLAINT = re.compile(r"opset|ir version", re.IGNORECASE)


@dataclass(frozen=True)
class GraphVersions:
    ir_version: int
    opsets: dict[str, int]  # domain ('' is the default, ai.onnx) -> operator-set version

    @property
    def opset(self) -> int:
        """The default domain's operator set (0 where the graph names none)."""
        return self.opsets.get("", self.opsets.get("ai.onnx", 0))


class NotAGraph(ValueError):
    """The bytes are not a protobuf ModelProto."""


def read_varint(stream: BinaryIO) -> int | None:
    """The next base-128 varint of `stream`; None at its end (before the first byte)."""
    value, shift = 0, 0
    while True:
        byte = stream.read(1)
        if not byte:
            if shift == 0:
                return None
            raise NotAGraph("a varint cut short")
        value |= (byte[0] & 0x7F) << shift
        if byte[0] < 0x80:
            return value
        shift += 7
        if shift > 63:
            raise NotAGraph("a varint longer than 10 bytes")


def fields(stream: BinaryIO, end: int, wanted: set[int]):
    """(field number, value) for each field of the message in `stream` up to position `end`
    whose number is in `wanted`: an int for a varint, bytes for a length-delimited field;
    the rest is seeked over, so a graph's weights are never read."""
    while stream.tell() < end and (tag := read_varint(stream)) is not None:
        number, wire_type = tag >> 3, tag & 7
        if number == 0 or wire_type not in (VARINT, FIXED64, LENGTH_DELIMITED, FIXED32):
            raise NotAGraph(f"field {number} of wire type {wire_type}")
        value = FIXED_SIZES.get(wire_type) or read_varint(stream)
        if value is None:
            raise NotAGraph("a field cut short")
        if wire_type == VARINT:
            if number in wanted:
                yield number, value
            continue
        if stream.tell() + value > end:
            raise NotAGraph("a field cut short")
        if number in wanted and wire_type == LENGTH_DELIMITED:
            yield number, stream.read(value)
        else:
            stream.seek(value, 1)


def versions_of(stream: BinaryIO) -> GraphVersions:
    """The IR and operator-set versions of the ModelProto in `stream` (a binary file)."""
    ir_version, opsets = None, {}
    end = stream.seek(0, 2)
    stream.seek(0)
    for number, value in fields(stream, end, {IR_VERSION_FIELD, OPSET_IMPORT_FIELD}):
        if number == IR_VERSION_FIELD and isinstance(value, int):
            ir_version = value
        elif number == OPSET_IMPORT_FIELD and isinstance(value, bytes):
            entry = dict(fields(io.BytesIO(value), len(value), {DOMAIN_FIELD, VERSION_FIELD}))
            domain = entry.get(DOMAIN_FIELD, b"")
            opsets[domain.decode("utf-8", "replace") if isinstance(domain, bytes) else ""] = \
                int(entry.get(VERSION_FIELD, 0))
    if ir_version is None:
        raise NotAGraph("no IR version")
    return GraphVersions(ir_version, opsets)


def versions_of_file(path: str | Path) -> GraphVersions | None:
    """`versions_of` the file at `path`; None where it is not an ONNX graph we can read."""
    try:
        with open(path, "rb") as stream:
            return versions_of(stream)
    except (OSError, NotAGraph):
        return None


def refusal(path: str | Path, engine: str, engine_version: str, complaint: str) -> str | None:
    """The line for a graph `engine` refused because its versions are newer than that engine
    loads (judged from the engine's `complaint` and the file's own versions); None where the
    refusal was for another reason."""
    versions = versions_of_file(path)
    if versions is None or not VERSION_COMPLAINT.search(complaint):
        return None
    if versions.ir_version <= GRAPH_IR_VERSION and versions.opset <= GRAPH_OPSET:
        return None
    return (f"{path}: this graph needs a newer {engine} than the installed {engine_version} "
            f"(it is ONNX opset {versions.opset}, IR version {versions.ir_version}): "
            f"upgrade it with pip install -U {engine}, or export the graph at opset "
            f"{GRAPH_OPSET} (python -m export.onnx_export --opset {GRAPH_OPSET})")
