import numpy as np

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
