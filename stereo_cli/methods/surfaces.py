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
too mixed for one plane, keep the fused map.  Two grids: the step runs on the grid and on
the grid shifted by half a cell down and right, over the same edges; a pixel both took a
plane in takes the mean of the two planes, one that only one did takes that one's.  So the
grid's lines, which belong to no region of their own grid, lie inside the other's cells,
and each pixel's surface comes from two overlapping regions instead of one.  (The candidates
that lost, occlusion boundaries, planes joined or bent across the grid's lines among them,
live in bench/.)  `sgbm-fused` runs it (SURFACE_CELL_PX in stereo_cli/methods/sgbm_fused.py):
docs/methods.md, "How a surface step is to be chosen", has the rule and its A/Bs.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

CELL_PX = 24  # the grid's cell side, px: chosen by bench.surfaces' rule (docs/methods.md)
MIN_FIT_PIXELS = 12  # trusted pixels a plane is fitted to at the least
INLIER_PX = 1.0  # how near a pixel's disparity is to a plane that holds it
HOLDS_SHARE = 0.5  # of a region's pixels the plane must hold for the region to take it
CANNY_LOW, CANNY_HIGH = 40, 120  # the edges' hysteresis thresholds, grey levels


def edge_regions(left_rgb: np.ndarray, cell_px: int = CELL_PX) -> np.ndarray:
    """(H, W) int32 region labels: 0 on the left view's edges and on the grid's lines (every
    cell_px-th row and column), else the index (from 1) of the connected piece of a cell the
    pixel lies in.  (Regions that also took the grid's lines, as the parts of the image's
    pieces in each cell, did worse on the real pairs: docs/experiments.md.)"""
    return grid_regions(image_edges(left_rgb), cell_px)


def image_edges(left_rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: the left view's Canny edges (of its grey, slightly blurred)."""
    grey = cv2.cvtColor(np.clip(left_rgb, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    return cv2.Canny(cv2.GaussianBlur(grey, (3, 3), 0), CANNY_LOW, CANNY_HIGH) > 0


def grid_regions(edges: np.ndarray, cell_px: int, offset_px: int = 0) -> np.ndarray:
    """edge_regions' labels from given edges (H, W) bool, the grid's lines at offset_px and
    every cell_px-th row and column on from it."""
    free = ~edges
    free[offset_px::cell_px, :] = False
    free[:, offset_px::cell_px] = False
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    return labels.astype(np.int32)


def plane_fits(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray,
               refits: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(planes (R, 3): a, b, c of d = a x + b y + c for each label, the number of pixels each
    was fitted to (0: none)): least squares over the trusted pixels of each region, then
    again over those within INLIER_PX of that fit, `refits` times (inlier_sums).  Label 0 is
    never fitted."""
    return solved_planes(inlier_sums(labels, disparity_px, trusted, refits))


def inlier_sums(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray,
                refits: int = 1) -> np.ndarray:
    """(R, 9) float64, R = labels.max() + 1: normal_sums over each region's trusted pixels
    within INLIER_PX of the plane fitted to all of them (the first fit's sums less those of
    the pixels beyond it); with refits > 1, within INLIER_PX of the plane fitted to the last
    such pixels, so many times.  trusted: (H, W) bool, or each pixel's weight in the fit
    (float, 0: left out).  Label 0 is never summed."""
    count = int(labels.max()) + 1
    width = labels.shape[1]
    index = np.flatnonzero((trusted > 0) & (labels > 0) & np.isfinite(disparity_px))
    label = labels.ravel()[index].astype(np.intp)  # bincount's own index type
    weight = None if trusted.dtype == bool else trusted.ravel()[index].astype(np.float64)
    ys, xs = np.divmod(index, width)
    xs, ys = xs.astype(np.float64), ys.astype(np.float64)
    ds = disparity_px.ravel()[index].astype(np.float64)
    every = inliers = normal_sums(label, xs, ys, ds, count, weight)
    for _ in range(refits):
        planes, _ = solved_planes(inliers)
        fitted_px = plane_at(planes, label, xs, ys)
        far = np.flatnonzero(np.abs(fitted_px - ds) > INLIER_PX)
        inliers = every - normal_sums(label[far], xs[far], ys[far], ds[far], count,
                                      None if weight is None else weight[far])
    return inliers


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


def plane_at(planes: np.ndarray, label: np.ndarray, x: np.ndarray, y: np.ndarray
             ) -> np.ndarray:
    """Each (label, x, y)'s disparity on its label's plane (a, b, c of d = a x + b y + c)."""
    return planes[label, 0] * x + planes[label, 1] * y + planes[label, 2]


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
    plane_px, takes = planes_held(labels, fused_px, kept, holds_share)
    return np.where(takes, plane_px, fused_px).astype(np.float32)


def planes_held(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                holds_share: float = HOLDS_SHARE, refits: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """(each pixel on its region's plane (H, W) float32 px, at 0 px at the least; which pixels
    take it (H, W) bool: those of the regions it holds, regions_held) over given regions."""
    planes, fitted = plane_fits(labels, fused_px, kept, refits)
    plane_px = plane_disparity(labels, planes)
    takes = regions_held(labels, plane_px, fitted, fused_px, holds_share)[labels]
    # no disparity below 0 (a plane fitted to a far surface's noise can reach under it)
    return np.maximum(plane_px, 0), takes


def averaged(fused_px: np.ndarray, first: tuple[np.ndarray, np.ndarray],
             second: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(H, W) float32 px from two steps' (surface, takes) over the fused map: the mean of the
    two surfaces where both take theirs, the one where only one does, else the fused map."""
    (first_px, first_takes), (second_px, second_takes) = first, second
    one = np.where(first_takes, first_px, np.where(second_takes, second_px, fused_px))
    return np.where(first_takes & second_takes, 0.5 * (first_px + second_px),
                    one).astype(np.float32)


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int = CELL_PX, holds_share: float = HOLDS_SHARE,
                    refits: int = 1) -> np.ndarray:
    """The surface step: the fused map (H, W) px of the left view (H, W, 3) 0..255 with its
    regions' planes where they hold (at least holds_share of the region; `kept`: SGBM's
    left-right-consistent pixels, which the planes are fitted to, refitted `refits` times to
    those within INLIER_PX: plane_fits), on the grid and on the grid shifted by cell_px // 2
    (averaged)."""
    edges = image_edges(left_rgb)
    fused_px = np.asarray(fused_px, np.float32)

    def step(offset_px: int) -> tuple[np.ndarray, np.ndarray]:
        return planes_held(grid_regions(edges, cell_px, offset_px), fused_px, kept,
                           holds_share, refits)
    with ThreadPoolExecutor(2) as pool:  # the two grids at once (numpy and OpenCV let go of
        # the GIL): about 0.6 of the time on two cores
        first, second = pool.map(step, (0, cell_px // 2))
    return averaged(fused_px, first, second)
