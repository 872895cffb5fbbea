"""The OpenCV SGBM reference of the issues (80 disparities, a 5 px block, speckle window 100,
whatever the pair; three channels even for a grey pair), holes filled as the KITTI devkit
fills them.  The product's own SGBM, with its parameters and range fitted to each pair, is
stereo_cli.methods.classical; both run through its `matches_with`."""
from __future__ import annotations

import numpy as np

from stereo_cli.methods.classical import (ClassicalMatches, SgbmParameters, matcher_for,
                                          matches_with)

REFERENCE_DISPARITIES = 80


def sgbm_matcher(num_disparities: int = REFERENCE_DISPARITIES, block_size: int = 5,
                 channels: int = 3):
    """StereoSGBM with the issues' fixed parameters (3-way mode)."""
    return matcher_for(SgbmParameters(num_disparities, block_size, channels, 100))


def reference_matches(left: np.ndarray, right: np.ndarray,
                      num_disparities: int = REFERENCE_DISPARITIES) -> ClassicalMatches:
    """The reference SGBM on a pair of (H, W, 3) RGB 0..255 (or (H, W) grey) images."""
    # truncated, not rounded, as the issues' numbers were made
    left_u8, right_u8 = (np.clip(v, 0, 255).astype(np.uint8) for v in (left, right))
    channels = 1 if left_u8.ndim == 2 else left_u8.shape[2]
    return matches_with(left_u8, right_u8,
                        SgbmParameters(num_disparities, 5, channels, 100))


def sgbm_filled(left: np.ndarray, right: np.ndarray,
                num_disparities: int = REFERENCE_DISPARITIES) -> np.ndarray:
    """The reference SGBM's disparity with the devkit's background interpolation applied."""
    return reference_matches(left, right, num_disparities).filled()


def reference_kept(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels the reference SGBM keeps (its left-right check and filters)."""
    return reference_matches(left, right).kept
