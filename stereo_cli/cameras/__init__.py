"""Cameras as they come, turned into the rectified pair a method runs on: one frame holding
both views (`frames`), a 3D photo (`stereo_photos`), a raw pair and its calibration (`rig`,
`rectify`), a pair without one (`auto_rectify`, `uncalibrated`), a video (`video`);
a rig calibrated from views of a board (`boards`, `rig_calibration`,
`rig_files`: `stereo-disp calibrate`, whose views runs/calibration_inputs.py gathers); and what a rectified pair's calibration gives: depth
and point clouds (`calibration`)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_cli.cameras.auto_rectify import AutoRectifier, read_saved
from stereo_cli.cameras.boards import Board
from stereo_cli.cameras.calibration import Calibration
from stereo_cli.cameras.frames import FRAME_LAYOUTS, split_frame
from stereo_cli.cameras.rectify import Rectifier
from stereo_cli.cameras.rig import RawRig, read_rig
from stereo_cli.cameras.rig_calibration import CalibrationReport, calibrate
from stereo_cli.cameras.stereo_photos import is_stereo_photo, read_stereo_photo
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_image_rgb

AUTO = "auto"  # --rectify auto: the rectification estimated from the views themselves

__all__ = ["AUTO", "AutoRectifier", "Board", "CalibrationReport", "Camera", "FRAME_LAYOUTS",
           "RawRig", "Rectifier", "calibrate", "read_rig", "split_frame"]


@dataclass(frozen=True)
class Camera:
    """How a command's inputs become a rectified pair: `frame_layout` ('sbs', 'top-bottom'
    or None: two images), `rectifier` (a rig's Rectifier, an AutoRectifier, or None: the
    views are rectified already) and `photo_views` (the frames of an MPO to take)."""
    frame_layout: str | None = None
    rectifier: Rectifier | AutoRectifier | None = None
    photo_views: tuple[int, int] | None = None

    def read(self, left_path: str | os.PathLike, right_path: str | os.PathLike | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """The rectified (left, right) (H, W, 3) float32 of a command's input files: two
        views, one frame holding both (`frame_layout`; `right_path` None or the same file),
        or a 3D photo (.mpo, .jps)."""
        name = str(left_path)
        one_file = right_path is None or Path(right_path) == Path(left_path)
        if is_stereo_photo(left_path):
            if not one_file:
                raise InputError(f"{name}: a 3D photo holds both views; give it alone")
            if self.frame_layout:
                raise InputError(f"--{self.frame_layout}: {Path(name).name} is a 3D photo, "
                                 "which holds its views its own way")
            return self.views(*read_stereo_photo(left_path, self.photo_views), name=name)
        if self.photo_views is not None:
            raise InputError(f"--views picks the frames of an MPO 3D photo; {name} is not one")
        right_file = None if right_path is None or (self.frame_layout and one_file) \
            else right_path
        return self.views(read_image_rgb(left_path),
                          read_image_rgb(right_file) if right_file else None, name=name)

    def views(self, left: np.ndarray, right: np.ndarray | None = None, name: str = "frame"
              ) -> tuple[np.ndarray, np.ndarray]:
        """The rectified (left, right) (H, W, 3) float32 of two views, or of one frame
        (`left`; `right` None) split by the layout."""
        if self.frame_layout:
            if right is not None:
                raise InputError(f"--{self.frame_layout} takes one frame holding both views, "
                                 "not two images")
            left, right = split_frame(left, self.frame_layout, name)
        elif right is None:
            raise InputError(f"{name}: one image is one view; give the right view too, or "
                             "--sbs / --top-bottom for a frame holding both")
        if self.rectifier:
            left, right = self.rectifier.rectify(left, right)
        return left, right

    def calibration(self, width: int, height: int) -> Calibration | None:
        """The calibration of rectified views of width x height that `rectifier` made, or
        None without one."""
        return self.rectifier.calibration_of_rectified(width, height) if self.rectifier \
            else None


def camera_for(frame_layout: str | None = None, rectify_path=None,
               rectify_alpha: float = 0.0, photo_views: tuple[int, int] | None = None
               ) -> Camera:
    """The Camera of a command's --sbs / --top-bottom, --rectify (CALIB, auto, or a file
    that --save-rectification wrote), --rectify-alpha and --views; CalibrationError for a
    calibration that cannot be read."""
    rectifier = None
    if str(rectify_path) == AUTO:
        rectifier = AutoRectifier()
    elif rectify_path:
        saved = read_saved(rectify_path)
        rectifier = AutoRectifier(saved) if saved else Rectifier(read_rig(rectify_path),
                                                                 rectify_alpha)
    return Camera(frame_layout, rectifier, photo_views)
