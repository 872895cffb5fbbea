import numpy as np
import pytest

from export.data.augment import AugmentConfig, chromatic, random_crop_zoom
from export.data.sample import StereoSample


def ramp_sample(height=60, width=100):
    xs = np.tile(np.arange(width, dtype=np.float32), (height, 1))
    left = np.repeat(xs[:, :, None], 3, axis=2)
    disparity = np.full((height, width), 10.0, np.float32)
    disparity[:5] = np.nan
    return StereoSample(left, left.copy(), disparity, np.ones((height, width), bool))


def test_zoom_scales_disparity_by_horizontal_zoom_only():
    sample = ramp_sample()
    config = AugmentConfig(zoom=(1.5, 1.5), squeeze=0.0)
    out = random_crop_zoom(sample, (32, 64), np.random.default_rng(0), config)
    assert out.left.shape == (32, 64, 3) and out.disparity_px.shape == (32, 64)
    finite = out.disparity_px[np.isfinite(out.disparity_px)]
    assert np.allclose(finite, 15.0)
    # Horizontal zoom 1.5: the image ramp (value = x) now rises 1/1.5 per pixel.
    step = np.diff(out.left[10, 5:60, 0]).mean()
    assert abs(step - 1 / 1.5) < 0.02


def test_squeeze_changes_x_and_y_zoom_differently():
    sample = ramp_sample(200, 200)
    config = AugmentConfig(zoom=(1.0, 1.0), squeeze=0.3)
    for seed in range(5):
        out = random_crop_zoom(sample, (64, 64), np.random.default_rng(seed), config)
        zoom_x = 1 / np.diff(out.left[30, 5:60, 0]).mean()
        assert np.allclose(out.disparity_px[np.isfinite(out.disparity_px)], 10 * zoom_x,
                           rtol=0.03)


def test_chromatic_changes_colours_not_geometry():
    sample = ramp_sample()
    sample.left[:] = 128
    sample.right[:] = 128
    out = chromatic(sample, np.random.default_rng(1))
    assert out.disparity_px is sample.disparity_px
    assert out.left.min() >= 0 and out.left.max() <= 255
    assert not np.allclose(out.left, 128)
    # The right view gets its own small extra change.
    assert not np.allclose(out.left.mean(axis=(0, 1)), out.right.mean(axis=(0, 1)), atol=1e-3)


def realised_zooms(out) -> tuple[float, float]:
    """(horizontal, vertical) zoom of a crop of grid_sample: its ramps' slopes (1 / zoom)."""
    return (1 / np.diff(out.left[10, 5:40, 0]).mean(), 1 / np.diff(out.left[5:40, 10, 1]).mean())


def grid_sample(height=200, width=200):
    """Channel 0 rises with x, channel 1 with y; ground truth 10 px, a mask of the left half."""
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    left = np.dstack([xs, ys, xs])
    mask = np.zeros((height, width), bool)
    mask[:, : width // 2] = True
    return StereoSample(left, left.copy(), np.full((height, width), 10.0, np.float32), mask)


def test_the_vertical_zoom_is_the_zoom_over_the_root_of_the_aspect():
    config = AugmentConfig(zoom=(1.0, 1.0), squeeze=0.3)
    ratios = []
    for seed in range(12):
        zoom_x, zoom_y = realised_zooms(random_crop_zoom(grid_sample(), (64, 64),
                                                         np.random.default_rng(seed), config))
        assert zoom_x * zoom_y == pytest.approx(1.0, rel=0.04)  # z sqrt(a) * z / sqrt(a)
        ratios.append(np.log(zoom_x / zoom_y))  # log aspect: U(-0.3, 0.3)
    assert max(np.abs(ratios)) <= 0.3 + 0.03 and np.std(ratios) > 0.08


def test_the_default_zoom_both_shrinks_and_enlarges():
    zooms = [realised_zooms(random_crop_zoom(grid_sample(400, 400), (64, 64),
                                             np.random.default_rng(seed)))[0]
             for seed in range(16)]
    assert min(zooms) < 0.95 and max(zooms) > 1.4  # AugmentConfig().zoom is 0.82..1.82


def test_a_crop_the_size_of_the_image_is_always_covered():
    sample = grid_sample(64, 96)
    for seed in range(20):  # zooms below 1 are raised to cover the crop, at every position
        out = random_crop_zoom(sample, (64, 96), np.random.default_rng(seed))
        assert out.left.shape == (64, 96, 3) and out.disparity_px.shape == (64, 96)


def test_the_non_occluded_mask_is_carried_through_the_zoom():
    config = AugmentConfig(zoom=(1.0, 1.0), squeeze=0.0)
    out = random_crop_zoom(grid_sample(), (64, 180), np.random.default_rng(1), config)
    # the mask is the left half: True exactly where the x ramp is below 100
    assert np.array_equal(out.non_occluded, out.left[..., 0] < 99.5)
    assert out.non_occluded.any() and not out.non_occluded.all()


def test_a_zoom_too_small_for_the_crop_is_raised_by_the_least_that_covers_it():
    config = AugmentConfig(zoom=(1.0, 1.0), squeeze=0.0)  # 64x96 into a 64x96 crop
    zoom_x, zoom_y = realised_zooms(random_crop_zoom(grid_sample(64, 96), (64, 96),
                                                     np.random.default_rng(0), config))
    # (crop + 1) / size: one pixel more than the crop, so that every crop position exists
    assert zoom_x == pytest.approx(97 / 96, rel=2e-3)
    assert zoom_y == pytest.approx(65 / 64, rel=2e-3)
