"""bench.surface_seams (the twelfth and thirteenth surface A/Bs) and the grid at an offset it
needs from stereo_cli.methods.surfaces, on hand-made maps: the grid's lines between two
coupled planes take their mean, a depth edge across a line does not, and a second grid
shifted by half a cell gives the first grid's lines their surface."""
import numpy as np
import pytest

from bench import surface_bends
from bench.surface_bends import border_pairs
from bench.surface_seams import seams_taken, two_grids_taken
from stereo_cli.methods import surfaces
from stereo_cli.methods.surfaces import edge_regions, grid_regions

HEIGHT, WIDTH = 48, 96
ROWS, COLUMNS = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
FLAT = np.full((HEIGHT, WIDTH, 3), 128.0, np.float32)  # no image edge: the regions are cells


def test_the_grid_s_lines_start_at_the_offset_and_its_border_pairs_read_them():
    labels = grid_regions(np.zeros((12, 12), bool), 4, 2)
    assert (labels[[2, 6, 10], :] == 0).all() and (labels[:, [2, 6, 10]] == 0).all()
    assert (labels[0:2, 0:2] > 0).all() and labels[0, 0] != labels[0, 3]  # the part cells
    assert np.array_equal(grid_regions(np.zeros((12, 12), bool), 4), edge_regions(
        np.full((12, 12, 3), 128.0, np.float32), 4))  # offset 0: edge_regions' grid
    a, b, (y, x) = border_pairs(labels, 4, 2)
    on_columns = ~np.isin(y, [2, 6, 10])  # a column line's pixels between two cells
    assert set(x[on_columns]) == {2, 6, 10}
    assert np.array_equal(a[on_columns], labels[y[on_columns], x[on_columns] - 1])
    assert np.array_equal(b[on_columns], labels[y[on_columns], x[on_columns] + 1])
    assert len(border_pairs(labels, 4)[0]) == 0  # at offset 0 its lines lie in regions
    assert len(x) == 2 * 3 * 9  # 3 lines each way, 9 pixels of each between cells


def test_a_seam_between_two_coupled_planes_takes_their_mean():
    labels = edge_regions(FLAT, 48)  # two cells, the grid line at column 48
    kept = np.ones((HEIGHT, WIDTH), bool)
    plane = (0.1 * COLUMNS + 20).astype(np.float32)
    fused = plane + np.where(COLUMNS < 48, 0.3, -0.3).astype(np.float32)  # 0.6 px apart
    fused[:, 48] = 99.0  # the line's own pixels: fitted by neither cell
    bent = surface_bends.bent_surfaces_taken(labels, fused, kept, 48)
    seamed, took = seams_taken(labels, fused, kept, 48)
    assert (bent[:, 48] == 99.0).all()  # the shipped step leaves the line as it was
    # the two bent planes lie symmetrically about the true one: their mean is on it
    assert np.allclose(seamed[1:, 48], 0.1 * 48 + 20, atol=1e-4)
    assert seamed[0, 48] == 99.0 and not took[0, 48]  # the row line: no cell above it
    off_line = COLUMNS != 48
    assert np.array_equal(seamed[off_line], bent[off_line]) and took[1:, 48].all()


def test_a_depth_edge_on_a_grid_line_is_no_seam():
    labels = edge_regions(FLAT, 48)
    kept = np.ones((HEIGHT, WIDTH), bool)
    fused = np.where(COLUMNS < 48, 30.0, 10.0).astype(np.float32)  # planes 20 px apart
    fused[:, 48] = 30.0
    seamed, took = seams_taken(labels, fused, kept, 48)
    assert np.array_equal(seamed, fused) and not took[:, 48].any()


@pytest.mark.parametrize("two_grids", [
    lambda *args: two_grids_taken(*args),  # bent
    lambda *args: surfaces.surfaces_fitted(*args)])  # plain: the step as it ships
def test_the_shifted_grid_gives_the_first_grid_s_lines_their_surface(two_grids):
    plane = (0.1 * COLUMNS + 0.05 * ROWS + 20).astype(np.float32)
    first_lines = (ROWS % 16 == 0) | (COLUMNS % 16 == 0)
    second_lines = (ROWS % 16 == 8) | (COLUMNS % 16 == 8)
    fused = np.where(first_lines, plane + 5.0, plane).astype(np.float32)
    kept = ~first_lines  # the wrong pixels are SGBM's holes: fitted by no grid
    out = two_grids(FLAT, fused, kept, 16)
    covered = ~(first_lines & second_lines)  # on neither grid's lines, or on one only
    assert np.allclose(out[covered], plane[covered], atol=1e-3)
    assert np.array_equal(out[~covered], fused[~covered])  # on both: no region takes them


def a_plane_partly_off():
    """(fused, kept, each 16 px grid's step alone over it: the grid at 0, shifted by 8, and the
    shifted grid's labels): a plane, 0.6 px off right of column 40, so that every cell's plane
    holds on either side."""
    fused = (0.2 * COLUMNS + 30).astype(np.float32)
    fused[:, 40:] += 0.6
    kept = np.ones((HEIGHT, WIDTH), bool)
    second_labels = grid_regions(np.zeros((HEIGHT, WIDTH), bool), 16, 8)
    return (fused, kept, surfaces.surfaces_taken(edge_regions(FLAT, 16), fused, kept),
            surfaces.surfaces_taken(second_labels, fused, kept), second_labels)


def test_two_grids_average_where_both_took_a_plane_and_keep_one_where_only_one_did():
    fused, kept, first, second, second_labels = a_plane_partly_off()
    out = surfaces.surfaces_fitted(FLAT, fused, kept, 16)
    both = (edge_regions(FLAT, 16) > 0) & (second_labels > 0)
    assert np.allclose(out[both], 0.5 * (first[both] + second[both]), atol=1e-6)
    only_second = (edge_regions(FLAT, 16) == 0) & (second_labels > 0)
    assert np.array_equal(out[only_second], second[only_second])


def test_a_cell_s_tent_is_the_product_of_the_distances_from_its_lines():
    from bench.surface_grids import cell_tent
    tent = cell_tent(6, 8, 4, 1)  # lines at rows and columns 1, 5
    assert tent[1].max() == 0 and tent[:, 5].max() == 0
    assert tent[3, 3] == 2 * 2  # the middle of a cell: 2 px from each line
    assert tent[0, 0] == 1 * 1 and tent[2, 4] == 1 * 1  # one px from a row and a column line
    assert tent[3, 7] == 2 * 2  # column 7: 2 px from line 5 (and from line 9 beyond)


def test_grids_with_equal_weights_are_the_step_and_tents_lean_to_the_cell_s_middle():
    from bench.surface_grids import grids_taken
    fused, kept, first, second, _ = a_plane_partly_off()
    shipped = surfaces.surfaces_fitted(FLAT, fused, kept, 16)
    assert np.allclose(grids_taken(FLAT, fused, kept, 16, 2, False), shipped, atol=1e-5)
    tented = grids_taken(FLAT, fused, kept, 16, 2, True)
    # row 20, column 31: 1 px from the first grid's line at 32 (its tent 4 x 1 = 4), 7 px
    # from the second's at 24 and 4 from its row line at 24 (7 x 4 = 28)
    assert tented[20, 31] == pytest.approx((4 * first[20, 31] + 28 * second[20, 31]) / 32,
                                           abs=1e-5)
    # on the first grid's line only the second's plane counts; no grid takes both lines' cross
    assert tented[20, 32] == pytest.approx(second[20, 32], abs=1e-6)
    assert tented[24, 32] == fused[24, 32]
    truth = (0.2 * COLUMNS + 30).astype(np.float32)
    three = grids_taken(FLAT, truth, kept, 16, 3, True)  # offsets 0, 5, 10
    assert np.allclose(three[1:, 1:], truth[1:, 1:], atol=1e-3)  # exact planes everywhere


def test_the_share_a_plane_must_hold_is_the_step_s_to_set():
    plane = (0.1 * COLUMNS + 20).astype(np.float32)
    off = COLUMNS % 24 < 7  # 6 or 7 of each cell's 23 columns: 26-30 % of it
    fused = np.where(off, plane + 5.0, plane).astype(np.float32)
    kept = ~off  # not fitted: each plane holds 70-74 % of its region
    middle = off & (COLUMNS >= 24) & (COLUMNS < 72) & (ROWS % 12 != 0)  # off both grids' lines
    strict = surfaces.surfaces_fitted(FLAT, fused, kept, 24, 0.8)
    assert np.array_equal(strict[middle], fused[middle])
    loose = surfaces.surfaces_fitted(FLAT, fused, kept, 24, 0.6)
    assert np.allclose(loose[middle], plane[middle], atol=1e-3)
    assert np.array_equal(surfaces.surfaces_fitted(FLAT, fused, kept, 24),
                          surfaces.surfaces_fitted(FLAT, fused, kept, 24, 0.5))


def test_a_second_refit_settles_a_plane_a_first_one_left_between_two_surfaces():
    labels = np.zeros((HEIGHT, WIDTH), np.int32)
    labels[5:45, 10:60] = 1  # 2,000 pixels
    plane = (0.05 * COLUMNS - 0.02 * ROWS + 15).astype(np.float32)
    phase = (COLUMNS + ROWS) % 5
    # a fifth 3 px off, a fifth 1.4 px off: the first fit lies about 0.9 px off, within 1 px
    # of the truth and of the 1.4 px fifth; the refit over those about 0.35 px off, beyond
    # 1 px of that fifth, so a second refit is over the true pixels alone
    off_px = np.where(phase == 0, 3.0, np.where(phase == 1, 1.4, 0.0))
    fused = (plane + off_px).astype(np.float32)
    kept = np.ones((HEIGHT, WIDTH), bool)
    once, _ = surfaces.plane_fits(labels, fused, kept)
    twice, fitted = surfaces.plane_fits(labels, fused, kept, 2)
    inside = labels == 1
    once_px = surfaces.plane_disparity(labels, once)[inside]
    assert np.abs(once_px - plane[inside]).mean() > 0.25
    assert np.allclose(twice[1], [0.05, -0.02, 15.0], atol=1e-4)
    assert fitted[1] == (inside & (phase >= 2)).sum()  # the true three fifths
    assert np.array_equal(surfaces.plane_fits(labels, fused, kept, 1)[0], once)
    # one refit unless asked (what the bench's bent planes and boundaries sum)
    assert np.array_equal(surfaces.solved_planes(surfaces.inlier_sums(labels, fused, kept))[0],
                          once)
