"""The surface step's fourteenth A/B's candidates (issue 46): more grids, or the two grids'
planes weighted by where a pixel lies in each one's cell.  The step as it ships (`twoplain`,
stereo_cli.methods.surfaces.surfaces_fitted) averages the planes of two grids of cell_px
cells, the second shifted by half a cell, with equal weights.
- `tent`: the same two grids, each plane weighted at a pixel by a tent over its cell: the
  product of the pixel's distances from the cell's nearest column line and row line.  A
  plane counts most at its cell's middle, where its fit rests on pixels all round, and fades
  to nothing at the grid's lines, so the map has no seam where one grid's region ends.
- `threegrids`, `threetent`: three grids, shifted by a third of a cell each (0, cell/3,
  2 cell/3 down and right), equal weights or the tents.
The fifteenth A/B's candidates: the shipped two grids with the share of its region a plane
must hold lowered to 0.4 or raised to 0.6 (`share40`, `share60`: the seventh and sixth A/Bs
tried these on one grid), and `reedge`, the edge step (stereo_cli.methods.edges) run again
after the surface step, so that the depth edges the planes moved go back onto the image's.
(And the eighth A/B's candidate, which lost: holes_filled, a coarser grid's planes in SGBM's
holes that no held region of the grid covers.)

The rule (2026-12-22, eighth session, written before it was scored), over fresh validation
scenes 616..647 (`--first-scene 616 --baseline 24:twoplain`): `tent` at 24 and 32 px,
`threegrids` and `threetent` at 24 px.  bench/surfaces.py's rules 1 and 2 against the first
row (the default as it ships), the time being what a candidate adds to the default's own
step; and a winner must keep the default within 1.5x the network alone's time (medians of
`python -m bench.quality --timing 30`).  This session's one model ship being spent (the
thirteenth's winner), a winner is recorded for the next session to ship, not shipped.

The fifteenth A/B's rule (the same session, written before it was scored, after the
fourteenth had no winner), over fresh validation scenes 648..679 (`--first-scene 648
--baseline 24:twoplain`, the baseline's row now the shipped code itself): `share40`,
`share60` and `reedge` at 24 px; the same rules as the fourteenth's, a winner recorded for
the next session.

The sixteenth A/B's rule (the same session, written before it was scored): the shipped two
grids with each plane refitted twice or three times to the pixels within INLIER_PX of the
last fit (`refit2`, `refit3`: surfaces_fitted's `refits`), so that a region whose first fit
a fattened band or a wrong blob pulled off its surface settles on the surface, at 24 px;
over fresh scenes 680..711, the same rules as the fourteenth's, a winner recorded for the
next session.

The seventeenth A/B's rule (2026-12-22, ninth session, written before it was scored), over
fresh validation scenes 712..743 (`--first-scene 712 --baseline 24:twoplain`): the
sixteenth's winner `refit3` scored again, since the motorcycle (reported only) went the
other way, now beside a second real set without ground truth, OpenCV's board pairs
(bench/board_pairs.py, never scored before); with it `refit2`, `threegrids` (the
fourteenth's lowest OAK-D error) and the shipped two grids at 16 px (`16:twoplain`: both
photometric proxies favoured smaller cells in a first look at the board pairs, which put
all four below the default: like the OAK-D pairs', their proxy is known before the scoring,
and the fresh synthetic scenes decide).  The fourteenth's rules, and the board pairs'
photometric error no higher than the default's (bench/surfaces.py, winner()).  A winner
ships with the confidence refit it needs (this session's one model ship); none winning,
refit3 is no longer a recorded winner.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from stereo_cli.methods.surfaces import edge_regions, grid_regions, image_edges, planes_held

GRID_COUNTS = {"tent": 2, "threegrids": 3, "threetent": 3}
GRID_SHARES = {"share40": 0.4, "share60": 0.6}  # the fifteenth A/B's
GRID_REFITS = {"refit2": 2, "refit3": 3}  # the sixteenth's
TENT_RULES = ("tent", "threetent")


def cell_tent(height: int, width: int, cell_px: int, offset_px: int) -> np.ndarray:
    """(H, W) float32: each pixel's distance in px from the nearest column line of the grid
    (lines at offset_px + k cell_px) times its distance from the nearest row line; 0 on the
    lines."""
    def distances(size):
        phase = (np.arange(size) - offset_px) % cell_px
        return np.minimum(phase, cell_px - phase).astype(np.float32)
    return distances(height)[:, None] * distances(width)[None, :]


def grids_taken(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray, cell_px: int,
                grid_count: int, tent: bool) -> np.ndarray:
    """(H, W) float32 px: the step (planes_held) on grid_count grids of cell_px cells, the
    g-th shifted by g cell_px // grid_count down and right, over the same image edges; a
    pixel takes the mean of the planes of the grids that took one there, weighted by
    cell_tent when tent, else equally; a pixel no grid took keeps the fused map."""
    edges = image_edges(left_rgb)
    fused_px = np.asarray(fused_px, np.float32)
    height, width = fused_px.shape
    offsets = [g * cell_px // grid_count for g in range(grid_count)]

    def step(offset_px: int) -> tuple[np.ndarray, np.ndarray]:
        plane_px, takes = planes_held(grid_regions(edges, cell_px, offset_px), fused_px, kept)
        weight = cell_tent(height, width, cell_px, offset_px) if tent else \
            np.ones((height, width), np.float32)
        return np.where(takes, weight, 0).astype(np.float32), plane_px
    with ThreadPoolExecutor(2) as pool:
        steps = list(pool.map(step, offsets))
    total = sum(weight * plane_px for weight, plane_px in steps)
    weights = sum(weight for weight, _ in steps)
    return np.where(weights > 0, total / np.maximum(weights, 1e-12), fused_px
                    ).astype(np.float32)


def holes_filled(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray, cell_px: int,
                 coarse_px: int) -> np.ndarray:
    """The step at cell_px as it shipped then (`all`), then the pixels that SGBM's check
    did not keep and no held cell_px region covers take the plane of their coarse_px region,
    where that plane holds."""
    surfaced = np.asarray(fused_px, np.float32)
    covered = np.zeros(fused_px.shape, bool)
    for cell, holes_only in ((cell_px, False), (coarse_px, True)):
        plane_px, takes = planes_held(edge_regions(left_rgb, cell), fused_px, kept)
        takes &= ~covered
        if holes_only:
            takes &= ~kept
        surfaced = np.where(takes, plane_px, surfaced)
        covered |= takes
    return surfaced.astype(np.float32)
