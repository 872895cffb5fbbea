"""Static INT8 quantisation (QDQ, per channel) of an exported graph, calibrated on pairs.

    python -m export.quantize models/iresnet-eighth-i2.onnx [--real ../shared/data/oakd]

Only convolutions are quantised (where the time goes and where VNNI helps); correlation,
warping, the disparity arithmetic and the one-hot transposed convolutions that interleave the
sub-pixel outputs (export/deploy.py: exact copies, nothing to gain) stay in float.
Calibration pairs: synthetic scenes plus any real pairs found in --real folders.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from export.onnx_stamp import stamped
from export.data.synthetic import CALIBRATION_SEED_OFFSET, SceneConfig, render_scene
from stereo_cli.io.files import read_image_rgb
from stereo_cli.runs.pairs import find_pairs
from stereo_cli.network.session import to_nchw


def calibration_feeds(count_synthetic: int = 16, real_dirs: tuple[str, ...] = (),
                      size_hw: tuple[int, int] = (256, 512)) -> list[dict[str, np.ndarray]]:
    """Inputs for the calibrator: synthetic scenes and real pairs resized to `size_hw`."""
    import cv2

    height, width = size_hw
    feeds = []
    config = SceneConfig(height=height, width=width)
    for index in range(count_synthetic):
        scene = render_scene(CALIBRATION_SEED_OFFSET + index, config)
        feeds.append({"left": to_nchw(scene.left), "right": to_nchw(scene.right)})
    for folder in real_dirs:
        for pair in find_pairs(folder):
            left, right = (cv2.resize(read_image_rgb(p), (width, height),
                                      interpolation=cv2.INTER_AREA)
                           for p in (pair.left, pair.right))
            feeds.append({"left": to_nchw(left), "right": to_nchw(right)})
    return feeds


class FeedReader:
    """onnxruntime's CalibrationDataReader protocol over a list of feeds."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]):
        self.feeds = iter(feeds)

    def get_next(self):
        return next(self.feeds, None)


def quantize_graph(source: str | Path, target: str | Path,
                   feeds: list[dict[str, np.ndarray]]) -> Path:
    """Write the INT8 (QDQ, per-channel weights, asymmetric activations) version of a graph,
    keeping its metadata and marking it 'stereo_disp.precision' = int8."""
    import onnx
    from onnxruntime.quantization import (CalibrationMethod, QuantFormat, QuantType,
                                          quantize_static)

    target = Path(target)
    temporary = target.with_suffix(".tmp.onnx")
    quantize_static(str(source), str(temporary), FeedReader(feeds),
                    quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    op_types_to_quantize=["Conv"],
                    calibrate_method=CalibrationMethod.MinMax)
    graph = onnx.load(str(temporary))
    original = onnx.load(str(source), load_external_data=False)
    del graph.metadata_props[:]
    for prop in original.metadata_props:
        graph.metadata_props.add(key=prop.key, value=prop.value)
    graph.metadata_props.add(key="stereo_disp.precision", value="int8")
    onnx.save(stamped(graph), str(target))
    temporary.unlink()
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("graphs", nargs="+")
    parser.add_argument("--real", nargs="*", default=[], help="folders of real pairs")
    parser.add_argument("--synthetic", type=int, default=16)
    args = parser.parse_args()
    feeds = calibration_feeds(args.synthetic, tuple(args.real))
    for graph in args.graphs:
        target = Path(graph).with_name(Path(graph).stem + "-int8.onnx")
        quantize_graph(graph, target, feeds)
        print(f"{target}  {target.stat().st_size / 1e6:.2f} MB  ({len(feeds)} calibration pairs)")


if __name__ == "__main__":
    main()
