"""The OpenCV SGBM reference of the issues (80 disparities, a 5 px block, speckle window 100,
whatever the pair; three channels even for a grey pair), holes filled as the KITTI devkit
fills them.  The product's own SGBM, with its parameters and range fitted to each pair, is
stereo_cli.methods.classical; both run through its `matches_with`."""
from __future__ import annotations

import numpy as np

from stereo_cli.methods.classical import (MODES, ClassicalMatches, SgbmParameters, SgbmSetting,
                                          matcher_for, matches_with)

REFERENCE_DISPARITIES = 80
# the issues' reference: 3-way, 5 px block, P1/P2 8/32 C b^2, uniqueness 10, speckle 100 px
REFERENCE = SgbmSetting(5, "3-way", 8, 32, 10, 100)


def sgbm_matcher(num_disparities: int = REFERENCE_DISPARITIES, block_size: int = 5,
                 channels: int = 3):
    """StereoSGBM with the issues' fixed parameters (3-way mode)."""
    return matcher_for(SgbmParameters(num_disparities, block_size, channels,
                                      REFERENCE.speckle_window_px, REFERENCE))


def reference_matches(left: np.ndarray, right: np.ndarray,
                      num_disparities: int = REFERENCE_DISPARITIES) -> ClassicalMatches:
    """The reference SGBM on a pair of (H, W, 3) RGB 0..255 (or (H, W) grey) images."""
    return fixed_matches(REFERENCE, left, right, num_disparities)


def sgbm_filled(left: np.ndarray, right: np.ndarray,
                num_disparities: int = REFERENCE_DISPARITIES) -> np.ndarray:
    """The reference SGBM's disparity with the devkit's background interpolation applied."""
    return reference_matches(left, right, num_disparities).filled()


def reference_kept(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels the reference SGBM keeps (its left-right check and filters)."""
    return reference_matches(left, right).kept


# "SGBM at its best" (issue 33): the grid of OpenCV SGBM's settings that the best-of row of
# bench.accuracy searches on each evaluation pair with that pair's own ground truth.  An
# oracle: no user can tune this way, which is why it is the honest anchor.
GRID_BLOCKS = (3, 5, 7)
GRID_MODES = tuple(MODES)
GRID_SMOOTHNESS = ((4, 16), (8, 32), (16, 64))  # (P1, P2) = factor x channels x block^2
GRID_UNIQUENESS = (5, 10, 15)
GRID_SPECKLE = (0, 100)  # window, px (0: no speckle filter)


def fixed_matches(setting: SgbmSetting, left: np.ndarray, right: np.ndarray,
                  num_disparities: int = REFERENCE_DISPARITIES) -> ClassicalMatches:
    """SGBM in this setting, its block and speckle window as they are whatever the image,
    on a pair of (H, W, 3) RGB 0..255 images, as the reference takes them (truncated to
    uint8, not rounded, as the issues' numbers were made)."""
    left_u8, right_u8 = (np.clip(v, 0, 255).astype(np.uint8) for v in (left, right))
    channels = 1 if left_u8.ndim == 2 else left_u8.shape[2]
    return matches_with(left_u8, right_u8, SgbmParameters(
        num_disparities, setting.block_px, channels, setting.speckle_window_px, setting))


SGBM_GRID = tuple(SgbmSetting(block, mode, p1, p2, uniqueness, speckle)
                  for block in GRID_BLOCKS for mode in GRID_MODES
                  for p1, p2 in GRID_SMOOTHNESS for uniqueness in GRID_UNIQUENESS
                  for speckle in GRID_SPECKLE)


def grid_scores(left: np.ndarray, right: np.ndarray, truth: np.ndarray,
                grid=SGBM_GRID) -> list[tuple[SgbmSetting, dict[str, float], np.ndarray]]:
    """(setting, its scores (endpoint_metrics at 1, 2, 3 px), its filled estimate) for every
    setting of the grid on one pair with ground truth."""
    from stereo_cli.metrics import endpoint_metrics

    rows = []
    for setting in grid:
        estimate = fixed_matches(setting, left, right).filled()
        rows.append((setting, endpoint_metrics(estimate, truth, (1, 2, 3)), estimate))
    return rows


def best_of_grid(rows) -> tuple[dict[str, float], dict[str, SgbmSetting]]:
    """({metric: its lowest value over the grid}, {metric: the setting that reaches it}):
    each metric picked on its own, SGBM at its best on each."""
    best, chosen = {}, {}
    for metric in rows[0][1]:
        setting, scores, _ = min(rows, key=lambda row: row[1][metric])
        best[metric], chosen[metric] = scores[metric], setting
    return best, chosen
