"""The OpenCV SGBM reference of the issues (80 disparities, a 5 px block, speckle window 100,
whatever the pair), holes filled as the KITTI devkit fills them.  The product's own SGBM,
with its parameters and range fitted to each pair, is stereo_cli.methods.classical."""
from __future__ import annotations

import numpy as np

from stereo_cli.methods.classical import (SgbmParameters, background_filled, matcher_for,
                                          to_sgbm_image)

REFERENCE_DISPARITIES = 80


def sgbm_matcher(num_disparities: int = REFERENCE_DISPARITIES, block_size: int = 5,
                 channels: int = 3):
    """StereoSGBM with the issues' fixed parameters (3-way mode)."""
    return matcher_for(SgbmParameters(num_disparities, block_size, channels, 100))


def sgbm_raw(matcher, left_u8: np.ndarray, right_u8: np.ndarray) -> np.ndarray:
    """(H, W) float32 px with NaN where SGBM gives no match."""
    fixed_point = matcher.compute(left_u8, right_u8)  # int16, disparity * 16
    disparity = fixed_point.astype(np.float32) / 16.0
    disparity[fixed_point < 0] = np.nan
    return disparity


def sgbm_filled(left_u8: np.ndarray, right_u8: np.ndarray,
                num_disparities: int = REFERENCE_DISPARITIES) -> np.ndarray:
    """The reference SGBM's disparity with the devkit's background interpolation applied;
    left_u8, right_u8 as OpenCV reads them (RGB and BGR give the same costs)."""
    matcher = sgbm_matcher(num_disparities, channels=1 if left_u8.ndim == 2 else 3)
    return background_filled(sgbm_raw(matcher, left_u8, right_u8))


def reference_kept(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels the reference SGBM keeps (its left-right check and filters)."""
    left_u8, right_u8 = to_sgbm_image(left), to_sgbm_image(right)
    matcher = sgbm_matcher(channels=1 if left_u8.ndim == 2 else 3)
    return np.isfinite(sgbm_raw(matcher, left_u8, right_u8))
