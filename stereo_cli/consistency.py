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


def sample_at_match(right_map: np.ndarray, left_px: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(right_map sampled linearly at x - d_left(x) for every left pixel, mask of the left
    pixels whose x - d_left(x) falls outside the right image; those read the nearest edge
    column).  right_map: (H, W) or (H, W, C)."""
    height, width = left_px.shape
    # Equivalent mutants: without dtype, x - d is float all the same (d is float).
    target = np.arange(width, dtype=np.float64)[None, :] - left_px  # pragma: no mutate
    outside = (target < 0) | (target > width - 1)
    clipped = np.clip(target, 0, width - 1)
    low = np.floor(clipped).astype(np.int64)
    high = np.minimum(low + 1, width - 1)
    weight = clipped - low
    if right_map.ndim == 3:
        weight = weight[:, :, None]
    rows = np.arange(height)[:, None]
    return (1 - weight) * right_map[rows, low] + weight * right_map[rows, high], outside


def disagreement(left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """|d_left(x) - d_right(x - d_left(x))| per left pixel, the right map sampled linearly;
    +inf where x - d_left(x) falls outside the right image."""
    sampled, outside = sample_at_match(right_px, left_px)
    return np.where(outside, np.inf, np.abs(left_px - sampled))


def reconstruction_error(left_grey: np.ndarray, right_grey: np.ndarray, left_px: np.ndarray
                         ) -> np.ndarray:
    """|left(x) - right(x - d_left(x))| per left pixel (grey levels, the right image sampled
    linearly): how well the disparity rebuilds the left view from the right one; +inf where
    the match falls outside the right image."""
    sampled, outside = sample_at_match(right_grey, left_px)
    return np.where(outside, np.inf, np.abs(left_grey - sampled))


def consistent_disparity(left_px: np.ndarray, right_px: np.ndarray,
                         tolerance_px: float = 1.0) -> np.ndarray:
    """The left map where the two views agree within tolerance_px; elsewhere the devkit's
    background interpolation (a gap takes the smaller of the disparities around it)."""
    # Equivalent mutant: None for NaN (interpolate_background reads the map as float64).
    agreed = np.where(disagreement(left_px, right_px) <= tolerance_px,
                      left_px, np.nan)  # pragma: no mutate
    filled = interpolate_background(agreed)
    return np.where(np.isfinite(filled), filled, left_px).astype(np.float32)


def left_right_checked(match: Matcher, left: np.ndarray, right: np.ndarray,
                       tolerance_px: float = 1.0) -> np.ndarray:
    """Run the matcher on both views and keep what they agree on (twice the matcher's time)."""
    return consistent_disparity(match(left, right), right_view_disparity(match, left, right),
                                tolerance_px)
