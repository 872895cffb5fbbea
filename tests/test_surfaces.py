"""stereo_cli.methods.surfaces on hand-made maps: planes recovered exactly, a fattened band
put back onto the image's edge, regions too small or too mixed left as they were, and the
A/B's choice reproduced from its recorded table (docs/experiments.md)."""
import numpy as np

from bench.surfaces import winner
from stereo_cli.methods import surfaces
from stereo_cli.methods.surfaces import (edge_regions, plane_disparity, plane_fits,
                                         regions_held, surfaces_fitted, surfaces_taken)

HEIGHT, WIDTH = 48, 96
ROWS, COLUMNS = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
EDGE_COLUMN = 50  # the image edge between the two surfaces: columns < 50 are the near one


def near_plane():
    return 30.0 + 0.05 * COLUMNS + 0.02 * ROWS


def far_plane():
    return 10.0 - 0.03 * COLUMNS + 0.01 * ROWS


def two_surfaces():
    """(left view: dark near surface | bright far one, textured; the true disparity)."""
    texture = np.random.default_rng(3).uniform(-12, 12, (HEIGHT, WIDTH)).astype(np.float32)
    grey = np.where(COLUMNS < EDGE_COLUMN, 60.0, 190.0) + texture
    left = np.repeat(grey[..., None], 3, axis=2)
    truth = np.where(COLUMNS < EDGE_COLUMN, near_plane(), far_plane()).astype(np.float32)
    return left, truth


def test_a_region_s_plane_comes_back_exactly_and_an_outlier_is_left_out_of_the_refit():
    labels = np.ones((HEIGHT, WIDTH), np.int32)
    labels[:, :10] = 0  # not a region: never fitted
    plane = (4.0 + 0.25 * COLUMNS - 0.5 * ROWS).astype(np.float32)
    wrong = plane.copy()
    wrong[5, 20] += 40.0  # one gross outlier: far beyond INLIER_PX of the first fit
    trusted = np.ones((HEIGHT, WIDTH), bool)
    planes, fitted = plane_fits(labels, wrong, trusted)
    assert np.allclose(planes[1], [0.25, -0.5, 4.0], atol=1e-4)
    assert fitted.tolist() == [0, HEIGHT * (WIDTH - 10) - 1]  # all but the outlier
    assert np.allclose(plane_disparity(labels, planes)[:, 10:], plane[:, 10:], atol=1e-3)
    assert np.array_equal(plane_disparity(labels, planes)[:, :10], np.zeros((HEIGHT, 10)))


def test_a_fattened_band_goes_back_onto_the_image_edge_and_each_plane_is_true():
    left, truth = two_surfaces()
    noise = np.random.default_rng(4).normal(0, 0.15, truth.shape).astype(np.float32)
    fused = truth + noise
    band = (COLUMNS >= EDGE_COLUMN) & (COLUMNS < EDGE_COLUMN + 5)
    fused[band] = near_plane()[band]  # the near surface fattened 5 px over the edge
    kept = ~band  # where SGBM's left-right check fails: the occluded band
    stepped = surfaces_fitted(left, fused, kept, cell_px=24)
    on_near = np.abs(stepped - near_plane()) < np.abs(stepped - far_plane())
    # the depth edge on each row is the image edge, within 1 px; the grid's lines (rows 0
    # and 24, columns 72 ...) are no region's and keep the fused map
    lines = np.arange(HEIGHT) % 24 == 0
    last_near = np.array([np.flatnonzero(row).max() for row in on_near[~lines]])
    assert np.abs(last_near - (EDGE_COLUMN - 1)).max() <= 1
    assert not on_near[~lines, EDGE_COLUMN + 1:].any()
    assert np.array_equal(stepped[lines], fused[lines])
    inside = (np.abs(COLUMNS - EDGE_COLUMN) > 1) & (edge_regions(left, 24) > 0)
    assert np.abs(stepped - truth)[inside].max() <= 0.1  # each plane within 0.1 px
    assert np.abs(fused - truth)[band].min() > 10  # (and the band was far off before)


def test_regions_too_small_or_too_mixed_keep_the_fused_map():
    labels = np.zeros((HEIGHT, WIDTH), np.int32)
    labels[:3, :3] = 1  # 9 pixels: fewer than MIN_FIT_PIXELS
    labels[10:30, 10:40] = 2  # two surfaces in one region, half and half
    fused = np.full((HEIGHT, WIDTH), 20.0, np.float32)
    fused[10:30, 25:40] = 5.0
    fused[:3, :3] = 7.0 + np.arange(9, dtype=np.float32).reshape(3, 3) * 0.1
    kept = np.ones((HEIGHT, WIDTH), bool)
    planes, fitted = plane_fits(labels, fused, kept)
    assert fitted[1] == 0 and surfaces.MIN_FIT_PIXELS > 9
    held = regions_held(labels, plane_disparity(labels, planes), fitted, fused)
    assert held.tolist() == [False, False, False]  # a plane through both halves holds neither
    assert np.array_equal(surfaces_taken(labels, fused, kept), fused)
    # one surface with a block of 5 % of it off by 5 px: left out of the refit, the plane
    # holds the rest, and the whole region takes it
    fused[10:30, 10:40] = 20.0
    fused[10:15, 10:16] = 25.0
    taken = surfaces_taken(labels, fused, kept)
    planes, fitted = plane_fits(labels, fused, kept)
    assert regions_held(labels, plane_disparity(labels, planes), fitted, fused)[2]
    assert np.abs(taken[10:30, 10:40] - 20.0).max() < 1e-3
    assert np.array_equal(taken[:3, :3], fused[:3, :3])


def test_a_plane_holds_the_pixels_within_one_pixel_of_it_and_half_a_region_is_enough():
    labels = np.zeros((4, 10), np.int32)
    labels[:, :5], labels[:, 5:] = 1, 2
    planes = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.0, 10.0]])
    fitted = np.array([0, 20, 20])
    disparity = np.full((4, 10), 10.0, np.float32)
    disparity[:2, :5] = 11.0  # region 1: half exactly 1 px off (held), half 1.5 px off
    disparity[2:, :5] = 11.5
    disparity[:, 5:8] = 11.5  # region 2: 60 % 1.5 px off: the plane holds 40 %
    plane_px = plane_disparity(labels, planes)
    assert regions_held(labels, plane_px, fitted, disparity).tolist() == [False, True, False]
    assert not regions_held(labels, plane_px, np.array([0, 11, 20]), disparity)[1]  # < 12


def test_regions_are_cells_cut_by_the_image_s_edges():
    flat = np.full((HEIGHT, WIDTH, 3), 128.0)
    labels = edge_regions(flat, 24)  # no edge: the cells inside the grid's lines, from 1
    assert (labels[::24, :] == 0).all() and (labels[:, ::24] == 0).all()
    assert sorted(np.unique(labels)) == list(range(2 * 4 + 1))
    assert labels[1, 1] == labels[23, 23] != labels[1, 25] != labels[25, 1]
    left, _ = two_surfaces()
    labels = edge_regions(left, 24)
    # the image edge near column 50 is label 0, and it splits the cell holding it (48..71)
    assert (labels[:, EDGE_COLUMN - 1:EDGE_COLUMN + 1] == 0).any(axis=1).all()
    assert labels[5, 49] != labels[5, 71] and labels[5, 71] == labels[20, 60]
    assert labels[5, 25] != labels[30, 25]  # cells of different rows


def test_the_rule_s_winner_is_reproduced_from_its_recorded_rows():
    def row(cell, rule, bad1, error, step_ms):
        return {"cell": cell, "rule": rule, "synthetic": {"bad1": bad1},
                "oakd": {"error": error}, "step_s": step_ms / 1000, "default_s": 0.63}
    # bench.surfaces, 2026-12-22 (docs/experiments.md, "The surface step")
    rows = [row(None, "all", 38.79, 5.510, 0),
            row(8, "all", 38.32, 5.489, 58), row(12, "all", 37.84, 5.496, 54),
            row(16, "all", 37.42, 5.504, 57), row(24, "all", 36.93, 5.529, 56),
            row(32, "all", 36.85, 5.553, 57), row(48, "all", 36.90, 5.617, 57),
            row(24, "far", 37.68, 5.553, 61), row(24, "untrusted", 38.25, 5.494, 58)]
    # 48 px: OAK-D error 1.9 % higher, out; 32 px: 0.8 %, in, and the lowest bad-1
    assert (winner(rows)["cell"], winner(rows)["rule"]) == (32, "all")
    # 10 % of the default's time at most: 63 ms in, 64 ms out
    assert winner(rows[:5] + [row(32, "all", 36.0, 5.5, 63)])["synthetic"]["bad1"] == 36.0
    assert winner(rows[:5] + [row(32, "all", 36.0, 5.5, 64)])["cell"] == 24
    assert winner([rows[0], row(8, "all", 38.60, 5.4, 10)])["cell"] is None  # < 0.2 points
    # it raised the OAK-D proxy's error, which issue 46 does not allow: not run by default
    from stereo_cli.methods.sgbm_fused import SURFACE_CELL_PX
    assert SURFACE_CELL_PX is None
