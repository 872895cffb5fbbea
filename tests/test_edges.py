"""The edge step (stereo_cli.methods.edges): depth edges moved onto the image's edges."""
import numpy as np
import pytest

from stereo_cli.methods.edges import (BAND_RADIUS_PX, COLOUR_VARIANCE_FLOOR, SIDE_RADIUS_PX,
                                      SWITCH_MARGIN, edge_band, foreground_side, side_model,
                                      snapped_to_image_edges, window_sum)

HEIGHT, WIDTH, IMAGE_EDGE = 40, 80, 40  # the foreground begins at column IMAGE_EDGE
NEAR_PX, FAR_PX = 20.0, 5.0


def edge_scene(fattened_px: int, seed: int = 0, grey: bool = False):
    """(left image, disparity): a textured dark background left of IMAGE_EDGE, a textured
    bright foreground from it, and a map whose jump is fattened_px columns left of the image
    edge (> 0: the foreground fattened into the background; < 0: the background into it)."""
    rng = np.random.default_rng(seed)
    image = np.where(np.arange(WIDTH)[None, :] < IMAGE_EDGE, 60.0, 190.0) + \
        rng.normal(0, 12, (HEIGHT, WIDTH))
    image = np.repeat(image[..., None], 3, axis=2) * np.array([1.0, 0.9, 0.8]) \
        if not grey else image
    disparity = np.where(np.arange(WIDTH)[None, :] < IMAGE_EDGE - fattened_px, FAR_PX, NEAR_PX)
    return image.astype(np.float32), np.repeat(disparity, HEIGHT, axis=0).astype(np.float32)


def jump_columns(disparity: np.ndarray) -> np.ndarray:
    """Each row's first column nearer than the middle of the two depths."""
    return np.argmax(disparity > (NEAR_PX + FAR_PX) / 2, axis=1)


@pytest.mark.parametrize("fattened_px", [3, 2, 1, -2, -3])
@pytest.mark.parametrize("grey", [False, True])
def test_a_fattened_edge_lands_within_a_pixel_of_the_image_edge(fattened_px, grey):
    image, disparity = edge_scene(fattened_px, grey=grey)
    assert np.all(jump_columns(disparity) == IMAGE_EDGE - fattened_px)
    snapped = snapped_to_image_edges(image, disparity)
    assert np.all(np.abs(jump_columns(snapped) - IMAGE_EDGE) <= 1)
    # the moved pixels take their new side's disparity; away from the edge nothing moves
    assert np.all(np.isclose(snapped, FAR_PX, atol=1e-4) | np.isclose(snapped, NEAR_PX,
                                                                      atol=1e-4))
    far_away = np.abs(np.arange(WIDTH) - IMAGE_EDGE) > BAND_RADIUS_PX + abs(fattened_px)
    assert np.array_equal(snapped[:, far_away], disparity[:, far_away])


def test_a_jump_without_an_image_edge_stays_where_it_is():
    rng = np.random.default_rng(1)
    image = (120 + rng.normal(0, 12, (HEIGHT, WIDTH, 3))).astype(np.float32)
    _, disparity = edge_scene(2)
    assert np.array_equal(snapped_to_image_edges(image, disparity), disparity)


def test_a_map_without_jumps_is_returned_as_it_is():
    image, _ = edge_scene(0)
    slanted = np.tile(np.linspace(10, 30, WIDTH, dtype=np.float32), (HEIGHT, 1))  # 0.25 px/px
    assert np.array_equal(snapped_to_image_edges(image, slanted), slanted)


def test_nan_pixels_stay_nan_and_the_rest_is_still_snapped():
    image, disparity = edge_scene(2)
    disparity[:5, :5] = np.nan
    snapped = snapped_to_image_edges(image, disparity)
    assert np.all(np.isnan(snapped[:5, :5])) and np.isfinite(snapped[5:]).all()
    assert np.all(np.abs(jump_columns(snapped[5:]) - IMAGE_EDGE) <= 1)


def test_edge_band_is_the_pixels_within_its_radius_of_a_jump():
    disparity = np.zeros((9, 20), np.float32)
    disparity[:, 10:] = 5.0  # a 5 px jump between columns 9 and 10
    band = edge_band(disparity, radius_px=3, jump_px=3.0)
    # a 7x7 window at column c spans c-3..c+3: both sides for c in 7..12
    assert np.array_equal(np.nonzero(band[4])[0], np.arange(7, 13))
    assert band.all(axis=0)[7:13].all()
    assert not edge_band(disparity, radius_px=3, jump_px=5.0).any()  # not above 5 px
    # the window is square: a jump between rows 9 and 10 bands rows 7..12
    assert np.array_equal(edge_band(disparity.T.copy(), radius_px=3, jump_px=3.0), band.T)


def test_foreground_side_is_at_or_above_the_windows_middle():
    disparity = np.zeros((5, 30), np.float32)
    disparity[:, 15:] = 8.0
    disparity[:, 3] = 1.0
    near = foreground_side(disparity, radius_px=2)
    # 5-column windows: column 3 is above its window's middle (0.5), its neighbours within
    # 2 below it; a flat window's pixels are at its middle (near); columns 13-14 see the 8
    expected = np.ones(30, bool)
    expected[[1, 2, 4, 5, 13, 14]] = False
    assert np.array_equal(near, np.tile(expected, (5, 1)))
    # the window is square: the same across rows
    assert np.array_equal(foreground_side(disparity.T.copy(), radius_px=2), near.T)


def test_window_sum_sums_the_window_with_zero_outside():
    values = np.arange(12, dtype=np.float32).reshape(3, 4)
    summed = window_sum(values, 1)
    assert summed[1, 1] == pytest.approx(values[0:3, 0:3].sum())
    assert summed[0, 0] == pytest.approx(values[0:2, 0:2].sum())  # zero beyond the corner


def test_side_model_by_hand():
    # one channel, a 1x5 image; the side is pixels 0, 1 and 3, the window radius 1
    value = np.array([[10.0, 20.0, 90.0, 40.0, 50.0]], np.float32)
    disparity = np.array([[1.0, 2.0, 9.0, 4.0, 5.0]], np.float32)
    weights = np.array([[1.0, 1.0, 0.0, 1.0, 0.0]], np.float32)
    count, score, mean_disparity = side_model([value], disparity, weights, radius_px=1,
                                              variance_floor=1.0)
    # at pixel 2 the window holds pixels 1, 2, 3: the side's are 1 and 3 (values 20, 40)
    assert count[0, 2] == pytest.approx(2)
    assert mean_disparity[0, 2] == pytest.approx(3.0)
    mean, variance = 30.0, 100.0 + 1.0  # ((20-30)^2 + (40-30)^2) / 2, plus the floor
    assert score[0, 2] == pytest.approx((90 - mean) ** 2 / variance + np.log(variance),
                                        rel=1e-5)
    # at pixel 0: pixels 0 and 1 (10, 20)
    assert score[0, 0] == pytest.approx((10 - 15) ** 2 / 26.0 + np.log(26.0), rel=1e-5)


def test_side_model_averages_the_channels_scores():
    rng = np.random.default_rng(2)
    channels = [rng.uniform(0, 255, (6, 7)).astype(np.float32) for _ in range(3)]
    disparity = rng.uniform(0, 9, (6, 7)).astype(np.float32)
    weights = (rng.random((6, 7)) > 0.4).astype(np.float32)
    _, together, _ = side_model(channels, disparity, weights, 2)
    alone = [side_model([c], disparity, weights, 2)[1] for c in channels]
    assert np.allclose(together, np.mean(alone, axis=0), rtol=1e-5)
    assert COLOUR_VARIANCE_FLOOR > 0


def test_a_side_is_modelled_within_its_radius_and_above_the_variance_floor():
    """side_model's defaults by hand: two side pixels at the ends of a 1 x 27 row, each side's
    window reaching SIDE_RADIUS_PX (12) columns; a flat side's variance is the floor (25)."""
    assert (SIDE_RADIUS_PX, COLOUR_VARIANCE_FLOOR) == (12, 25.0)
    value = np.full((1, 27), 10.0, np.float32)
    value[0, 12] = 20.0
    weights = np.zeros((1, 27), np.float32)
    weights[0, [0, 26]] = 1.0
    count, score, _ = side_model([value], np.zeros((1, 27), np.float32), weights)
    # column 12's window spans 0..24, column 13's 1..25, column 14's 2..26
    assert count[0, [12, 13, 14]].tolist() == [1.0, 0.0, 1.0]
    assert score[0, 12] == pytest.approx((20 - 10) ** 2 / 25 + np.log(25), rel=1e-6)


def test_a_pixel_moves_only_when_the_other_side_fits_it_better_by_the_margin():
    """Flat sides (0 far, 100 near; variances at the floor of 25) and a map fattened by two
    columns: the fattened pixel of grey v scores (v - 100)^2 / 25 near and v^2 / 25 far,
    better far by 400 - 8 v.  At v = 49.7 that is 2.4: above the margin of 2, so it moves;
    at v = 49.8 it is 1.6, and it stays."""
    assert SWITCH_MARGIN == 2.0
    image = np.where(np.arange(40) < 20, 0.0, 100.0)[None, :].repeat(9, axis=0)
    disparity = np.where(np.arange(40) < 18, FAR_PX, NEAR_PX)[None, :].repeat(9, axis=0)
    for grey, moves in ((49.7, True), (49.8, False)):
        image[:, 19] = grey
        snapped = snapped_to_image_edges(image.astype(np.float32), disparity.astype(np.float32))
        assert np.all(snapped[:, 18] == FAR_PX)  # black: clearly the background's
        assert np.all(snapped[:, 19] == (FAR_PX if moves else NEAR_PX)), grey
