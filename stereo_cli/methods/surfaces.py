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
too mixed for one plane, keep the fused map, and so do the grid's lines.  Bend: two held
regions on the two sides of a grid line whose planes agree within INLIER_PX on at least
HOLDS_SHARE of their shared border are coupled, and the held regions' planes are fitted again
jointly, each one's least squares plus BEND_STIFFNESS times the squared difference of two
coupled planes at each pixel of their border, so that one surface bends from cell to cell
instead of breaking at the grid (SPS-Stereo's coplanarity term, without its labels); a region
takes its bent plane where that still holds it.  (The candidates that lost, occlusion
boundaries and one plane joined across the grid's lines among them, live in bench/.)
`sgbm-fused` runs it
(SURFACE_CELL_PX in stereo_cli/methods/sgbm_fused.py): docs/methods.md, "How a surface step
is to be chosen", has the rule and its A/B.
"""
from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

CELL_PX = 16  # the grid's cell side, px: chosen by bench.surfaces' rule (docs/methods.md)
MIN_FIT_PIXELS = 12  # trusted pixels a plane is fitted to at the least
INLIER_PX = 1.0  # how near a pixel's disparity is to a plane that holds it
HOLDS_SHARE = 0.5  # of a region's pixels the plane must hold for the region to take it
MIN_BORDER_PIXELS = 4  # of a shared border across a grid line, for two regions to couple
BEND_STIFFNESS = 1.0  # a coupled border pixel's weight against a fitted pixel's (the rule's)
BEND_SWEEPS = 30  # block-Jacobi sweeps of the bent planes' joint least squares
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
    label = labels.ravel()[index].astype(np.intp)  # bincount's own index type
    weight = None if trusted.dtype == bool else trusted.ravel()[index].astype(np.float64)
    ys, xs = np.divmod(index, width)
    xs, ys = xs.astype(np.float64), ys.astype(np.float64)
    ds = disparity_px.ravel()[index].astype(np.float64)
    sums = normal_sums(label, xs, ys, ds, count, weight)
    planes, _ = solved_planes(sums)
    fitted_px = planes[label, 0] * xs + planes[label, 1] * ys + planes[label, 2]
    far = np.flatnonzero(np.abs(fitted_px - ds) > INLIER_PX)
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


def border_pairs(labels: np.ndarray, cell_px: int, offset_px: int = 0
                 ) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(a, b, where): for each pixel of the grid's lines (grid_regions') with a region on both
    sides across it (left and right of a column line, above and below a row line), the two
    labels, and the pixel's (rows, columns)."""
    height, width = labels.shape
    none = np.zeros(0, np.int64)  # a map with no inner grid line has no pairs
    firsts, seconds, rows, columns = [none], [none], [none], [none]
    first_line = offset_px or cell_px  # a line at 0 has no side before it
    for line in range(first_line, width - 1, cell_px):
        firsts.append(labels[:, line - 1]), seconds.append(labels[:, line + 1])
        rows.append(np.arange(height)), columns.append(np.full(height, line))
    for line in range(first_line, height - 1, cell_px):
        firsts.append(labels[line - 1]), seconds.append(labels[line + 1])
        rows.append(np.full(width, line)), columns.append(np.arange(width))
    a, b = np.concatenate(firsts), np.concatenate(seconds)
    y, x = np.concatenate(rows), np.concatenate(columns)
    both = (a > 0) & (b > 0) & (a != b) & (labels[y, x] == 0)
    return a[both], b[both], (y[both], x[both])


class CoupledBorders(NamedTuple):
    """The pairs of held regions that bend towards each other, and their border pixels."""
    first: np.ndarray  # (P,) each pair's smaller label
    second: np.ndarray  # (P,) and its larger
    pair: np.ndarray  # (N,) each border pixel's pair (an index into first, second)
    x: np.ndarray  # (N,) float64: the pixel's column
    y: np.ndarray  # (N,) float64: and row


def coupled_borders(labels: np.ndarray, planes: np.ndarray, held: np.ndarray, cell_px: int,
                    offset_px: int = 0) -> CoupledBorders:
    """The pairs of held regions across a grid line whose planes agree within INLIER_PX on at
    least HOLDS_SHARE of their shared border (MIN_BORDER_PIXELS or more), and the pixels of
    those borders (border_pairs)."""
    count = len(held)
    a, b, (y, x) = border_pairs(labels, cell_px, offset_px)
    on_a = planes[a, 0] * x + planes[a, 1] * y + planes[a, 2]
    on_b = planes[b, 0] * x + planes[b, 1] * y + planes[b, 2]
    agree = held[a] & held[b] & (np.abs(on_a - on_b) <= INLIER_PX)
    keys, inverse = np.unique(np.minimum(a, b) * count + np.maximum(a, b), return_inverse=True)
    shared = np.bincount(inverse, minlength=len(keys))
    joined = (shared >= MIN_BORDER_PIXELS) & \
        (np.bincount(inverse, agree, len(keys)) >= HOLDS_SHARE * shared)
    on_joined = joined[inverse]  # (a pair with any agreeing pixel has both regions held)
    return CoupledBorders(keys[joined] // count, keys[joined] % count,
                          (np.cumsum(joined) - 1)[inverse[on_joined]],
                          x[on_joined].astype(np.float64), y[on_joined].astype(np.float64))


def bent_planes(sums: np.ndarray, planes: np.ndarray, borders: CoupledBorders,
                stiffness: float) -> np.ndarray:
    """(R, 3) planes minimising each region's least squares over its inlier sums (R, 9) plus
    stiffness x the squared difference of two coupled regions' planes at each border pixel
    between them (borders: coupled_borders'), from `planes`, by BEND_SWEEPS block-Jacobi
    sweeps.  A region with no coupled border keeps its plane."""
    n, sx, sy, sxx, sxy, syy, sxd, syd, sd = sums.T
    first, second, pair, x, y = borders
    count = len(sums)

    def per_pair(values):
        return np.bincount(pair, values, len(first))
    p1, px, py = per_pair(np.ones_like(x)), per_pair(x), per_pair(y)
    pxx, pxy, pyy = per_pair(x * x), per_pair(x * y), per_pair(y * y)
    border = stiffness * np.stack([np.stack([pxx, pxy, px], -1), np.stack([pxy, pyy, py], -1),
                                   np.stack([px, py, p1], -1)], -2)  # (P, 3, 3)
    data = np.stack([np.stack([sxx, sxy, sx], -1), np.stack([sxy, syy, sy], -1),
                     np.stack([sx, sy, n], -1)], -2)
    ends = np.concatenate([first, second])
    both_borders = np.concatenate([border, border])  # each pair's, once for each end
    coupling = np.zeros_like(data)
    np.add.at(coupling, ends, both_borders)
    coupled = np.bincount(ends, None, count) > 0
    inverse = np.linalg.inv(data[coupled] + coupling[coupled])
    moments = np.stack([sxd, syd, sd], -1)
    others = np.concatenate([second, first])  # each end's neighbour across the pair
    bent = planes.copy()
    for _ in range(BEND_SWEEPS):
        pull = np.einsum("pij,pj->pi", both_borders, bent[others])
        pulled = moments + np.stack([np.bincount(ends, pull[:, k], count) for k in range(3)],
                                    -1)
        bent[coupled] = np.einsum("rij,rj->ri", inverse, pulled[coupled])
    return bent


class BentFit(NamedTuple):
    """The bent step's planes over given regions (bent_fit)."""
    own_px: np.ndarray  # (H, W) float32: each pixel on its region's own plane
    bent_px: np.ndarray  # (H, W) float32: and on its region's bent plane
    held: np.ndarray  # (R,) bool: the regions their own plane holds (regions_held)
    bent_held: np.ndarray  # (R,) bool: of those, the ones their bent plane holds too
    bent: np.ndarray  # (R, 3): the bent planes (bent_planes)
    borders: CoupledBorders  # the coupled pairs they were bent over


def bent_fit(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray, cell_px: int,
             stiffness: float = BEND_STIFFNESS, offset_px: int = 0) -> BentFit:
    """The held regions' planes refitted jointly with their agreeing neighbours' across the
    grid's lines (coupled_borders, bent_planes: each cell's own plane, pulled towards meeting
    its neighbours at their shared border), and which regions each holds."""
    sums = inlier_sums(labels, fused_px, kept)
    planes, fitted = solved_planes(sums)
    own_px = plane_disparity(labels, planes)
    held = regions_held(labels, own_px, fitted, fused_px)
    borders = coupled_borders(labels, planes, held, cell_px, offset_px)
    bent = bent_planes(sums, planes, borders, stiffness)
    bent_px = plane_disparity(labels, bent)
    bent_held = regions_held(labels, bent_px, fitted, fused_px) & held
    return BentFit(own_px, bent_px, held, bent_held, bent, borders)


def bent_surfaces_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                        cell_px: int, stiffness: float = BEND_STIFFNESS) -> np.ndarray:
    """surfaces_taken with its planes bent (bent_fit): a region takes its bent plane where
    that still holds it, else its own plane."""
    return bent_map(bent_fit(labels, fused_px, kept, cell_px, stiffness), labels, fused_px)


def bent_map(fit: BentFit, labels: np.ndarray, fused_px: np.ndarray) -> np.ndarray:
    """The fused map (H, W) float32 px with each held region on its bent plane where that
    holds it, else on its own plane (at 0 px at the least)."""
    out = np.where(fit.held[labels], fit.own_px, fused_px)
    return np.maximum(np.where(fit.bent_held[labels], fit.bent_px, out), 0).astype(np.float32)


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int = CELL_PX) -> np.ndarray:
    """The surface step: the fused map (H, W) px of the left view (H, W, 3) 0..255 with its
    regions' planes where they hold (`kept`: SGBM's left-right-consistent pixels, which the
    planes are fitted to)."""
    return bent_surfaces_taken(edge_regions(left_rgb, cell_px), fused_px, kept, cell_px)
