"""Left-right consistency: keep the disparities both views agree on, refill the rest from the
background (occlusions and fattened foreground edges are where the views disagree).

Maps are (H, W) float px; a left-view disparity d maps left pixel x to right pixel x - d, a
right-view disparity d maps right pixel x to left pixel x + d.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from stereo_cli.metrics import interpolate_background

Matcher = Callable[[np.ndarray, np.ndarray], np.ndarray]


def right_view_disparity(match: Matcher, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The right view's disparity from a left-view matcher: mirrored, the right image is a
    left image whose partner is the mirrored left image."""
    mirrored = match(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))
    return np.ascontiguousarray(mirrored[:, ::-1])


def disagreement(left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """|d_left(x) - d_right(x - d_left(x))| per left pixel, the right map sampled linearly;
    +inf where x - d_left(x) falls outside the right image."""
    height, width = left_px.shape
    target = np.arange(width, dtype=np.float64)[None, :] - left_px
    outside = (target < 0) | (target > width - 1)
    clipped = np.clip(target, 0, width - 1)
    low = np.floor(clipped).astype(np.int64)
    high = np.minimum(low + 1, width - 1)
    weight = clipped - low
    rows = np.arange(height)[:, None]
    sampled = (1 - weight) * right_px[rows, low] + weight * right_px[rows, high]
    return np.where(outside, np.inf, np.abs(left_px - sampled))


def consistent_disparity(left_px: np.ndarray, right_px: np.ndarray,
                         tolerance_px: float = 1.0) -> np.ndarray:
    """The left map where the two views agree within tolerance_px; elsewhere the devkit's
    background interpolation (a gap takes the smaller of the disparities around it)."""
    agreed = np.where(disagreement(left_px, right_px) <= tolerance_px, left_px, np.nan)
    filled = interpolate_background(agreed)
    return np.where(np.isfinite(filled), filled, left_px).astype(np.float32)


def left_right_checked(match: Matcher, left: np.ndarray, right: np.ndarray,
                       tolerance_px: float = 1.0) -> np.ndarray:
    """Run the matcher on both views and keep what they agree on (twice the matcher's time)."""
    return consistent_disparity(match(left, right), right_view_disparity(match, left, right),
                                tolerance_px)
