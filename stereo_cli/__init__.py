"""stereo-disp: disparity from rectified stereo pairs on the CPU (iResNet in onnxruntime or
OpenVINO, with OpenCV's SGBM).

    from stereo_cli import predict
    disparity_px = predict("left.png", "right.png")   # (H, W) float32, pixels
    network_px = predict("left.png", "right.png", method="iresnet")
    calib = read_calibration("calib.txt")                 # KITTI, Middlebury, OpenCV, OAK-D
    depth_m = disparity_to_depth(disparity_px, calib)     # metres, NaN = invalid
    points_m, colours = point_cloud(disparity_px, left_rgb, calib)
"""
from __future__ import annotations

import os

import numpy as np

from stereo_cli.cameras.calibration import (Calibration, disparity_to_depth, point_cloud,
                                    read_calibration)
from stereo_cli.io import read_image_rgb, to_rgb_float
from stereo_cli.methods import DEFAULT_METHOD, METHODS, ModelOptions, cached_method
from stereo_cli.session import DEFAULT_PRECISION, StereoModel

__all__ = ["predict", "METHODS", "StereoModel", "Calibration", "read_calibration",
           "disparity_to_depth", "point_cloud"]


def predict(left, right, iterations: int | None = None, model: str | None = None,
            threads: int | None = None, max_disp: float | None = None,
            precision: str = DEFAULT_PRECISION, lr_check: bool = False,
            runtime: str = "auto", max_memory_gb: float | None = None,
            method: str = DEFAULT_METHOD) -> np.ndarray:
    """Disparity (H, W) float32 px of a rectified pair by `method` (one of METHODS:
    'sgbm-fused', 'iresnet', 'sgbm', 'sgbm-refined'; stereo_cli.methods).

    left, right: paths, or arrays (H, W) / (H, W, 3|4) RGB(A) uint8, uint16 or float 0..255.
    A pair estimated to need more than max_memory_gb (default: 4 GB, or 3/4 of what is
    free) runs downscaled, its result scaled back.
    The runtime ('auto': OpenVINO where installed, else onnxruntime) loads the graphs once
    per (method, model, iterations, threads, precision, runtime) and reuses them.
    """
    def load(image):
        if isinstance(image, (str, os.PathLike)):
            return read_image_rgb(image)
        return to_rgb_float(image)
    options = ModelOptions(str(model) if model else None, iterations, threads, precision,
                           runtime, max_disp, lr_check,
                           int(max_memory_gb * 2 ** 30) if max_memory_gb else None, method)
    return options.predict(cached_method(options.for_loading()), load(left), load(right))
