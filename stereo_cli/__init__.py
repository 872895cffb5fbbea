"""stereo-disp: disparity from stereo pairs on the CPU (iResNet in onnxruntime or OpenVINO,
with OpenCV's SGBM).

    from stereo_cli import predict
    disparity_px = predict("left.png", "right.png")   # (H, W) float32, pixels
    network_px = predict("left.png", "right.png", method="iresnet")
    raw_px = predict("raw_l.png", "raw_r.png", rectify="stereo.yml")  # rectified left frame
    sbs_px = predict("zed_frame.png", layout="sbs")       # one frame holding both views
    photo_px = predict("photo.mpo", rectify="auto")       # a 3D photo, rectified from itself
    disparity_px, confidence = predict("left.png", "right.png", confidence=True)  # 0..1
    calib = read_calibration("calib.txt")                 # KITTI, Middlebury, OpenCV, OAK-D
    depth_m = disparity_to_depth(disparity_px, calib)     # metres, NaN = invalid
    points_m, colours = point_cloud(disparity_px, left_rgb, calib)
    rgb = colorize(disparity_px, colormap="turbo", color_range=(0, 64))  # (H, W, 3) uint8
"""
from __future__ import annotations

import functools
import os
from dataclasses import replace
from pathlib import Path

from stereo_cli.cameras import AUTO, Camera, camera_for
from stereo_cli.cameras.calibration import (Calibration, disparity_to_depth, point_cloud,
                                            read_calibration)
from stereo_cli.colormap import colorize
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_image_rgb, to_rgb_float
from stereo_cli.methods import DEFAULT_METHOD, METHODS
from stereo_cli.methods.options import ModelOptions, cached_method
from stereo_cli.methods.quality import DEFAULT_QUALITY
from stereo_cli.network.session import DEFAULT_PRECISION, StereoModel

__all__ = ["predict", "METHODS", "StereoModel", "Calibration", "read_calibration",
           "disparity_to_depth", "point_cloud", "colorize"]


def predict(left, right=None, iterations: int | None = None, model: str | None = None,
            threads: int | None = None, max_disp: float | None = None,
            precision: str = DEFAULT_PRECISION, lr_check: bool = False,
            runtime: str = "auto", max_memory_gb: float | None = None,
            method: str = DEFAULT_METHOD, rectify=None, rectify_alpha: float = 0.0,
            layout: str | None = None, confidence: bool = False,
            min_confidence: float | None = None, views: tuple[int, int] | None = None,
            quality: str = DEFAULT_QUALITY):
    """Disparity (H, W) float32 px of a rectified pair by `method` (one of METHODS:
    'sgbm-fused', 'iresnet', 'sgbm', 'sgbm-refined'; stereo_cli.methods).

    left, right: paths, or arrays (H, W) / (H, W, 3|4) RGB(A) uint8, uint16 or float 0..255;
    with layout 'sbs' or 'top-bottom', `left` alone is one frame holding both views; a 3D
    photo (.mpo, .jps) is `left` alone (`views`: an MPO's two frames, default (0, 1)).
    rectify: a raw rig's calibration (stereo_cli.cameras.rig), to rectify the views first
    (cv2.stereoRectify's alpha: rectify_alpha), or 'auto': the rectification estimated from
    this pair (stereo_cli.cameras.auto_rectify); the result is in the rectified left view.
    A pair estimated to need more than max_memory_gb (default: 4 GB, or 3/4 of what is
    free) runs downscaled, its result scaled back.
    The runtime ('auto': OpenVINO where installed, else onnxruntime) loads the graphs once
    per (method, model, iterations, threads, precision, runtime) and reuses them.
    confidence: also return the confidence (H, W) float32 in [0, 1] (higher = more
    reliable; stereo_cli.confidence): (disparity, confidence).  min_confidence: NaN where
    the confidence is below it.  quality: sgbm-fused's setting, 'fast', 'default' or 'best'
    (stereo_cli.methods.quality).
    """
    def load(image):
        if isinstance(image, (str, os.PathLike)):
            return read_image_rgb(image)
        return to_rgb_float(image)
    if min_confidence is not None and not 0 <= min_confidence <= 1:
        raise InputError(f"min_confidence is {min_confidence}: a confidence lies in 0..1")
    options = ModelOptions(str(model) if model else None, iterations, threads, precision,
                           runtime, max_disp, lr_check,
                           int(max_memory_gb * 2 ** 30) if max_memory_gb else None, method,
                           confidence, min_confidence, quality)
    camera = camera_for(layout, AUTO, photo_views=views) if str(rectify) == AUTO else \
        replace(cached_camera(layout, rectify_key(rectify), rectify_alpha), photo_views=views)
    if isinstance(left, (str, os.PathLike)) and (right is None or
                                                 isinstance(right, (str, os.PathLike))):
        left_view, right_view = camera.read(left, right)
    else:
        left_view, right_view = camera.views(load(left), None if right is None else
                                             load(right), name="left")
    loaded = cached_method(options.for_loading())
    options.check_confidence(loaded)
    disparity, confidence_map = options.estimate(loaded, left_view, right_view)
    return (disparity, confidence_map) if confidence else disparity


def rectify_key(path) -> tuple | None:
    """(path, modification time) of a calibration, so that an edited file is read again."""
    if path is None:
        return None
    return str(path), Path(path).stat().st_mtime_ns if Path(path).exists() else None


@functools.lru_cache(maxsize=8)
def cached_camera(layout: str | None, rectify: tuple | None, alpha: float) -> Camera:
    """The Camera of predict's layout and rectify (its maps made once per frame size)."""
    return camera_for(layout, rectify[0] if rectify else None, alpha)
