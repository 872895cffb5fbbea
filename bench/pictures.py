"""The README's pictures, made again in the default colours (turbo, with a legend).

    python -m bench.pictures [--out docs]

- motorcycle_left.jpg and motorcycle_default.png: the Middlebury motorcycle (scikit-image's,
  used only to evaluate) and the default method's disparity, the README's first picture;
- desk_color.png: the sample pair with the default method, as `stereo-disp` writes it;
- methods_motorcycle.png: the ground truth and each method in one colour scale
  (bench.accuracy.side_by_side), with SGBM at its best (bench.accuracy.sgbm_at_its_best: the
  grid's setting of lowest bad-2, picked by the motorcycle's own ground truth);
- confidence_motorcycle.png: the default's disparity beside its confidence
  (bench.confidence.plot_maps).
Every network method runs in onnxruntime with the shipped graphs.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from bench.accuracy import motorcycle, sgbm_at_its_best, side_by_side
from bench.confidence import plot_maps
from bench.sgbm import sgbm_filled
from stereo_cli.colormap import Colouring, colorize, legend_bar, robust_range
from stereo_cli.io.files import read_image_rgb, write_rgb_png
from stereo_cli.methods.options import ModelOptions

ROOT = Path(__file__).resolve().parent.parent
PICTURE_WIDTH_PX = 640


def shrunk(rgb: np.ndarray, width: int = PICTURE_WIDTH_PX) -> np.ndarray:
    height = int(round(rgb.shape[0] * width / rgb.shape[1]))
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    methods = {name: ModelOptions(method=name, runtime="onnxruntime").load()
               for name in ("sgbm-fused", "iresnet", "sgbm", "sgbm-refined")}
    left, right, truth = motorcycle()
    estimates = {name: method.predict(left.astype(np.float32), right.astype(np.float32))
                 for name, method in methods.items()}
    cv2.imwrite(str(args.out / "motorcycle_left.jpg"), shrunk(left)[:, :, ::-1],
                [cv2.IMWRITE_JPEG_QUALITY, 85])
    scale = robust_range(estimates["sgbm-fused"])
    default = shrunk(colorize(estimates["sgbm-fused"], "turbo", scale))
    write_rgb_png(args.out / "motorcycle_default.png",
                  np.vstack([default, legend_bar(default.shape[1], "turbo", scale)]))
    desk = [read_image_rgb(ROOT / "examples" / f"desk_{side}.png") for side in ("left", "right")]
    write_rgb_png(args.out / "desk_color.png",
                  Colouring(legend=True).image(methods["sgbm-fused"].predict(*desk)))
    side_by_side(truth, {"OpenCV SGBM": sgbm_filled(left, right),
                         "iresnet (i2)": estimates["iresnet"],
                         "sgbm-fused": estimates["sgbm-fused"],
                         "sgbm-refined": estimates["sgbm-refined"],
                         "SGBM at its best (oracle)":
                             sgbm_at_its_best(left, right, truth)["moto_estimate"]},
                 args.out / "methods_motorcycle.png")
    plot_maps(methods["sgbm-fused"], args.out / "confidence_motorcycle.png")
    for name in ("motorcycle_left.jpg", "motorcycle_default.png", "desk_color.png",
                 "methods_motorcycle.png", "confidence_motorcycle.png"):
        print(args.out / name)


if __name__ == "__main__":
    main()
