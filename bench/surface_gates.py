"""The surface step's fifth A/B's candidates (issue 46): in a region that its plane holds,
the pixels the plane would move by more than INLIER_PX take it only where, over those
pixels, the plane rebuilds the left view from the right one at least as well as the fused
map does (a data term, as SPS-Stereo's energy has beside its planes); the rest of the region
takes the plane as the `all` step does.  bench/surfaces.py has the rule and runs them.

The matching costs are the confidence's own (stereo_cli/confidence/features.py), each
averaged over its small window: `photo`, the grey-level reconstruction error (log, less the
texture term, which is the same for both maps); `census`, the Hamming distance of 3x3 census
codes, which gains and gamma between the views do not change.
"""
from __future__ import annotations

import cv2
import numpy as np

from stereo_cli.confidence.features import census_cost, photometric_error
from stereo_cli.methods.surfaces import INLIER_PX, plane_disparity, plane_fits, regions_held

GATE_COSTS = ("photo", "census")


def matching_cost(left_grey: np.ndarray, right_grey: np.ndarray, disparity_px: np.ndarray,
                  cost: str) -> np.ndarray:
    """(H, W) float32: the `cost` (GATE_COSTS) of matching each left pixel at disparity_px."""
    if cost == "photo":
        return photometric_error(left_grey, right_grey, disparity_px)[0]
    if cost == "census":
        return census_cost(left_grey, right_grey, disparity_px)
    raise ValueError(f"{cost}: the costs are {', '.join(GATE_COSTS)}")


def region_means(labels: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """(count,) float64: the mean of values (H, W) over each label's pixels (0: none)."""
    sums = np.bincount(labels.ravel(), values.ravel().astype(np.float64), count)
    return sums / np.maximum(np.bincount(labels.ravel(), None, count), 1)


def rebuilds_no_worse(labels: np.ndarray, plane_cost: np.ndarray, fused_cost: np.ndarray,
                      count: int) -> np.ndarray:
    """(count,) bool: the labels whose mean plane_cost is at most their mean fused_cost."""
    return region_means(labels, plane_cost, count) <= region_means(labels, fused_cost, count)


def gated_planes_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                       left_rgb: np.ndarray, right_rgb: np.ndarray, cost: str) -> np.ndarray:
    """surfaces.surfaces_taken's fit and `all` switch; of a held region, the pixels the plane
    moves by more than INLIER_PX take it only where the plane's `cost` over them is no higher
    than the fused map's (rebuilds_no_worse)."""
    planes, fitted = plane_fits(labels, fused_px, kept)
    plane_px = plane_disparity(labels, planes)
    held = regions_held(labels, plane_px, fitted, fused_px)
    plane_px = np.maximum(plane_px, 0)  # as surfaces_taken takes it
    left_grey = cv2.cvtColor(np.asarray(left_rgb, np.float32), cv2.COLOR_RGB2GRAY)
    right_grey = cv2.cvtColor(np.asarray(right_rgb, np.float32), cv2.COLOR_RGB2GRAY)
    moved = np.abs(plane_px - fused_px) > INLIER_PX
    moved_labels = np.where(moved, labels, 0)
    moves = held & rebuilds_no_worse(
        moved_labels, matching_cost(left_grey, right_grey, plane_px, cost),
        matching_cost(left_grey, right_grey, fused_px, cost), len(held))
    takes = held[labels] & (~moved | moves[labels])
    return np.where(takes, plane_px, fused_px).astype(np.float32)
