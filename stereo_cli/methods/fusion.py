"""Fusion of classical matches and the network's estimate (`--method sgbm-fused`).

SGBM is pixel-precise where its left-right check keeps a match; the network is complete and
smooth but fattens foreground edges into the occlusions, which is where SGBM's holes are.  So:
SGBM where kept; in its holes, the network's estimate, but never nearer than what the
devkit's background fill of SGBM's map gives there (occluded pixels lie behind their
neighbours).  Maps are (H, W) float32 px.
"""
from __future__ import annotations

import numpy as np

from stereo_cli.methods.classical import ClassicalMatches
from stereo_cli.metrics import interpolate_background


def behind_background(network_px: np.ndarray, matches_px: np.ndarray) -> np.ndarray:
    """(H, W) float32: the network's disparity, but never nearer than the devkit's background
    fill of `matches_px` (NaN where there is no match; the network's alone where nothing
    fills)."""
    background = interpolate_background(matches_px, np.float32)  # NaN where unfillable
    # fmin: NaN -> network
    return np.fmin(np.asarray(network_px, np.float32), background, out=background)


def fused_disparity(classical: ClassicalMatches, network_px: np.ndarray) -> np.ndarray:
    """(H, W) float32: classical.disparity_px where kept; elsewhere behind_background of the
    network's disparity and the kept matches."""
    fused = behind_background(network_px, classical.disparity_px)
    np.copyto(fused, classical.disparity_px, where=classical.kept)
    return fused
