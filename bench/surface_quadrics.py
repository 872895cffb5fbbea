"""The surface step's tenth A/B's candidate (issue 46): a quadric d = c0 + c1 u + c2 v + c3 u^2
+ c4 u v + c5 v^2 in each region instead of a plane (the issue's "low-order surface"), so that
a larger region can follow a curved surface.  u, v are the pixel's column and row within its
grid cell (every region lies in one cell), from the cell's middle, in cells: in -0.5..0.5,
which keeps the normal equations well conditioned.
Fitted as stereo_cli/methods/surfaces.py fits its planes: least squares over SGBM's kept
pixels, then again over those within INLIER_PX of that fit; a region takes its quadric where
it holds HOLDS_SHARE of the region's pixels.  A region whose quadric is not determined (its
pixels on too few rows or columns) takes its plane instead, as the `all` step would.
bench/surfaces.py has the rule and runs it.
"""
from __future__ import annotations

import numpy as np

from stereo_cli.methods.surfaces import (INLIER_PX, MIN_FIT_PIXELS, plane_disparity,
                                         plane_fits, regions_held)

TERMS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))  # the quadric's u^a v^b
CONDITION_FLOOR = 1e-9  # smallest / largest eigenvalue of a region's normal matrix


def cell_coordinates(positions: np.ndarray, cell_px: int) -> np.ndarray:
    """Columns (or rows) as u (or v): from the middle of their grid cell, in cells."""
    return (positions % cell_px - cell_px / 2) / cell_px


def term_values(us: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """(N, 6): each pixel's u^a v^b for TERMS."""
    return np.stack([np.ones_like(us), us, vs, us * us, us * vs, vs * vs], -1)


def quadric_sums(label: np.ndarray, us: np.ndarray, vs: np.ndarray, ds: np.ndarray,
                 count: int) -> tuple[np.ndarray, np.ndarray]:
    """(normal (count, 6, 6), moments (count, 6)): each label's sums of the products of
    TERMS (the monomials u^a v^b of degree up to 4, np.bincount) and of each term times d."""
    u_powers, v_powers = [np.ones_like(us)], [np.ones_like(vs)]
    for _ in range(4):  # by products: `**` on float arrays is several times slower
        u_powers.append(u_powers[-1] * us)
        v_powers.append(v_powers[-1] * vs)
    monomial = {(a, b): np.bincount(label, u_powers[a] * v_powers[b], count)
                for a in range(5) for b in range(5 - a)}
    normal = np.stack([np.stack([monomial[(a1 + a2, b1 + b2)] for a2, b2 in TERMS], -1)
                       for a1, b1 in TERMS], -2)
    moments = np.stack([np.bincount(label, u_powers[a] * v_powers[b] * ds, count)
                        for a, b in TERMS], -1)
    return normal, moments


def solved_quadrics(normal: np.ndarray, moments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(coefficients (R, 6), pixels fitted (R,), 0: none): a label with fewer than
    MIN_FIT_PIXELS pixels, or whose normal matrix is near singular, gets none."""
    count = normal[:, 0, 0]
    eigen = np.linalg.eigvalsh(normal)  # ascending
    solvable = (count >= MIN_FIT_PIXELS) & \
        (eigen[:, 0] > CONDITION_FLOOR * np.maximum(eigen[:, -1], 1.0))
    coefficients = np.zeros((len(normal), len(TERMS)))
    coefficients[solvable] = np.linalg.solve(normal[solvable],
                                             moments[solvable][..., None])[..., 0]
    return coefficients, np.where(solvable, np.rint(count), 0)


def quadric_fits(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray,
                 cell_px: int) -> tuple[np.ndarray, np.ndarray]:
    """solved_quadrics over each region's trusted pixels, then again over those within
    INLIER_PX of that fit (labels from edge_regions with cell_px)."""
    count, width = int(labels.max()) + 1, labels.shape[1]
    index = np.flatnonzero(trusted & (labels > 0) & np.isfinite(disparity_px))
    label = labels.ravel()[index]
    us = cell_coordinates(index % width, cell_px).astype(np.float64)
    vs = cell_coordinates(index // width, cell_px).astype(np.float64)
    ds = disparity_px.ravel()[index].astype(np.float64)
    normal, moments = quadric_sums(label, us, vs, ds, count)
    coefficients, _ = solved_quadrics(normal, moments)
    far = np.abs((term_values(us, vs) * coefficients[label]).sum(-1) - ds) > INLIER_PX
    far_normal, far_moments = quadric_sums(label[far], us[far], vs[far], ds[far], count)
    return solved_quadrics(normal - far_normal, moments - far_moments)


def quadric_disparity(labels: np.ndarray, coefficients: np.ndarray, cell_px: int
                      ) -> np.ndarray:
    """(H, W) float32: each pixel's disparity on its region's quadric."""
    height, width = labels.shape
    us = cell_coordinates(np.arange(width), cell_px).astype(np.float32)[None, :]
    vs = cell_coordinates(np.arange(height), cell_px).astype(np.float32)[:, None]
    table = coefficients.astype(np.float32)
    disparity = np.zeros(labels.shape, np.float32)
    for k, (a, b) in enumerate(TERMS):
        disparity += table[:, k][labels] * (us ** a * vs ** b)
    return disparity


def quadrics_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray, cell_px: int
                   ) -> np.ndarray:
    """The fused map with each region that its quadric holds replaced by it, and each region
    without a quadric that its plane holds replaced by the plane (at 0 px at the least)."""
    coefficients, fitted = quadric_fits(labels, fused_px, kept, cell_px)
    surface_px = quadric_disparity(labels, coefficients, cell_px)
    planes, plane_fitted = plane_fits(labels, fused_px, kept)
    plane_only = fitted == 0
    surface_px = np.where(plane_only[labels], plane_disparity(labels, planes), surface_px)
    fitted = np.where(plane_only, plane_fitted, fitted)
    takes = regions_held(labels, surface_px, fitted, fused_px)[labels]
    return np.where(takes, np.maximum(surface_px, 0), fused_px).astype(np.float32)
