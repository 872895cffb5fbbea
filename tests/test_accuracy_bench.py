"""The accuracy bench's photometric proxy for real pairs without ground truth."""
import numpy as np

from bench.accuracy import photometric_proxy


def shifted_pair(disparity_px: int):
    """A textured left image and the right view of a fronto-parallel plane at disparity_px."""
    rng = np.random.default_rng(0)
    wide = rng.uniform(0, 255, (12, 40 + disparity_px)).astype(np.float32)
    left = wide[:, :40]
    right = wide[:, disparity_px:disparity_px + 40]  # right(x - d) = left(x)
    return np.repeat(left[:, :, None], 3, 2), np.repeat(right[:, :, None], 3, 2)


def test_the_true_disparity_rebuilds_the_left_view_and_passes_the_check_where_seen():
    left, right = shifted_pair(3)
    proxy = photometric_proxy([(left, right)], lambda a, b: np.full(a.shape[:2], 3.0))
    assert proxy["error"] < 1e-9
    # the left view's first 3 columns land outside the right image (37 of 40 columns pass)
    assert np.isclose(proxy["consistent"], 100 * 37 / 40)


def test_a_wrong_disparity_costs_photometric_error():
    left, right = shifted_pair(3)
    wrong = photometric_proxy([(left, right)], lambda a, b: np.full(a.shape[:2], 5.0))
    assert wrong["error"] > 40  # uniform noise: mean |a - b| of independent values is 85
