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


def test_sgbm_at_its_best_picks_each_metric_on_its_own():
    from bench.sgbm import best_of_grid
    from stereo_cli.methods.classical import SgbmSetting

    a, b = SgbmSetting(3, "HH", 8, 32, 10, 0), SgbmSetting(5, "3-way", 8, 32, 10, 100)
    rows = [(a, {"epe": 1.5, "bad2": 9.0}, None), (b, {"epe": 1.7, "bad2": 8.0}, None)]
    best, chosen = best_of_grid(rows)
    assert best == {"epe": 1.5, "bad2": 8.0} and chosen == {"epe": a, "bad2": b}


def test_every_grid_setting_matches_a_shifted_pair():
    from bench.sgbm import GRID_MODES, SGBM_GRID, fixed_matches
    from stereo_cli.methods.classical import SgbmSetting
    from tests.test_classical import shifted_pair

    assert len(SGBM_GRID) == 3 * 3 * 3 * 3 * 2  # blocks, modes, P1/P2, uniqueness, speckle
    left, right = shifted_pair(12, height=96, width=160)
    for mode in GRID_MODES:
        matches = fixed_matches(SgbmSetting(5, mode, 8, 32, 10, 100), left, right, 32)
        assert matches.kept[:, 40:].mean() > 0.8, mode  # left of 32 px: no partner searched
        assert np.median(matches.disparity_px[:, 40:][matches.kept[:, 40:]]) == 12.0
