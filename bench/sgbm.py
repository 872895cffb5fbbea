"""The OpenCV SGBM reference of the issues, holes filled as the KITTI devkit fills them."""
from __future__ import annotations

import cv2
import numpy as np

from stereo_cli.metrics import interpolate_background


def sgbm_matcher(num_disparities: int = 80, block_size: int = 5, channels: int = 3):
    """StereoSGBM with the issue's parameters (3-way mode)."""
    area = channels * block_size * block_size
    return cv2.StereoSGBM_create(minDisparity=0, numDisparities=num_disparities,
                                 blockSize=block_size, P1=8 * area, P2=32 * area,
                                 disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def sgbm_raw(matcher, left_u8: np.ndarray, right_u8: np.ndarray) -> np.ndarray:
    """(H, W) float32 px with NaN where SGBM gives no match."""
    fixed_point = matcher.compute(left_u8, right_u8)  # int16, disparity * 16
    disparity = fixed_point.astype(np.float32) / 16.0
    disparity[fixed_point < 0] = np.nan
    return disparity


def sgbm_filled(left_u8: np.ndarray, right_u8: np.ndarray, num_disparities: int = 80
                ) -> np.ndarray:
    """SGBM disparity with the devkit's background interpolation applied."""
    matcher = sgbm_matcher(num_disparities, channels=1 if left_u8.ndim == 2 else 3)
    return interpolate_background(sgbm_raw(matcher, left_u8, right_u8)).astype(np.float32)
