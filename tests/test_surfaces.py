"""stereo_cli.methods.surfaces on hand-made maps: planes recovered exactly, a fattened band
put back onto the image's edge, regions too small or too mixed left as they were, and the
A/B's choice reproduced from its recorded table (docs/experiments.md)."""
import numpy as np
import pytest

from bench import surface_bends
from bench.surface_boundaries import occlusions_filled, row_neighbours
from bench.surfaces import planes_taken, winner
from stereo_cli.methods import surfaces
from stereo_cli.methods.surfaces import (edge_regions, grid_regions, image_edges,
                                         plane_disparity, plane_fits, regions_held,
                                         surfaces_fitted, surfaces_taken)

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
    # the depth edge on each row is the image edge, within 1 px, on the grid's lines too
    # (rows 0 and 24, columns 24, 48, 72 lie in the shifted grid's cells)
    last_near = np.array([np.flatnonzero(row).max() for row in on_near])
    assert np.abs(last_near - (EDGE_COLUMN - 1)).max() <= 1
    assert not on_near[:, EDGE_COLUMN + 1:].any()
    on_both_grids_lines = ((ROWS % 24 == 0) | (COLUMNS % 24 == 0)) & \
        ((ROWS % 24 == 12) | (COLUMNS % 24 == 12))
    assert np.array_equal(stepped[on_both_grids_lines], fused[on_both_grids_lines])
    in_a_region = (edge_regions(left, 24) > 0) | \
        (grid_regions(image_edges(left), 24, 12) > 0)
    inside = (np.abs(COLUMNS - EDGE_COLUMN) > 1) & in_a_region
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
    # exactly MIN_FIT_PIXELS pixels are enough for a plane (3 x 4: 12)
    labels[:3, 3] = 1
    assert surfaces.MIN_FIT_PIXELS == 12 and (labels == 1).sum() == 12
    fused[:3, :4] = 7.0 + 0.1 * COLUMNS[:3, :4] + 0.3 * ROWS[:3, :4]
    planes, fitted = plane_fits(labels, fused, kept)
    assert fitted[1] == 12 and np.allclose(planes[1], [0.1, 0.3, 7.0], atol=1e-5)


def test_the_refit_s_sums_weigh_each_pixel_by_its_trust():
    labels = np.zeros((4, 10), np.int32)
    labels[1:3, 1:9] = 1  # two rows of 8
    plane = (2.0 + 0.5 * COLUMNS[:4, :10] - 0.25 * ROWS[:4, :10]).astype(np.float32)
    trust = np.zeros((4, 10), np.float32)
    trust[1, 1:9], trust[2, 1:9] = 1.0, 0.5  # the second row at half the weight
    sums = surfaces.inlier_sums(labels, plane, trust)  # (weighing 12: enough for a plane)
    assert sums[1, 0] == pytest.approx(8 * 1.0 + 8 * 0.5)  # the sum of the weights
    xs = np.arange(1, 9, dtype=np.float64)
    assert sums[1, 1] == pytest.approx(1.5 * xs.sum())  # the sum of w x
    assert sums[1, 2] == pytest.approx(1.0 * 8 * 1 + 0.5 * 8 * 2)  # the sum of w y
    assert np.array_equal(surfaces.inlier_sums(labels, plane, trust > 0)[1, :3],
                          [16, 2 * xs.sum(), 8 + 16])  # as booleans: every weight 1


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
    assert regions_held(labels, plane_px, np.array([0, 12, 20]), disparity)[1]  # 12 is enough
    # a stricter share: region 1's half is not enough for 0.6; region 2's 40 % is for 0.4
    assert regions_held(labels, plane_px, fitted, disparity, 0.6).tolist() == [False] * 3
    assert regions_held(labels, plane_px, fitted, disparity, 0.4).tolist() == [False, True, True]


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
                "oakd": {"error": error}, "step_s": step_ms / 1000, "default_s": 0.40}
    # bench.surfaces' second A/B, 2026-12-22 (docs/experiments.md, "The surface step")
    rows = [row(None, "all", 31.90, 5.510, 0),
            row(8, "all", 31.34, 5.489, 39), row(12, "all", 30.84, 5.496, 27),
            row(16, "all", 30.47, 5.504, 28), row(24, "all", 29.91, 5.529, 36),
            row(32, "all", 29.77, 5.553, 36), row(16, "occluded", 30.47, 5.498, 52),
            row(24, "occluded", 29.91, 5.525, 61)]
    # 24 and 32 px raise the OAK-D error (no slack): out; 16 px occluded is over the time
    assert (winner(rows)["cell"], winner(rows)["rule"]) == (16, "all")
    # the OAK-D error equal to the default's is in
    assert winner(rows + [row(24, "far", 30.0, 5.510, 30)])["rule"] == "far"
    # 10 % of the default's time at most: 40 ms in, 41 ms out
    assert winner(rows[:4] + [row(32, "all", 30.0, 5.5, 40)])["synthetic"]["bad1"] == 30.0
    assert winner(rows[:4] + [row(32, "all", 30.0, 5.5, 41)])["cell"] == 16
    assert winner([rows[0], row(8, "all", 31.71, 5.4, 10)])["cell"] is None  # < 0.2 points
    assert winner([rows[0], row(8, "all", 31.70, 5.4, 10)])["cell"] == 8


def ab_row(cell, rule, bad1, error, step_ms, default_s):
    """A recorded bench.surfaces row, as winner() reads it."""
    return {"cell": cell, "rule": rule, "synthetic": {"bad1": bad1},
            "oakd": {"error": error}, "step_s": step_ms / 1000, "default_s": default_s}


# bench.surfaces' twelfth to sixteenth A/Bs, 2026-12-22, eighth session (docs/experiments.md):
# (cell, rule, synthetic bad-1, OAK-D error, step ms), the default's time, and the rows that
# win (of the whole table, then of its first rows only where a second check says so)
LATER_A_BS = {
    # seams gain under 0.2 points; twogrids adds 44 ms against 10 % of 0.33 + 0.044 s
    "twelfth": ([(16, "bend1", 44.51, 5.502, 44), (16, "seams", 44.42, 5.499, 45),
                 (12, "seams", 44.69, 5.491, 54), (16, "twogrids", 44.12, 5.478, 88)],
                0.33, [(4, 0)]),
    # 24 px twoplain wins; without it, 16 px plain (0.21 points)
    "thirteenth": ([(16, "bend1", 42.18, 5.502, 45), (16, "twogrids", 41.69, 5.478, 117),
                    (12, "twogrids", 42.30, 5.463, 101), (16, "twoplain", 41.97, 5.477, 47),
                    (24, "twoplain", 41.52, 5.493, 48)], 0.32, [(5, 4), (4, 3)]),
    # no winner: three grids gain 0.15-0.18 points, 32 px raises the error
    "fourteenth": ([(24, "twoplain", 30.54, 5.493, 54), (24, "tent", 30.49, 5.493, 39),
                    (32, "tent", 30.13, 5.531, 42), (24, "threegrids", 30.39, 5.475, 57),
                    (24, "threetent", 30.36, 5.477, 59)], 0.36, [(5, 0)]),
    "fifteenth": ([(24, "twoplain", 36.66, 5.493, 31), (24, "share40", 36.90, 5.488, 33),
                   (24, "share60", 36.60, 5.508, 33), (24, "reedge", 36.52, 5.513, 53)],
                  0.30, [(4, 0)]),
    # refit3 (recorded for the next session); refit2 qualifies too
    "sixteenth": ([(24, "twoplain", 35.90, 5.493, 35), (24, "refit2", 35.61, 5.489, 36),
                   (24, "refit3", 35.50, 5.491, 48)], 0.33, [(3, 2), (2, 1)]),
}


def test_the_seventeenth_a_b_gates_on_the_board_pairs_too():
    # bench.surfaces' seventeenth A/B, 2026-12-22, ninth session: (cell, rule, synthetic
    # bad-1, OAK-D error, step ms, the board pairs' error), the default's time 0.34 s
    table = [(24, "twoplain", 43.80, 5.493, 32, 9.033), (24, "refit3", 43.61, 5.491, 41, 9.007),
             (24, "refit2", 43.61, 5.489, 36, 9.008), (24, "threegrids", 43.52, 5.475, 55, 9.003),
             (16, "twoplain", 44.15, 5.477, 30, 8.956)]
    rows = [dict(ab_row(*row[:5], 0.34), boards={"error": row[5]}) for row in table]
    assert winner(rows) is rows[3]  # 0.28 points; refit3 and refit2 gain 0.19
    assert winner(rows[:3]) is rows[0]
    rows[3]["boards"]["error"] = 9.034  # the second real set's proxy worse: out
    assert winner(rows) is rows[0]
    rows[0]["boards"] = None  # no board pairs (a clone without them): no gate
    assert winner(rows) is rows[3]


@pytest.mark.parametrize("name", LATER_A_BS)
def test_the_later_a_b_s_choices_are_reproduced_from_their_rows(name):
    table, default_s, wins = LATER_A_BS[name]
    rows = [ab_row(*row, default_s) for row in table]
    for first_rows, winning in wins:
        assert winner(rows[:first_rows]) is rows[winning]


def test_the_thirteenth_a_b_s_winner_is_what_sgbm_fused_runs():
    from stereo_cli.methods.sgbm_fused import SURFACE_CELL_PX
    assert SURFACE_CELL_PX == 24  # two plain grids at 24 px


def test_an_occluded_run_takes_the_background_plane_on_its_left():
    labels = np.zeros((3, 30), np.int32)
    labels[:, :10], labels[:, 14:] = 1, 2  # columns 10..13: no region's
    planes = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 10.0], [0.0, 0.5, 20.0]])
    taken = labels > 0
    surfaced = np.full((3, 30), 15.0, np.float32)  # what the fused map says in the run
    kept = taken.copy()
    filled = occlusions_filled(labels, planes, taken, surfaced, kept)
    # each pixel of the run: the left (far) plane there, 10 + 0.1 x
    expected = surfaced.copy()
    expected[:, 10:14] = 10 + 0.1 * np.arange(10, 14)
    np.testing.assert_allclose(filled, expected, atol=1e-5)
    # a pixel SGBM kept keeps its value; the foreground on the left is no occlusion
    kept[1, 11] = True
    assert occlusions_filled(labels, planes, taken, surfaced, kept)[1, 11] == 15.0
    mirrored = planes[[0, 2, 1]]
    assert np.array_equal(occlusions_filled(labels, mirrored, taken, surfaced, taken),
                          surfaced)


def test_an_occluded_run_is_no_wider_than_its_jump_and_the_jump_is_more_than_a_pixel():
    def filled_run(width_px, far_px, near_px):
        labels = np.zeros((1, 40), np.int32)
        labels[0, :5], labels[0, 5 + width_px:] = 1, 2
        planes = np.array([[0, 0, 0], [0, 0, far_px], [0, 0, near_px]], np.float64)
        surfaced = np.full((1, 40), 99.0, np.float32)
        taken = labels > 0
        out = occlusions_filled(labels, planes, taken, surfaced, taken)
        return out[0, 5:5 + width_px]
    assert (filled_run(12, 10.0, 20.0) == 10.0).all()  # 12 = the jump of 10 + 2 px
    assert (filled_run(13, 10.0, 20.0) == 99.0).all()  # wider: not an occlusion
    assert (filled_run(2, 10.0, 11.0) == 99.0).all()  # a jump of 1 px (INLIER_PX)
    assert (filled_run(2, 10.0, 11.01) == 10.0).all()
    # a run with no region on one side of it is left alone
    labels = np.zeros((1, 20), np.int32)
    labels[0, 10:] = 1
    planes = np.array([[0, 0, 0], [0, 0, 30.0]])
    surfaced = np.full((1, 20), 5.0, np.float32)
    assert np.array_equal(occlusions_filled(labels, planes, labels > 0, surfaced,
                                            labels > 0), surfaced)


def test_row_neighbours_are_the_nearest_taken_columns_each_side():
    taken = np.array([[False, True, False, False, True, False]])
    left_x, right_x = row_neighbours(taken)
    assert left_x.tolist() == [[-1, 1, 1, 1, 4, 4]]
    assert right_x.tolist() == [[1, 1, 4, 4, 4, 6]]


def test_the_step_fills_occluded_runs_only_when_asked():
    labels = np.zeros((HEIGHT, 30), np.int32)
    labels[:, :10], labels[:, 14:] = 1, 2
    fused = np.where(np.arange(30) < 12, 10.0, 20.0).astype(np.float32)[None].repeat(HEIGHT, 0)
    kept = labels > 0  # the run between the two regions: SGBM's hole
    plain = surfaces_taken(labels, fused, kept)
    filled = planes_taken(labels, fused, kept, "occluded")
    assert np.array_equal(plain[:, 10:14], fused[:, 10:14])
    assert np.allclose(filled[:, 10:14], 10.0) and np.array_equal(filled[:, :10], plain[:, :10])


def test_a_plane_that_reaches_below_zero_gives_zero_there():
    labels = np.ones((HEIGHT, WIDTH), np.int32)
    fused = (0.5 - 0.02 * COLUMNS).astype(np.float32)  # the far wall's noise, fitted exactly
    taken = surfaces_taken(labels, fused, np.ones((HEIGHT, WIDTH), bool))
    assert taken.min() == 0.0
    np.testing.assert_allclose(taken, np.maximum(fused, 0), atol=1e-4)


def test_an_edge_is_a_step_of_41_grey_levels_not_40():
    # blurred by [1 2 1] / 4, a step of h makes Sobel magnitudes 4 x round(3 h / 4): 124 for
    # 41 (over the high threshold, 120), 120 for 40 (not over it); from black, which the
    # image's clip to 0..255 leaves black
    def cut_columns(step):
        grey = np.where(COLUMNS < EDGE_COLUMN, 0.0, float(step))
        labels = edge_regions(np.repeat(grey[..., None], 3, axis=2), cell_px=HEIGHT)
        return sorted(set(np.flatnonzero((labels[1:-1] == 0).all(axis=0))) - {0, HEIGHT})
    assert cut_columns(41) in ([EDGE_COLUMN - 1], [EDGE_COLUMN])
    assert cut_columns(40) == []


def test_every_label_gets_a_plane_even_the_last_without_trusted_pixels():
    labels = np.zeros((HEIGHT, WIDTH), np.int32)
    labels[:, :40], labels[:, 40:70], labels[:, 70:] = 1, 2, 3
    trusted = labels < 3  # the highest label has none
    planes, fitted = plane_fits(labels, np.full((HEIGHT, WIDTH), 9.0, np.float32), trusted)
    assert planes.shape == (4, 3) and fitted.tolist() == [0, HEIGHT * 40, HEIGHT * 30, 0]


def test_the_third_a_b_counts_only_what_a_candidate_adds_to_the_default_s_own_step():
    def row(cell, bad1, step_ms):
        return {"cell": cell, "rule": "merged", "synthetic": {"bad1": bad1},
                "oakd": {"error": 5.5}, "step_s": step_ms / 1000, "default_s": 0.40}
    baseline = row(16, 30.0, 28)  # 10 % of 0.428 s: 42.8 ms more at most
    assert winner([baseline, row(16, 29.0, 70)])["step_s"] == 0.070
    assert winner([baseline, row(16, 29.0, 71)]) is baseline


def test_merged_components_join_every_chain_of_pairs():
    from bench.surface_boundaries import merged_components
    component = merged_components(7, np.array([5, 2, 3]), np.array([3, 1, 6]))
    assert component.tolist() == [0, 1, 1, 3, 4, 3, 3]


def test_regions_on_one_plane_across_a_grid_line_take_one_plane_and_the_line_too():
    from bench.surfaces import merged_planes_taken
    labels = np.zeros((HEIGHT, WIDTH), np.int32)
    labels[:, 1:24], labels[:, 25:48], labels[:, 49:72] = 1, 2, 3  # grid lines at 24, 48
    plane = (5.0 + 0.1 * COLUMNS).astype(np.float32)
    fused = plane + np.random.default_rng(5).normal(0, 0.2, plane.shape).astype(np.float32)
    fused[:, 49:72] = 40.0  # region 3: another surface
    taken = merged_planes_taken(labels, fused, np.ones(fused.shape, bool), 24)
    assert np.abs(taken[:, 1:48] - plane[:, 1:48]).max() < 0.1  # one plane, the line too
    assert np.allclose(taken[:, 49:72], 40.0, atol=1e-3)
    assert np.array_equal(taken[:, 48], fused[:, 48])  # between two surfaces: as it was


def test_values_above_255_are_white_not_wrapped():
    grey = np.where(COLUMNS < EDGE_COLUMN, 0.0, 255.0)
    bright = np.where(COLUMNS < EDGE_COLUMN, 0.0, 300.0)  # a float image out of range
    as_rgb = [np.repeat(g[..., None], 3, axis=2) for g in (grey, bright)]
    assert np.array_equal(edge_regions(as_rgb[1], 24), edge_regions(as_rgb[0], 24))


def test_weighted_sums_and_a_faint_pixel_off_a_row_still_fix_a_plane():
    # twelve kept pixels on one row of the plane d = 2 x + 5 y + 3, and one pixel off the
    # row at weight 1e-4: the weights' sums by hand, and the plane they fix
    xs, ys = np.append(np.arange(12.0), 4.0), np.append(np.zeros(12), 1.0)
    ds = 2 * xs + 5 * ys + 3
    weight = np.append(np.ones(12), 1e-4)
    label = np.ones(13, np.int64)
    sums = surfaces.normal_sums(label, xs, ys, ds, 2, weight)
    assert np.allclose(sums[1, :3], [12.0001, 66.0004, 1e-4])  # sum of w, w x, w y
    assert np.allclose(sums[1, 8], 2 * 66 + 3 * 12 + 16e-4)  # sum of w d
    assert not sums[0].any()
    planes, fitted = surfaces.solved_planes(sums)
    assert np.allclose(planes[1], [2.0, 5.0, 3.0], atol=1e-6) and fitted[1] == 12
    # the row alone fixes no plane
    _, fitted = surfaces.solved_planes(surfaces.normal_sums(label[:12], xs[:12], ys[:12],
                                                            ds[:12], 2))
    assert fitted[1] == 0


def test_holes_no_held_cell_covers_take_the_coarser_grid_s_plane():
    from bench.surface_grids import holes_filled
    flat = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)  # no edges: the regions are cells
    truth = (0.1 * COLUMNS + 0.05 * ROWS + 20).astype(np.float32)
    fused, kept = truth.copy(), np.ones((HEIGHT, WIDTH), bool)
    hole = (slice(17, 32), slice(17, 32))  # one 16 px cell's inside, none of it kept
    fused[hole], kept[hole] = 40.0, False
    filled = holes_filled(flat, fused, kept, 16, 48)
    assert np.allclose(filled[hole], truth[hole], atol=1e-3)  # the 48 px cell's plane
    outside = np.ones((HEIGHT, WIDTH), bool)
    outside[hole] = False
    assert np.array_equal(filled[outside], surfaces_taken(
        edge_regions(flat, 16), fused, kept)[outside])
    assert np.array_equal(holes_filled(flat, fused, kept, 16, 16), surfaces_taken(
        edge_regions(flat, 16), fused, kept))  # nothing left for the same grid


def two_planes(jump_column: int) -> np.ndarray:
    """d = 30 px left of jump_column, 10 px from it on (a depth edge inside a 48 px cell)."""
    return np.where(COLUMNS < jump_column, 30.0, 10.0).astype(np.float32)


def test_a_jump_far_from_every_image_edge_cuts_its_region():
    from bench.surfaces import jump_cut_regions
    flat = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)  # no image edge: the cells alone
    fused, kept = two_planes(36), np.ones((HEIGHT, WIDTH), bool)  # 35 near columns of 47
    labels = edge_regions(flat, 48)
    flattened = surfaces_taken(labels, fused, kept)
    assert np.allclose(flattened[1:47, 36:48], 30.0)  # the near plane took the whole cell
    cut = jump_cut_regions(labels, fused, 48, 6)
    assert (cut[1:47, 35:37] == 0).all() and cut[10, 20] != cut[10, 42] > 0
    taken = surfaces_taken(cut, fused, kept)
    assert np.allclose(taken, fused)  # each side keeps its own surface


def test_a_jump_beside_an_image_edge_is_no_cut_and_its_band_goes_back():
    from bench.surfaces import jump_cut_regions
    left = np.where(COLUMNS[..., None] < 26, 200.0, 50.0).repeat(3, -1).astype(np.float32)
    fused, kept = two_planes(28), np.ones((HEIGHT, WIDTH), bool)  # fattened 2 px past it
    labels = edge_regions(left, 48)
    assert np.array_equal(jump_cut_regions(labels, fused, 48, 3) > 0, labels > 0)
    taken = surfaces_taken(jump_cut_regions(labels, fused, 48, 3), fused, kept)
    assert np.allclose(taken[1:47, 27:28], 10.0)  # the band took the background's plane


def test_a_quadric_follows_a_curved_surface_and_a_thin_region_takes_its_plane():
    from bench.surface_quadrics import quadrics_taken
    flat = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)
    labels = edge_regions(flat, 48)  # two 47x47 cells
    u, v = COLUMNS % 48, ROWS % 48
    curved = (40 + 0.3 * u - 0.2 * v + 0.01 * u * u + 0.004 * u * v - 0.006 * v * v)
    curved = curved.astype(np.float32)
    kept = np.ones((HEIGHT, WIDTH), bool)
    fused = curved.copy()
    fused[10:16, 10:16] += 10.0  # a blob 10 px off the surface
    assert np.allclose(quadrics_taken(labels, fused, kept, 48)[labels > 0],
                       curved[labels > 0], atol=1e-3)  # recovered in each cell, blob and all
    flattened = surfaces_taken(labels, fused, kept)
    assert np.array_equal(flattened, fused)  # no plane holds half of either cell
    thin = np.zeros_like(labels)
    thin[5:7, 10:40] = 1  # two rows: no quadric, the plane of its 60 pixels
    plane = (0.5 * COLUMNS + 0.25 * ROWS + 3).astype(np.float32)
    assert np.allclose(quadrics_taken(thin, plane + 0.5, kept, 48)[5:7, 10:40],
                       plane[5:7, 10:40] + 0.5, atol=1e-4)
    assert np.array_equal(quadrics_taken(thin, plane, kept, 48)[thin == 0], plane[thin == 0])


def test_bent_planes_meet_at_their_border_and_a_depth_edge_is_no_coupling():
    flat = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)
    labels = edge_regions(flat, 48)  # two cells side by side, the grid line at column 48
    kept = np.ones((HEIGHT, WIDTH), bool)
    plane = (0.1 * COLUMNS + 20).astype(np.float32)
    offset = np.where(COLUMNS < 48, 0.3, -0.3).astype(np.float32)  # 0.6 px apart at 48

    def seam(stiffness):
        out = surface_bends.bent_surfaces_taken(labels, plane + offset, kept, 48, stiffness)
        return float(np.abs(out[1:, 47] + 0.1 - out[1:, 49] + 0.1).max())  # both at column 48
    assert np.array_equal(surface_bends.bent_surfaces_taken(labels, plane + offset, kept, 48, 0.0),
                          surfaces_taken(labels, plane + offset, kept))
    assert seam(0.0) == pytest.approx(0.6, abs=1e-4)
    assert seam(10.0) < seam(1.0) < 0.55
    jump = np.where(COLUMNS < 48, 30.0, 10.0).astype(np.float32)  # planes 20 px apart
    assert np.array_equal(surface_bends.bent_surfaces_taken(labels, jump, kept, 48, 10.0),
                          surfaces_taken(labels, jump, kept))


def test_border_pairs_read_the_pixels_next_to_each_grid_line():
    labels = np.arange(1, 82, dtype=np.int32).reshape(9, 9)  # every pixel its own label
    labels[::4, :] = 0  # the grid of 4 px cells: lines at rows and columns 0, 4, 8
    labels[:, ::4] = 0
    a, b, (y, x) = surface_bends.border_pairs(labels, 4)
    sides = [1, 2, 3, 5, 6, 7]
    assert a.tolist() == [r * 9 + 4 for r in sides] + [3 * 9 + c + 1 for c in sides]
    assert b.tolist() == [r * 9 + 6 for r in sides] + [5 * 9 + c + 1 for c in sides]
    assert y.tolist() == sides + [4] * 6 and x.tolist() == [4] * 6 + sides


def test_two_held_regions_couple_where_their_planes_agree_on_half_their_border():
    labels = np.zeros((6, 9), np.int32)  # 4 px cells: the column line 4 and the row line 4
    labels[[1, 2, 3, 5], 1:4], labels[[1, 2, 3, 5], 5:8] = 1, 2  # a border of 4 pixels
    held = np.array([False, True, True])
    agreeing = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.0, 10.5]])
    borders = surface_bends.coupled_borders(labels, agreeing, held, 4)
    a, b = borders.first[borders.pair], borders.second[borders.pair]
    x, y = borders.x, borders.y
    assert a.tolist() == [1] * 4 and b.tolist() == [2] * 4  # 4 is enough
    assert y.tolist() == [1, 2, 3, 5] and x.tolist() == [4] * 4
    one_row = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.75, 10.0]])
    assert len(surface_bends.coupled_borders(labels, one_row, held, 4).x) == 0  # 1 of 4 agree
    half = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 0.5, 10.0]])  # rows 1, 2 agree
    assert len(surface_bends.coupled_borders(labels, half, held, 4).x) == 4  # half is enough
    assert len(surface_bends.coupled_borders(labels, agreeing, np.array([False, True, False]),
                                        4).x) == 0  # a region not held couples with none


def test_the_bent_planes_are_the_joint_least_squares_at_a_border_pixel_s_weight_of_one():
    flat = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)
    labels = edge_regions(flat, 48)
    fused = (0.1 * COLUMNS + 20 + np.where(COLUMNS < 48, 0.3, -0.3)).astype(np.float32)
    bent = surface_bends.bent_surfaces_taken(labels, fused, np.ones((HEIGHT, WIDTH), bool), 48)
    # the same least squares, dense: each region's pixels, then each border pixel's
    # difference of the two planes at weight 1 (the rows 1..47 of the column line 48)
    rows = []
    for region, sign in ((1, 0), (2, 3)):
        ys, xs = np.nonzero(labels == region)
        block = np.zeros((len(xs), 6))
        block[:, sign:sign + 3] = np.stack([xs, ys, np.ones_like(xs)], -1)
        rows.append((block, fused[ys, xs]))
    border_y = np.arange(1, HEIGHT, dtype=np.float64)
    f = np.stack([np.full_like(border_y, 48.0), border_y, np.ones_like(border_y)], -1)
    rows.append((np.concatenate([f, -f], -1), np.zeros_like(border_y)))
    system = np.concatenate([r[0] for r in rows])
    target = np.concatenate([r[1] for r in rows])
    theta = np.linalg.lstsq(system, target, rcond=None)[0]
    reference = plane_disparity(labels, np.array([[0.0, 0.0, 0.0], theta[:3], theta[3:]]))
    assert np.allclose(bent[labels > 0], reference[labels > 0], atol=1e-3)


def test_a_map_with_no_inner_grid_line_has_no_pairs_and_no_bend():
    left = np.random.default_rng(2).uniform(0, 255, (17, 17, 3)).astype(np.float32)
    fused = (0.2 * COLUMNS[:17, :17] + 9).astype(np.float32)
    kept = np.ones((17, 17), bool)
    a, b, (y, x) = surface_bends.border_pairs(edge_regions(left, 16), 16)
    assert len(a) == len(b) == len(y) == len(x) == 0
    assert np.array_equal(surface_bends.bent_surfaces_taken(edge_regions(left, 16), fused,
                                                            kept, 16),
                          surfaces_taken(edge_regions(left, 16), fused, kept))
    for size in (17, 5, 1):  # the shipped step on maps smaller than its cells
        assert np.allclose(surfaces_fitted(left[:size, :size], fused[:size, :size],
                                           kept[:size, :size]), fused[:size, :size], atol=1e-4)
