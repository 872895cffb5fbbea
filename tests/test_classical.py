"""stereo_cli.methods.classical: SGBM's parameters, its range rule, and its matches on a pair
whose disparity is known."""
import cv2
import numpy as np
import pytest

from stereo_cli.errors import InputError
from stereo_cli.methods.classical import (SETTING, ClassicalMatches, SgbmSetting,
                                          background_filled, classical_matches, coarse_range,
                                          disparity_range, matcher_for, sgbm_parameters,
                                          to_sgbm_image, to_sgbm_pair, up_to_step)


def shifted_pair(disparity_px: int, height=120, width=200, seed=0):
    """A random-texture pair whose left view is the right one moved `disparity_px` to the
    right: true disparity `disparity_px` wherever the left pixel has a partner."""
    rng = np.random.default_rng(seed)
    right = rng.uniform(0, 255, (height, width + disparity_px)).astype(np.float32)
    right = np.repeat(right[:, :, None], 3, axis=2)
    left = right[:, :width]
    return np.ascontiguousarray(left), np.ascontiguousarray(right[:, disparity_px:])


def test_up_to_step_by_hand():
    assert [up_to_step(d) for d in (0, 1, 16, 16.01, 47.9, 80)] == [16, 16, 16, 32, 48, 80]


def test_the_range_rule_by_hand():
    # 99.5th percentile of 0..199 is 198.005: x 1.1 + 4 = 221.8 -> 224
    estimate = np.arange(200, dtype=np.float32).reshape(10, 20)
    assert disparity_range(estimate) == 224
    assert disparity_range(estimate, max_disp=100) == 112  # within --max-disp, up to 16
    assert disparity_range(np.full((4, 4), 10.0)) == 16  # 15 px
    assert disparity_range(np.full((4, 4), 11.0)) == 32  # 16.1 px
    with_holes = np.full((4, 4), np.nan, np.float32)
    with_holes[0, 0] = 40.0
    assert disparity_range(with_holes) == 48  # 48 px exactly
    assert disparity_range(np.full((4, 4), np.nan)) == 16


def test_parameters_follow_the_image_and_its_channels():
    vga = sgbm_parameters(480, 640, 3, 96)
    assert (vga.block_size, vga.p1, vga.p2, vga.speckle_window) == (5, 600, 2400, 100)
    grey = sgbm_parameters(480, 640, 1, 96)
    assert (grey.p1, grey.p2) == (200, 800)
    small = sgbm_parameters(200, 320, 1, 64)
    assert (small.block_size, small.p1, small.speckle_window) == (3, 72, 21)  # 20.8
    assert sgbm_parameters(960, 1280, 1, 64).speckle_window == 400


def test_the_product_s_setting_reaches_opencv():
    matcher = matcher_for(sgbm_parameters(480, 640, 3, 96))
    assert SETTING == SgbmSetting(5, "3-way", 8, 32, 10, 100)
    assert (matcher.getMode(), matcher.getBlockSize(), matcher.getP1(), matcher.getP2(),
            matcher.getUniquenessRatio(), matcher.getSpeckleWindowSize(),
            matcher.getSpeckleRange(), matcher.getDisp12MaxDiff(),
            matcher.getNumDisparities()) == (cv2.STEREO_SGBM_MODE_SGBM_3WAY, 5, 600, 2400,
                                             10, 100, 2, 1, 96)


def test_another_setting_follows_the_image_as_the_product_s_does():
    setting = SgbmSetting(7, "HH", 4, 16, 15, 0)
    vga = sgbm_parameters(480, 640, 1, 64, setting)
    assert (vga.block_size, vga.p1, vga.p2, vga.speckle_window) == (7, 196, 784, 0)
    matcher = matcher_for(vga)
    assert (matcher.getMode(), matcher.getUniquenessRatio(), matcher.getSpeckleWindowSize(),
            matcher.getSpeckleRange()) == (cv2.STEREO_SGBM_MODE_HH, 15, 0, 0)
    small = sgbm_parameters(200, 320, 1, 64, setting)
    assert (small.block_size, small.p1) == (3, 36)  # a 3 px block under 240 px: 4 x 9
    windowed = sgbm_parameters(960, 1280, 1, 64, SgbmSetting(3, "SGBM", 8, 32, 5, 50))
    assert (windowed.block_size, windowed.speckle_window) == (3, 200)  # 50 x 4
    assert matcher_for(windowed).getMode() == cv2.STEREO_SGBM_MODE_SGBM


def test_a_setting_without_the_speckle_filter_keeps_the_small_islands():
    # a shifted texture with a 3x3 island of another disparity: the filter (window 100 px at
    # 640x480, 52 px here) drops it; without the filter SGBM keeps it
    left, right = shifted_pair(8, height=120, width=200)
    island = left.copy()
    island[60:63, 100:103] = right[60:63, 100 - 8 + 4:103 - 8 + 4]  # disparity 4 there
    on = classical_matches(island, right, 16)
    off = classical_matches(island, right, 16, SgbmSetting(5, "3-way", 8, 32, 10, 0))
    assert off.kept.sum() > on.kept.sum()
    assert (on.kept & ~off.kept).sum() == 0


def test_a_pair_a_quarter_of_whose_height_is_just_over_sgbm_s_block_takes_its_range_from_it():
    # 32 rows: the coarse pass at 1/4 has 8 (over the 7 a 3 px block needs), the confirming
    # pass at 1/8 too few; a 12 px shift gives 12 x 1.1 + 4 = 17.2 -> 32, not the widest 160
    left, right = shifted_pair(12, height=32, width=400)
    assert coarse_range(left, right) == 32


@pytest.mark.parametrize("size, num, message", [
    ((480, 640), 40, "multiple of 16 disparities, not 40"),
    ((480, 640), 0, "multiple of 16 disparities, not 0"),
    ((480, 96), 96, "a disparity range of 96 px does not fit an image 96 px wide"),
    ((6, 200), 16, "too small for SGBM's 3x3 block"),
])
def test_what_sgbm_cannot_take_is_one_clear_error(size, num, message):
    with pytest.raises(InputError, match=message):
        sgbm_parameters(*size, 1, num)


def test_a_grey_camera_is_matched_on_one_channel():
    grey = np.full((4, 5, 3), 7.6, np.float32)
    assert to_sgbm_image(grey).shape == (4, 5) and to_sgbm_image(grey)[0, 0] == 8
    colour = grey.copy()
    colour[0, 0, 2] = 300.0
    converted = to_sgbm_image(colour)
    assert converted.shape == (4, 5, 3) and converted.dtype == np.uint8
    assert converted[0, 0, 2] == 255  # clipped


def test_a_grey_view_beside_a_colour_one_is_matched_in_colour():
    left, right = shifted_pair(8)
    tinted = right.copy()
    tinted[..., 0] += 1  # the right view alone is not grey
    grey_left, colour_right = to_sgbm_pair(left, tinted)
    assert grey_left.shape == colour_right.shape == (120, 200, 3)
    assert to_sgbm_pair(left, right)[0].shape == (120, 200)
    assert classical_matches(left, tinted, 16).kept.mean() > 0.8


def test_kept_matches_agree_with_the_truth_on_a_textured_pair():
    left, right = shifted_pair(12)
    matches = classical_matches(left, right, 32)
    assert matches.num_disparities == 32
    assert matches.kept.dtype == bool and matches.kept.shape == (120, 200)
    assert np.array_equal(matches.kept, np.isfinite(matches.disparity_px))
    inner = matches.kept[:, 40:-10]  # left of column 32 SGBM cannot search the whole range
    assert inner.mean() > 0.95
    kept = matches.disparity_px[:, 40:-10][inner]
    assert np.mean(np.abs(kept - 12) <= 0.5) > 0.98


def test_the_holes_are_filled_from_the_background():
    disparity = np.array([[np.nan, 5, np.nan, 9, np.nan]], np.float32)
    matches = ClassicalMatches(disparity, np.isfinite(disparity), 16)
    np.testing.assert_array_equal(matches.filled(), [[5, 5, 5, 9, 9]])
    assert background_filled(np.full((2, 2), np.nan)).tolist() == [[0, 0], [0, 0]]


def test_the_coarse_range_covers_the_scene_without_a_network():
    left, right = shifted_pair(40, height=240, width=320)
    # 40 x 1.1 + 4 = 48; the shrunk pair's outliers may lift its 99.5th percentile a step
    assert coarse_range(left, right) in (48, 64)
    assert coarse_range(left, right, max_disp=30) == 32
    assert coarse_range(*shifted_pair(100, height=240, width=320)) in (128, 144)


def slanted_pair_with_walls(max_disp_px: float, wall_share: float, noise: float,
                            height=480, width=640, seed=0):
    """A textured plane whose disparity runs from 10 px (top row) to max_disp_px (bottom),
    with a band of rows (`wall_share` of the image) replaced in each view by a bare wall
    (grey 120) under sensor noise of its own (`noise` grey levels): the low texture where
    SGBM's checks keep false matches.  The true disparity never exceeds max_disp_px."""
    import cv2

    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (height, width + 400)).astype(np.float32),
                               (0, 0), 1.2)
    disparity = np.linspace(10, max_disp_px, height, dtype=np.float32)[:, None]
    xs = np.arange(width, dtype=np.float32)[None, :].repeat(height, 0)
    ys = np.arange(height, dtype=np.float32)[:, None].repeat(width, 1)
    left = cv2.remap(texture, xs + 100, ys, cv2.INTER_LINEAR)  # left(x) = right(x - d)
    right = cv2.remap(texture, xs + 100 + disparity, ys, cv2.INTER_LINEAR)
    band = slice(int(height * 0.1), int(height * (0.1 + wall_share)))
    noise_rng = np.random.default_rng(seed + 1)
    for view in (left, right):
        view[band] = 120 + noise_rng.normal(0, noise, view[band].shape)
    return (np.repeat(np.clip(v, 0, 255)[:, :, None], 3, axis=2) for v in (left, right))


@pytest.mark.parametrize("max_disp_px", [40, 60, 100])
@pytest.mark.parametrize("wall_share,noise", [(0.0, 0.0), (0.25, 6.0), (0.4, 2.0), (0.4, 6.0)])
def test_the_coarse_range_covers_the_scene_and_no_more_despite_bare_walls(
        max_disp_px, wall_share, noise):
    # the rule's own range for the true maximum: x 1.1 + 4 px, up to a multiple of 16
    expected = up_to_step(max_disp_px * 1.1 + 4)
    searched = coarse_range(*slanted_pair_with_walls(max_disp_px, wall_share, noise))
    assert searched == expected  # covers max_disp_px, exceeds it by the margin only


def test_confirmed_matches_keep_what_the_coarser_pass_agrees_with():
    from stereo_cli.methods.classical import confirmed_matches

    nan = np.nan
    coarse = np.full((4, 4), 20.0, np.float32)  # full-resolution px, from the 1/4 pass
    coarse[0, 0] = 100.0  # a false match
    coarse[3, 3] = nan
    coarser = np.full((2, 2), 22.0, np.float32)  # the 1/8 pass: tolerance 8 px
    coarser[1, 0] = nan  # it found nothing under the bottom-left block
    kept = confirmed_matches(coarse, coarser)
    assert np.isnan(kept[0, 0]) and np.isnan(kept[3, 3])
    assert np.isnan(kept[2:, :2]).all()  # nothing there to confirm them
    assert kept[0, 1] == 20.0 and kept[3, 2] == 20.0
    # where too few are confirmed, the coarse matches as they are
    assert np.array_equal(confirmed_matches(coarse, np.full((2, 2), 90.0, np.float32)),
                          coarse, equal_nan=True)
    assert confirmed_matches(coarse, None) is coarse
    # the tolerance is one pixel of the coarser pass: 8 full-resolution px
    mixed = np.full((4, 4), 29.5, np.float32)  # 7.5 px from 22 ...
    mixed[2:] = 30.5  # ... and 8.5
    kept = confirmed_matches(mixed, np.full((2, 2), 22.0, np.float32))
    assert np.isfinite(kept[:2]).all() and np.isnan(kept[2:]).all()


def test_the_summary_names_the_range_sgbm_searched(tmp_path):
    from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT
    from tests.test_cli import run

    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--method", "sgbm", "-o", tmp_path / "d.png"])
    assert result.exit_code == 0, result.output
    assert "OpenCV SGBM (3-way, searched 0-47 px)" in result.output  # the desk: 48 px


def test_a_short_side_of_240_px_takes_the_5_px_block():
    assert sgbm_parameters(240, 320, 1, 16).block_size == 5
    assert sgbm_parameters(239, 320, 1, 16).block_size == 3


def test_only_three_equal_channels_are_grey():
    image = np.zeros((4, 5, 3), np.uint8)
    image[..., 1] = 7  # red and blue equal, green not: a colour image
    assert to_sgbm_image(image).shape == (4, 5, 3)
    image[..., 1] = 0
    assert to_sgbm_image(image).shape == (4, 5)


def test_sgbm_finds_zero_disparity():
    left, _ = shifted_pair(0)
    matches = classical_matches(left, left.copy(), 16)
    kept = matches.disparity_px[matches.kept]
    assert matches.kept.mean() > 0.5 and np.abs(kept).max() < 0.5


def test_a_pair_too_short_to_shrink_has_no_shrunk_matches():
    from stereo_cli.methods.classical import shrunk_matches

    left, right = shifted_pair(8, height=24, width=400)
    assert shrunk_matches(left, right, 0.25, 64.0) is None  # 6 rows: under SGBM's 7


def test_the_shrunk_pass_searches_the_shrunk_range():
    from stereo_cli.methods.classical import shrunk_matches

    left, right = shifted_pair(40, height=128, width=512)
    small = shrunk_matches(left, right, 0.25, 64.0)  # 16 disparities at a quarter
    assert small.shape == (32, 128)
    middle = small[4:-4, 20:100]
    assert np.isfinite(middle).mean() > 0.7  # a wider search would leave its first columns
    assert np.nanmedian(middle) == pytest.approx(40, abs=2)


def test_a_wide_pair_few_rows_high_is_searched_over_its_width():
    from stereo_cli.methods.classical import shrunk_matches

    left, right = shifted_pair(40, height=64, width=512)  # 16 x 128 at a quarter
    small = shrunk_matches(left, right, 0.25, 64.0)
    assert small is not None and np.isfinite(small).mean() > 0.3
