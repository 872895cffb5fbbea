"""Rectifying a raw pair (`--rectify CALIB`): undistort both views and turn them onto one image
plane with horizontal epipolar lines, as ROS's stereo_image_proc does for its users.

OpenCV rigs (R, T) are rectified by `cv2.stereoRectify` with CALIB_ZERO_DISPARITY (both
principal points at the same x, so a point at infinity has disparity 0) and `alpha` (0: only
valid pixels, zoomed in; 1: every raw pixel kept, black borders); ROS and KITTI rigs bring their
own rectification.  The maps (`cv2.initUndistortRectifyMap`) are computed once per frame size;
a rig that is already rectified (maps within 1e-3 px of the identity) is not resampled.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stereo_cli.cameras.calibration import Calibration, CalibrationError, from_projections
from stereo_cli.cameras.rig import RawRig, Rectification

IDENTITY_TOLERANCE_PX = 1e-3


def rectification_of(rig: RawRig, size: tuple[int, int], alpha: float = 0.0) -> Rectification:
    """The rig's rectification for raw frames of `size` (width, height): the one its file
    gives, else cv2.stereoRectify's (zero disparity at infinity, `alpha` as OpenCV's)."""
    if rig.rectification is not None:
        return rig.rectification
    left_rotation, right_rotation, left_projection, right_projection, *_ = cv2.stereoRectify(
        rig.left_intrinsics, rig.left_distortion, rig.right_intrinsics, rig.right_distortion,
        size, rig.rotation, rig.translation.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=alpha)
    return Rectification(left_rotation, right_rotation, left_projection, right_projection, size)


def rectified_calibration(rectification: Rectification, source: str) -> Calibration:
    """The rectified pair's calibration (f, B, cx, cy, doffs) from its two projections;
    CalibrationError for a vertical rig or views given the wrong way round."""
    left, right = rectification.left_projection, rectification.right_projection
    horizontal, vertical = left[0, 3] - right[0, 3], left[1, 3] - right[1, 3]
    if abs(vertical) > abs(horizontal):
        raise CalibrationError(f"calibration ({source}): the cameras lie one above the other; "
                               "only side-by-side rigs are matched")
    if horizontal < 0:
        raise CalibrationError(f"calibration ({source}): its right camera is left of its left "
                               "camera; swap the two views")
    return from_projections(left, right, f"{source}, rectified", rectification.size)


def undistort_rectify_map(intrinsics: np.ndarray, distortion: np.ndarray, rotation: np.ndarray,
                          projection: np.ndarray, size: tuple[int, int]
                          ) -> tuple[np.ndarray, np.ndarray] | None:
    """(map_x, map_y) (H, W) float32 raw px for each rectified pixel, or None where they are
    the identity (then the view is left as it is)."""
    distortion = distortion if distortion.size else np.zeros(5)
    map_x, map_y = cv2.initUndistortRectifyMap(intrinsics, distortion, rotation, projection,
                                               size, cv2.CV_32FC1)
    rows, columns = np.mgrid[0:size[1], 0:size[0]]
    if map_x.shape == columns.shape and \
            np.abs(map_x - columns).max() < IDENTITY_TOLERANCE_PX and \
            np.abs(map_y - rows).max() < IDENTITY_TOLERANCE_PX:
        return None
    return map_x, map_y


@dataclass(frozen=True)
class RectifyingMaps:
    """The maps of both views for one raw frame size (None: that view is left as it is)."""
    left: tuple[np.ndarray, np.ndarray] | None
    right: tuple[np.ndarray, np.ndarray] | None
    rectification: Rectification


class Rectifier:
    """Rectifies the raw pairs of one rig; its maps are made once per frame size.  Its
    rectified projection gives depth its geometry (`gives_calibration`)."""
    gives_calibration = True

    def __init__(self, rig: RawRig, alpha: float = 0.0):
        self.rig, self.alpha = rig, alpha
        self.made: dict[tuple[int, int], RectifyingMaps] = {}

    def maps(self, width: int, height: int) -> RectifyingMaps:
        """The maps for raw frames of width x height; CalibrationError where the file is
        for frames of another size, or the rig cannot be matched once rectified."""
        if (width, height) not in self.made:
            self.rig.check_size(width, height)
            rectification = rectification_of(self.rig, (width, height), self.alpha)
            rectified_calibration(rectification, self.rig.source)  # refuses what cannot run
            self.made[width, height] = RectifyingMaps(
                undistort_rectify_map(self.rig.left_intrinsics, self.rig.left_distortion,
                                      rectification.left_rotation,
                                      rectification.left_projection, rectification.size),
                undistort_rectify_map(self.rig.right_intrinsics, self.rig.right_distortion,
                                      rectification.right_rotation,
                                      rectification.right_projection, rectification.size),
                rectification)
        return self.made[width, height]

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rectified views (H', W'[, 3]) float32 of a raw pair (H, W[, 3]) float32 (grey
        or colour); pixels that no raw pixel reaches are 0."""
        if left.shape != right.shape:
            raise CalibrationError(f"the raw views differ in size: {left.shape[1]}x"
                                   f"{left.shape[0]} and {right.shape[1]}x{right.shape[0]}")
        maps = self.maps(left.shape[1], left.shape[0])
        return remapped(left, maps.left), remapped(right, maps.right)

    def calibration(self, width: int, height: int) -> Calibration:
        """The rectified pair's calibration, for raw frames of width x height."""
        return rectified_calibration(self.maps(width, height).rectification, self.rig.source)

    def calibration_of_rectified(self, width: int, height: int) -> Calibration:
        """The calibration of the rectified views of width x height that rectify() made
        (raw frames of that size when it made none)."""
        for raw_size, maps in self.made.items():
            if maps.rectification.size == (width, height):
                return self.calibration(*raw_size)
        return self.calibration(width, height)


def remapped(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """`image` resampled (bilinear) at the raw positions `maps` gives; itself for None."""
    if maps is None:
        return image
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
