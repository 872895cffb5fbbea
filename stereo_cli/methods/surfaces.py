"""The surface step of `sgbm-fused` (issue 46): planes fitted region by region to the fused
map, where the left view's own edges bound the regions, after SPS-Stereo's slanted planes
over superpixels (Yamaguchi et al., ECCV 2014).

Regions: the grid of CELL_PX cells, each cut by the left view's Canny edges into its connected
pieces (OpenCV core only).  Fit: in each region a plane d = a x + b y + c, by least squares
over the pixels SGBM's left-right check kept, then again over those within INLIER_PX of the
first fit.  Switch: where the plane holds at least HOLDS_SHARE of the region's pixels within
INLIER_PX (and was fitted to MIN_FIT_PIXELS pixels or more), the whole region takes the
plane: the foreground that fattened into a background region goes back, and the network's
guesses in SGBM's holes take the surface around them.  Edge pixels, and regions too small or
too mixed for one plane, keep the fused map, and so do the grid's lines.  (The candidates
that lost, occlusion boundaries and planes joined across the grid's lines among them, live in
bench/surfaces.py.)  `sgbm-fused` runs it
(SURFACE_CELL_PX in stereo_cli/methods/sgbm_fused.py): docs/methods.md, "How a surface step
is to be chosen", has the rule and its A/B.
"""
from __future__ import annotations

import cv2
import numpy as np

CELL_PX = 16  # the grid's cell side, px: chosen by bench.surfaces' rule (docs/methods.md)
MIN_FIT_PIXELS = 12  # trusted pixels a plane is fitted to at the least
INLIER_PX = 1.0  # how near a pixel's disparity is to a plane that holds it
HOLDS_SHARE = 0.5  # of a region's pixels the plane must hold for the region to take it
CANNY_LOW, CANNY_HIGH = 40, 120  # the edges' hysteresis thresholds, grey levels


def edge_regions(left_rgb: np.ndarray, cell_px: int = CELL_PX) -> np.ndarray:
    """(H, W) int32 region labels: 0 on the left view's edges and on the grid's lines (every
    cell_px-th row and column), else the index (from 1) of the connected piece of a cell the
    pixel lies in.  (Regions that also took the grid's lines, as the parts of the image's
    pieces in each cell, did worse on the real pairs: docs/experiments.md.)"""
    grey = cv2.cvtColor(np.clip(left_rgb, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    free = cv2.Canny(cv2.GaussianBlur(grey, (3, 3), 0), CANNY_LOW, CANNY_HIGH) == 0
    free[::cell_px, :] = False
    free[:, ::cell_px] = False
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    return labels.astype(np.int32)


def plane_fits(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """(planes (R, 3): a, b, c of d = a x + b y + c for each label, the number of pixels each
    was fitted to (0: none)): least squares over the trusted pixels of each region, then
    again over those within INLIER_PX of that fit (inlier_sums).  Label 0 is never fitted."""
    return solved_planes(inlier_sums(labels, disparity_px, trusted))


def inlier_sums(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray
                ) -> np.ndarray:
    """(R, 9) float64, R = labels.max() + 1: normal_sums over each region's trusted pixels
    within INLIER_PX of the plane fitted to all of them (the first fit's sums less those of
    the pixels beyond it).  trusted: (H, W) bool, or each pixel's weight in the fit (float,
    0: left out).  Label 0 is never summed."""
    count = int(labels.max()) + 1
    width = labels.shape[1]
    index = np.flatnonzero((trusted > 0) & (labels > 0) & np.isfinite(disparity_px))
    label = labels.ravel()[index]
    weight = None if trusted.dtype == bool else trusted.ravel()[index].astype(np.float64)
    xs, ys = (index % width).astype(np.float64), (index // width).astype(np.float64)
    ds = disparity_px.ravel()[index].astype(np.float64)
    sums = normal_sums(label, xs, ys, ds, count, weight)
    planes, _ = solved_planes(sums)
    fitted_px = planes[:, 0][label] * xs + planes[:, 1][label] * ys + planes[:, 2][label]
    far = np.abs(fitted_px - ds) > INLIER_PX
    return sums - normal_sums(label[far], xs[far], ys[far], ds[far], count,
                              None if weight is None else weight[far])


def normal_sums(label: np.ndarray, xs: np.ndarray, ys: np.ndarray, ds: np.ndarray,
                count: int, weight: np.ndarray | None = None) -> np.ndarray:
    """(count, 9) float64: for each of `count` labels, the sums over its pixels (label, x, y,
    disparity, and each one's weight, None: 1) given of 1, x, y, x^2, x y, y^2, x d, y d and
    d, each times the weight (np.bincount: every region at once): the normal equations of
    its (weighted) least-squares plane."""
    terms = (None, xs, ys, xs * xs, xs * ys, ys * ys, xs * ds, ys * ds, ds)
    if weight is not None:
        terms = tuple(weight if term is None else term * weight for term in terms)
    return np.stack([np.bincount(label, term, count) for term in terms], -1)


def solved_planes(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(planes (R, 3), the number of pixels each was fitted to) from normal_sums' (R, 9); a
    label with fewer than MIN_FIT_PIXELS pixels, or all of them on one line, gets none
    (0, 0, 0, fitted by 0 pixels)."""
    n, sx, sy, sxx, sxy, syy, sxd, syd, sd = sums.T
    normal = np.stack([np.stack([sxx, sxy, sx], -1), np.stack([sxy, syy, sy], -1),
                       np.stack([sx, sy, n], -1)], -2)
    moments = np.stack([sxd, syd, sd], -1)
    solvable = (n >= MIN_FIT_PIXELS) & (np.abs(np.linalg.det(normal)) > 1e-6)
    planes = np.zeros((len(sums), 3))
    planes[solvable] = np.linalg.solve(normal[solvable], moments[solvable][..., None])[..., 0]
    return planes, np.where(solvable, np.rint(n), 0)


def plane_disparity(labels: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """(H, W) float32: each pixel's disparity on its region's plane."""
    height, width = labels.shape
    x = np.arange(width, dtype=np.float32)[None, :]
    y = np.arange(height, dtype=np.float32)[:, None]
    table = planes.astype(np.float32)
    disparity = table[:, 0][labels] * x
    disparity += table[:, 1][labels] * y
    disparity += table[:, 2][labels]
    return disparity


def regions_held(labels: np.ndarray, plane_px: np.ndarray, fitted: np.ndarray,
                 disparity_px: np.ndarray, holds_share: float = HOLDS_SHARE) -> np.ndarray:
    """(R,) bool, R = len(fitted): the regions whose plane was fitted and holds at least
    holds_share of their pixels within INLIER_PX (label 0 never); plane_px (H, W) is each
    pixel's disparity on its region's plane (plane_disparity)."""
    count = len(fitted)
    holds = np.abs(plane_px - disparity_px) <= INLIER_PX
    share = np.bincount(labels.ravel(), holds.ravel(), count) / \
        np.maximum(np.bincount(labels.ravel(), None, count), 1)
    held = (fitted >= MIN_FIT_PIXELS) & (share >= holds_share)
    held[0] = False
    return held


def surfaces_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                   holds_share: float = HOLDS_SHARE) -> np.ndarray:
    """The fused map (H, W) float32 px with every region that its plane holds (at least
    holds_share of its pixels: regions_held) replaced by the plane (at 0 px at the least),
    over given regions (labels, 0: none)."""
    planes, fitted = plane_fits(labels, fused_px, kept)
    plane_px = plane_disparity(labels, planes)
    takes = regions_held(labels, plane_px, fitted, fused_px, holds_share)[labels]
    # no disparity below 0 (a plane fitted to a far surface's noise can reach under it)
    return np.where(takes, np.maximum(plane_px, 0), fused_px).astype(np.float32)


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int = CELL_PX) -> np.ndarray:
    """The surface step: the fused map (H, W) px of the left view (H, W, 3) 0..255 with its
    regions' planes where they hold (`kept`: SGBM's left-right-consistent pixels, which the
    planes are fitted to)."""
    return surfaces_taken(edge_regions(left_rgb, cell_px), fused_px, kept)
