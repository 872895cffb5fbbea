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
