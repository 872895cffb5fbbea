"""The surface step's candidates that work across its regions' boundaries (issue 46; they
lost their A/Bs, docs/experiments.md): SPS-Stereo's occlusion boundaries (`occluded`: a run
of SGBM's holes between a far plane and a near one takes the far plane) and planes joined
across the grid's lines (`merged`).  bench/surfaces.py has the rules and runs them.
"""
from __future__ import annotations

import numpy as np

from bench.surface_bends import border_pairs, coupled_borders
from stereo_cli.methods.surfaces import (INLIER_PX, inlier_sums, plane_at, plane_disparity,
                                         regions_held, solved_planes)

OCCLUSION_MARGIN_PX = 2.0  # how much wider than its two sides' jump an occluded run may be


def row_neighbours(taken: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) int64 each: the column of the nearest `taken` pixel at or left of each pixel
    on its row (-1: none), and at or right of it (W: none)."""
    width = taken.shape[1]
    columns = np.arange(width)
    left_x = np.maximum.accumulate(np.where(taken, columns, -1), axis=1)
    right_x = np.minimum.accumulate(np.where(taken, columns, width)[:, ::-1], axis=1)[:, ::-1]
    return left_x, right_x


def occlusions_filled(labels: np.ndarray, planes: np.ndarray, taken: np.ndarray,
                      surfaced_px: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """The `occluded` rule's second half: surfaced_px (H, W) float32 with its occluded runs
    given the background's plane, as in SPS-Stereo's occlusion boundaries: in the left view a
    surface nearer than its neighbour hides the run of the neighbour just left of it from the
    right view.  So a run of pixels on a row that SGBM did not keep and no plane took
    (`taken`: the pixels that took their region's plane), with a taken region on each side,
    is occluded where, at each of its pixels, the left side's plane is farther than the right
    side's by more than INLIER_PX and the run is no wider than that jump plus
    OCCLUSION_MARGIN_PX; it takes the left (background) side's plane."""
    height, width = labels.shape
    left_x, right_x = row_neighbours(taken)
    rows = np.arange(height)[:, None]
    x = np.arange(width, dtype=np.float32)[None, :]
    y = np.arange(height, dtype=np.float32)[:, None]

    def side_plane(side_x):
        plane = planes.astype(np.float32)[labels[rows, np.clip(side_x, 0, width - 1)]]
        return plane[..., 0] * x + plane[..., 1] * y + plane[..., 2]
    background_px, foreground_px = side_plane(left_x), side_plane(right_x)
    jump_px = foreground_px - background_px
    run_px = right_x - left_x - 1
    occluded = (~kept & ~taken & (left_x >= 0) & (right_x < width) & (jump_px > INLIER_PX)
                & (run_px <= jump_px + OCCLUSION_MARGIN_PX))
    return np.where(occluded, background_px, surfaced_px).astype(np.float32)


def merged_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(count,) int: each label's component (its smallest label) over the pairs (a, b)."""
    component = np.arange(count)
    while True:
        low = np.minimum(component[a], component[b])
        before = component.copy()
        np.minimum.at(component, a, low)
        np.minimum.at(component, b, low)
        component = component[component]
        if np.array_equal(component, before):
            return component


def merged_planes_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                        cell_px: int) -> np.ndarray:
    """The `merged` rule: the regions' planes as surfaces.plane_fits makes them; then held
    regions on the two sides of a grid line whose planes agree within INLIER_PX on at least
    HOLDS_SHARE of their shared border (MIN_BORDER_PIXELS or more: coupled_borders) are
    joined, and each joined set gets one plane from all its members' inlier sums; a region
    takes the joined plane where that holds it (else its own), and a grid-line pixel between
    two members of one set takes the set's plane."""
    count = int(labels.max()) + 1
    sums = inlier_sums(labels, fused_px, kept)
    planes, fitted = solved_planes(sums)
    own_px = plane_disparity(labels, planes)
    held = regions_held(labels, own_px, fitted, fused_px)
    joined = coupled_borders(labels, planes, held, cell_px)  # the bent planes' pairs
    component = merged_components(count, joined.first, joined.second)
    a, b, (y, x) = border_pairs(labels, cell_px)
    joint = np.zeros_like(sums)
    np.add.at(joint, component, np.where(held[:, None], sums, 0))
    joint_planes, joint_fitted = solved_planes(joint)
    joint_px = plane_disparity(labels, joint_planes[component])
    joint_held = regions_held(labels, joint_px, joint_fitted[component], fused_px) & held
    out = np.where(held[labels], own_px, fused_px)
    out = np.where(joint_held[labels], joint_px, out)
    line = (component[a] == component[b]) & joint_held[a] & joint_held[b]
    out[y[line], x[line]] = plane_at(joint_planes[component], a[line], x[line], y[line])
    return np.maximum(out, 0).astype(np.float32)
