"""The one record every data source produces."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StereoSample:
    """left, right: (H, W, 3) float32 RGB 0..255; disparity_px: (H, W) float32, NaN = no GT;
    non_occluded: (H, W) bool or None (pixels visible in both views)."""

    left: np.ndarray
    right: np.ndarray
    disparity_px: np.ndarray
    non_occluded: np.ndarray | None = None
