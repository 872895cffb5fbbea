"""The graph variants the benches compare: the shipped fp32 graphs and INT8 versions of them
made on the fly (static QDQ per channel, `export/quantize.py`), as a user would make them,
each in the engines that can run it."""
from __future__ import annotations

import glob
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Real pairs for calibration where this checkout has them beside it (not in the repository).
REAL_CALIBRATION = ROOT.parent / "shared" / "data" / "oakd"
# The rectified OpenCV board pairs, where `python -m bench.board_pairs` has made them.
BOARD_PAIRS = ROOT / "runs" / "boards"


def shipped_graphs() -> list[str]:
    """The shipped iResNet graphs, then the SGBM refiner's."""
    return sorted(glob.glob(str(ROOT / "models" / "iresnet-*.onnx"))) + \
        sorted(glob.glob(str(ROOT / "models" / "*-refiner-*.onnx")))


def served_method(path: str | Path) -> str:
    """The method a shipped or exported graph serves, by its name (export.onnx_export)."""
    return "sgbm-refined" if "-refiner-" in Path(path).name else "iresnet"


def int8_graphs(graphs: list[str], folder: str | Path) -> list[str]:
    """INT8 versions of `graphs` written to `folder`, calibrated on 16 synthetic scenes plus the
    OAK-D pairs when present."""
    from export.quantize import calibration_feeds, quantize_graph

    real = (str(REAL_CALIBRATION),) if REAL_CALIBRATION.is_dir() else ()
    feeds = calibration_feeds(16, real)
    return [str(quantize_graph(g, Path(folder) / (Path(g).stem + "-int8.onnx"), feeds))
            for g in graphs if "int8" not in Path(g).name and served_method(g) == "iresnet"]


def installed_runtimes() -> list[str]:
    """onnxruntime, and OpenVINO where it is installed."""
    from stereo_cli.network.runtimes import openvino_installed

    return ["onnxruntime"] + (["openvino"] if openvino_installed() else [])


def graph_runtimes(graphs: list[str], runtimes: list[str]) -> list[tuple[str, str]]:
    """(graph, engine) for every graph in every engine that runs it: INT8 graphs in
    onnxruntime only (the graphs are quantised for its kernels; see load_graph)."""
    return [(g, r) for g in graphs for r in runtimes
            if not (r == "openvino" and "int8" in Path(g).name)]
