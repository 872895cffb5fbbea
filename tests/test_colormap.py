import numpy as np
import pytest

from stereo_cli.colormap import disparity_to_colour, error_image

SPEC_VECTORS = {0: (0, 0, 0), 5: (0, 0, 111), 20: (118, 0, 136), 29.9: (255, 0, 0),
                41.3: (255, 0, 255), 50: (127, 127, 127), 58.7: (0, 255, 0),
                80: (136, 255, 118), 95: (255, 255, 143), 100: (255, 255, 255)}


def test_devkit_colormap_test_vectors():
    d = np.array([list(SPEC_VECTORS)], np.float64)
    rgb = disparity_to_colour(d, max_disp=100)
    assert [tuple(c) for c in rgb[0]] == list(SPEC_VECTORS.values())


def test_invalid_is_black_and_default_scale_is_the_maximum():
    rgb = disparity_to_colour(np.array([[np.nan, -1.0, 10.0, 20.0]]))
    assert rgb[0, 0].tolist() == [0, 0, 0] and rgb[0, 1].tolist() == [0, 0, 0]
    assert rgb[0, 3].tolist() == [255, 255, 255]  # 20 is the map's maximum -> v = 1
    assert rgb[0, 2].tolist() == disparity_to_colour(np.array([[50.0]]), 100)[0, 0].tolist()


def test_error_image_bins_darkening_and_blocks():
    truth = np.full((5, 9), np.nan)
    truth[2, 1] = 100.0  # estimate exact -> n = 0, first bin
    truth[2, 4] = 100.0  # error 30: n = min(10, 6) = 6 -> bin [4, 8)
    truth[2, 7] = 50.0  # error 1.5: n = min(0.5, 0.6) = 0.5 -> bin [1/2, 1), occluded
    estimate = np.array(truth)
    estimate[2, 4] = 130.0
    estimate[2, 7] = 51.5
    noc = np.array(truth)
    noc[2, 7] = np.nan
    image = error_image(estimate, truth, noc)
    assert image[1:4, 0:3].reshape(-1, 3).tolist() == [[49, 54, 149]] * 9  # 3x3 block
    assert image[2, 4].tolist() == [244, 109, 67]
    assert image[2, 7].tolist() == [112, 121, 124]  # (224, 243, 248) darkened to half
    assert image[0, 5].tolist() == [0, 0, 0] and image[4, 3].tolist() == [0, 0, 0]


def devkit_error_image(estimate, truth, noc):
    """The devkit's errorImage written as its loops: v = 1..H-2, u = 1..W-2, each pixel with
    GT painting its 3x3 block in row-major order (the oracle for the vectorised one)."""
    from stereo_cli.colormap import ERROR_BINS, ERROR_COLOURS

    height, width = truth.shape
    image = np.zeros((height, width, 3), np.uint8)
    for v in range(1, height - 1):
        for u in range(1, width - 1):
            if not np.isfinite(truth[v, u]):
                continue
            error = abs((0.0 if np.isnan(estimate[v, u]) else estimate[v, u]) - truth[v, u])
            n = min(error / 3.0, 20.0 * error / abs(truth[v, u]))
            colour = ERROR_COLOURS[np.searchsorted(ERROR_BINS, n, side="right") - 1]
            colour = colour.astype(np.float64)
            if not np.isfinite(noc[v, u]):
                colour = colour * 0.5
            for v2 in (v - 1, v, v + 1):
                for u2 in (u - 1, u, u + 1):
                    image[v2, u2] = colour.astype(np.uint8)
    return image


@pytest.mark.parametrize("seed, density", [(0, 1.0), (1, 0.6), (2, 0.2)])
def test_error_image_equals_the_devkit_loops_pixel_for_pixel(seed, density):
    rng = np.random.default_rng(seed)
    truth = rng.uniform(1, 80, (13, 17))
    truth[rng.random(truth.shape) > density] = np.nan
    estimate = truth + rng.normal(0, 4, truth.shape)  # every bin, dense overlaps
    estimate[rng.random(truth.shape) < 0.1] = np.nan
    noc = np.where(rng.random(truth.shape) < 0.8, truth, np.nan)
    np.testing.assert_array_equal(error_image(estimate, truth, noc),
                                  devkit_error_image(estimate, truth, noc))


# --- colour images people read: --colormap, --color-range, --legend -------------------------

def opencv_table(colormap):
    """OpenCV's own 256 colours of a map, RGB."""
    import cv2

    codes = {"turbo": cv2.COLORMAP_TURBO, "magma": cv2.COLORMAP_MAGMA}
    return cv2.applyColorMap(np.arange(256, dtype=np.uint8)[None], codes[colormap])[0, :, ::-1]


@pytest.mark.parametrize("colormap", ["turbo", "magma"])
def test_a_ramp_gives_the_maps_own_colours_at_the_ends_of_the_range(colormap):
    from stereo_cli.colormap import colorize

    ramp = np.linspace(10.0, 30.0, 256)[None]  # MIN..MAX in 255 equal steps
    rgb = colorize(ramp, colormap, (10.0, 30.0))
    table = opencv_table(colormap)
    assert rgb[0, 0].tolist() == table[0].tolist() and rgb[0, -1].tolist() == table[-1].tolist()
    np.testing.assert_array_equal(rgb[0], table)  # and every step between
    # beyond the range: clipped to the ends
    outside = colorize(np.array([[2.0, 80.0]]), colormap, (10.0, 30.0))
    assert outside[0, 0].tolist() == table[0].tolist()
    assert outside[0, 1].tolist() == table[-1].tolist()


def test_gray_and_kitti_over_a_range():
    from stereo_cli.colormap import colorize

    assert colorize(np.array([[4.0, 6.0, 8.0]]), "gray", (4.0, 8.0))[0].tolist() == \
        [[0, 0, 0], [128, 128, 128], [255, 255, 255]]
    # kitti over 20..120 is the devkit's map of d - 20 over 0..100 (its test vectors)
    d = np.array([list(SPEC_VECTORS)], np.float64) + 20
    assert [tuple(c) for c in colorize(d, "kitti", (20.0, 120.0))[0]] == \
        list(SPEC_VECTORS.values())


def test_invalid_pixels_stay_black_in_every_map():
    from stereo_cli.colormap import COLORMAPS, colorize

    d = np.array([[np.nan, -1.0, np.inf, 5.0]])
    for colormap in COLORMAPS:
        rgb = colorize(d, colormap, (0.0, 10.0))
        assert rgb[0, :3].tolist() == [[0, 0, 0]] * 3


def test_the_default_range_is_zero_to_the_99th_percentile():
    from stereo_cli.colormap import colorize, robust_range

    d = np.concatenate([np.linspace(0, 99, 100), [5000.0]])[None]  # one false near match
    low, high = robust_range(d)
    assert low == 0 and high == pytest.approx(np.percentile(d, 99))
    assert colorize(d).tolist() == colorize(d, "turbo", (low, high)).tolist()
    assert robust_range(np.full((2, 2), np.nan)) == (0.0, 1.0)


@pytest.mark.parametrize("bad", [(5.0, 5.0), (8.0, 2.0), (-1.0, 10.0)])
def test_a_bad_range_is_refused(bad):
    from stereo_cli.colormap import check_color_range
    from stereo_cli.errors import InputError

    with pytest.raises(InputError, match="--color-range"):
        check_color_range(bad)


def test_ticks_are_round_and_sit_where_their_colour_is():
    from stereo_cli.colormap import legend_bar, nice_ticks, tick_x

    assert nice_ticks(0, 37) == [0, 10, 20, 30]
    assert nice_ticks(0, 1) == [0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert nice_ticks(2.5, 83.2) == [20, 40, 60, 80]
    assert tick_x(20, 0, 40, 401) == 200
    bar = legend_bar(401, "gray", (0.0, 40.0))
    # the tick mark under the bar is black at x = 0, 100, ..., 400 (10 px steps over 0..40)
    marks = np.nonzero((bar[16] == 0).all(axis=1))[0].tolist()
    assert marks == [0, 100, 200, 300, 400]
    assert bar[0, 200].tolist() == [128, 128, 128]  # the bar's colour at 20 px: mid-grey


def test_legend_labels_name_disparities_and_depths():
    import cv2

    from stereo_cli.colormap import legend_bar

    plain = legend_bar(400, "turbo", (0.0, 40.0))
    with_depth = legend_bar(400, "turbo", (0.0, 40.0),
                            depth_of=lambda d: 100.0 / d if d else np.inf)
    # the depth line adds text below the px line, and only there
    assert (plain[34:] == 255).all() and not (with_depth[34:] == 255).all()
    np.testing.assert_array_equal(plain[:30], with_depth[:30])
    # the label under the 20 px tick is "20 px": its ink matches that text drawn alone
    expected = np.full((12, 80, 3), 255, np.uint8)
    (width, _), _ = cv2.getTextSize("20 px", cv2.FONT_HERSHEY_SIMPLEX, 0.35, 1)
    cv2.putText(expected, "20 px", (40 - width // 2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                (0, 0, 0), 1, cv2.LINE_AA)
    x = int(round(20 / 40 * 399))
    np.testing.assert_array_equal(plain[20:32, x - 40:x + 40], expected)
