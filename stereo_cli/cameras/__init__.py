"""Cameras as they come, turned into the rectified pair a method runs on: one frame holding
both views (`frames`), a raw pair and its calibration (`rig`, `rectify`), a video (`video`);
a rig calibrated from views of a board (`boards`, `rig_calibration`,
`rig_files`: `stereo-disp calibrate`, whose views runs/calibration_inputs.py gathers); and what a rectified pair's calibration gives: depth
and point clouds (`calibration`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_cli.cameras.boards import Board
from stereo_cli.cameras.calibration import Calibration
from stereo_cli.cameras.frames import FRAME_LAYOUTS, split_frame
from stereo_cli.cameras.rectify import Rectifier
from stereo_cli.cameras.rig import RawRig, read_rig
from stereo_cli.cameras.rig_calibration import CalibrationReport, calibrate
from stereo_cli.errors import InputError

__all__ = ["Board", "CalibrationReport", "Camera", "FRAME_LAYOUTS", "RawRig", "Rectifier",
           "calibrate", "read_rig", "split_frame"]


@dataclass(frozen=True)
class Camera:
    """How a command's inputs become a rectified pair: `frame_layout` ('sbs', 'top-bottom'
    or None: two images) and `rectifier` (None: the views are rectified already)."""
    frame_layout: str | None = None
    rectifier: Rectifier | None = None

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
               rectify_alpha: float = 0.0) -> Camera:
    """The Camera of a command's --sbs / --top-bottom, --rectify CALIB and --rectify-alpha;
    CalibrationError for a calibration that cannot be read."""
    rectifier = Rectifier(read_rig(rectify_path), rectify_alpha) if rectify_path else None
    return Camera(frame_layout, rectifier)
