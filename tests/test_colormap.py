import numpy as np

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
