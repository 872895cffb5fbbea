"""The surface step's planes bent from cell to cell (issue 46): the eleventh A/B's winner,
shipped until the thirteenth's two grids replaced it (docs/experiments.md).  Two held
regions on the two sides of a grid line whose planes agree within INLIER_PX on at least
HOLDS_SHARE of their shared border (MIN_BORDER_PIXELS or more) are coupled, and the held
regions' planes are fitted again jointly, each one's least squares plus a stiffness times
the squared difference of two coupled planes at each pixel of their border, so that one
surface bends from cell to cell instead of breaking at the grid (SPS-Stereo's coplanarity
term, without its labels); a region takes its bent plane where that still holds it.
bench/surfaces.py runs it (`bend1`, `bend10`), as the baseline of the twelfth and
thirteenth A/Bs (`--baseline 16:bend1`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stereo_cli.methods.surfaces import (HOLDS_SHARE, INLIER_PX, inlier_sums, plane_at,
                                         plane_disparity, regions_held, solved_planes)

MIN_BORDER_PIXELS = 4  # of a shared border across a grid line, for two regions to couple
BEND_STIFFNESS = 1.0  # a coupled border pixel's weight against a fitted pixel's (the rule's)
BEND_SWEEPS = 30  # block-Jacobi sweeps of the bent planes' joint least squares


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
    on_a, on_b = plane_at(planes, a, x, y), plane_at(planes, b, x, y)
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
