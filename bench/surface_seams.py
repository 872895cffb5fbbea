"""The surface step's twelfth A/B's candidates (issue 46): what the bent planes leave on the
grid's lines.  The grid's lines belong to no region, so about one pixel in eight keeps the
fused map even where the planes on both sides of a line were bent to meet there.
- `seams`: the bent step as it ships, then each pixel of a grid line between two coupled
  regions that both took their bent plane takes the mean of the two planes there
  (seams_taken).
- `twogrids`: the bent step on the grid and again on the grid shifted by half a cell down
  and right (its lines through the first grid's cells, its cells over the first's lines);
  a pixel that both took a plane in takes their mean, one that only one did takes that
  one's (two_grids_taken); `twoplain` the same without the bend (the shipped step since
  the thirteenth A/B, surfaces.surfaces_fitted).

The rule (2026-12-22, eighth session, written before it was scored), over fresh validation
scenes 552..583 (`--first-scene 552 --baseline 16:bend1`): `seams` at 12 and 16 px,
`twogrids` at 16 px.  bench/surfaces.py's rules 1 and 2 against the first row (the default
as it ships), the time being what a candidate adds to the default's own step.  And since
the default sits at its 1.5x budget (docs/methods.md, rule 2), a winner ships only if the
default with it stays within 1.5x the network alone's time, medians of
`python -m bench.quality --timing 30`; else it is recorded for a faster form, not shipped.
A winner that ships changes the default, with the confidence refit it needs (this session's
one model ship).

The thirteenth A/B's rule (2026-12-22, eighth session, written before it was scored, after
the twelfth: `twogrids` gained on every measure but took 44 ms over the default's step
against a budget of 37), over fresh validation scenes 584..615 (`--first-scene 584
--baseline 16:bend1`): `twogrids` now over one Canny pass, its second grid's lines at an
offset instead of on a cropped pair, with the step's fit made quicker (the same maps), at 12
and 16 px; `twoplain`, the two grids with each region's own plane (no bend, so cheaper), at
16 and 24 px.  The same rules as the twelfth's, the 1.5x check included.
"""
from __future__ import annotations

import numpy as np

from bench.surface_bends import BEND_STIFFNESS, bent_fit, bent_map
from stereo_cli.methods.surfaces import averaged, grid_regions, image_edges, plane_at


def seams_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray, cell_px: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """(the bent step's map (H, W) float32 with its seams filled, which pixels took a plane
    (H, W) bool): a grid-line pixel between two coupled regions (bent_fit's borders) that both
    took their bent plane takes the mean of the two planes at it."""
    fit = bent_fit(labels, fused_px, kept, cell_px, BEND_STIFFNESS)
    out, took = bent_map(fit, labels, fused_px), fit.held[labels]
    borders = fit.borders
    first, second = borders.first[borders.pair], borders.second[borders.pair]
    both = fit.bent_held[first] & fit.bent_held[second]
    x, y = borders.x[both], borders.y[both]
    seam_px = 0.5 * (plane_at(fit.bent, first[both], x, y) +
                     plane_at(fit.bent, second[both], x, y))
    rows, columns = y.astype(np.intp), x.astype(np.intp)
    out[rows, columns] = np.maximum(seam_px, 0)
    took[rows, columns] = True
    return out, took


def two_grids_taken(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int) -> np.ndarray:
    """The bent step on the grid and on the grid shifted by cell_px // 2 down and right (its
    lines through the first grid's cells), over the same image edges, averaged where both took
    a plane, the one plane where only one did (surfaces.averaged).  Without the bend
    (`twoplain`) it is the step as it ships since the thirteenth A/B,
    stereo_cli.methods.surfaces.surfaces_fitted."""
    edges = image_edges(left_rgb)
    fused_px = np.asarray(fused_px, np.float32)
    steps = []
    for offset_px in (0, cell_px // 2):
        labels = grid_regions(edges, cell_px, offset_px)
        fit = bent_fit(labels, fused_px, kept, cell_px, BEND_STIFFNESS, offset_px)
        steps.append((bent_map(fit, labels, fused_px), fit.held[labels]))
    return averaged(fused_px, *steps)
