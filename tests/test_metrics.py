import numpy as np
import pytest

from stereo_cli import metrics

nan, inf = np.nan, np.inf


def test_background_interpolation_spec_vector():
    filled = metrics.interpolate_background(np.array([[5, nan, 7], [nan, nan, nan],
                                                      [3, 3, nan]]))
    assert np.array_equal(filled, [[5, 5, 7], [nan, nan, nan], [3, 3, 3]], equal_nan=True)


def test_interpolation_uses_the_smaller_neighbour_and_fills_columns():
    filled = metrics.interpolate_background(np.array([[nan, nan], [9, nan], [nan, 4]]))
    # row 1: after the last valid -> 9; row 2: before the first valid -> 4
    # column pass: row 0 takes the first valid value below it in each column
    assert filled.tolist() == [[9, 9], [9, 9], [4, 4]]
    inner = metrics.interpolate_background(np.array([[8, nan, nan, 2]]))
    assert inner.tolist() == [[8, 2, 2, 2]]


def devkit_fill_loop(d):
    """The devkit's row-by-row hole filling written as its C++ loops: the oracle for the
    vectorised version."""
    d = np.array(d, dtype=np.float64)
    for row in d:
        valid = np.flatnonzero(np.isfinite(row))
        if valid.size:
            for a, b in zip(valid[:-1], valid[1:]):
                row[a + 1:b] = min(row[a], row[b])
            row[:valid[0]], row[valid[-1] + 1:] = row[valid[0]], row[valid[-1]]
    for column in d.T:
        valid = np.flatnonzero(np.isfinite(column))
        if valid.size:
            column[:valid[0]], column[valid[-1] + 1:] = column[valid[0]], column[valid[-1]]
    return d


@pytest.mark.parametrize("seed, hole_rate", [(0, 0.3), (1, 0.9), (2, 0.99)])
def test_vectorised_fill_equals_the_devkit_loops(seed, hole_rate):
    rng = np.random.default_rng(seed)
    d = rng.random((40, 57)) * 100
    d[rng.random(d.shape) < hole_rate] = nan
    d[5] = nan  # a whole empty row between valid ones
    d[:, 3] = nan
    assert np.array_equal(metrics.interpolate_background(d), devkit_fill_loop(d), equal_nan=True)
    # in float32 (what the fusion asks for): the same values, in float32
    single = metrics.interpolate_background(d.astype(np.float32), np.float32)
    assert single.dtype == np.float32
    assert np.array_equal(single, devkit_fill_loop(d.astype(np.float32)).astype(np.float32),
                          equal_nan=True)


def test_nearest_valid_fills_each_way_along_either_axis_by_hand():
    values = np.array([[nan, 2, nan, inf, 5, nan], [1, nan, nan, nan, nan, nan]], np.float32)
    before, after = metrics.nearest_valid(values, axis=1)
    assert np.array_equal(before, [[nan, 2, 2, 2, 5, 5], [1, 1, 1, 1, 1, 1]], equal_nan=True)
    assert np.array_equal(after, [[2, 2, 5, 5, 5, nan], [1, nan, nan, nan, nan, nan]],
                          equal_nan=True)
    assert before.dtype == np.float32
    above, below = metrics.nearest_valid(values, axis=0)
    assert np.array_equal(above, [[nan, 2, nan, nan, 5, nan], [1, 2, nan, nan, 5, nan]],
                          equal_nan=True)
    assert np.array_equal(below, [[1, 2, nan, nan, 5, nan], [1, nan, nan, nan, nan, nan]],
                          equal_nan=True)
    empty = metrics.nearest_valid(np.zeros((0, 4)), axis=1)
    assert [e.shape for e in empty] == [(0, 4), (0, 4)]


def test_d1_needs_both_3px_and_5_percent():
    truth = np.array([[10.0, 100.0, 100.0, 50.0]])
    estimate = np.array([[14.0, 104.0, 106.0, 50.0]])
    # 4 px on 10 (40 %): outlier; 4 px on 100 (4 %): not; 6 px on 100 (6 %): outlier
    assert metrics.d1_outliers(estimate, truth).tolist() == [[True, False, True, False]]


def test_kitti2015_sums_counts_over_images_before_dividing():
    # Image A: 1 outlier of 1 GT pixel; image B: 0 of 3.  Summed: 1/4 = 25 %, not the mean 50 %.
    image_a = metrics.kitti2015_counts(np.array([[20.0]]), np.array([[10.0]]), None)
    image_b = metrics.kitti2015_counts(np.array([[10.0, 10.0, 10.0]]),
                                       np.array([[10.0, 10.0, 10.0]]), np.array([[0, 1, 1]]))
    summary = metrics.kitti2015_summary([image_a, image_b])
    assert summary["D1-all"] == 25.0
    assert summary["D1-bg"] == 50.0  # bg: A's pixel (outlier) + B's first pixel
    assert summary["D1-fg"] == 0.0
    assert summary["density"] == 100.0


def test_kitti2015_holes_are_interpolated_and_the_est_figure_skips_them():
    truth = np.array([[10.0, 10.0, 10.0, 30.0]])
    estimate = np.array([[10.0, nan, 10.0, nan]])  # holes filled with 10 -> last is an outlier
    summary = metrics.kitti2015_summary([metrics.kitti2015_counts(estimate, truth, None)])
    assert summary["D1-all"] == 25.0
    assert summary["D1-all_est"] == 0.0
    assert summary["density"] == 50.0


def test_kitti2012_averages_per_image():
    image_a = metrics.kitti2012_image(np.array([[20.0]]), np.array([[10.0]]))
    image_b = metrics.kitti2012_image(np.array([[10.0, 10.0, 10.0]]),
                                      np.array([[10.0, 10.0, 12.5]]))
    assert image_a["out3"] == 100.0 and image_a["avg"] == 10.0
    assert image_b["out2"] == pytest.approx(100 / 3) and image_b["out3"] == 0.0
    summary = metrics.kitti2012_summary([image_a, image_b])
    assert summary["out3"] == 50.0  # mean of 100 % and 0 %
    assert summary["avg"] == pytest.approx((10.0 + 2.5 / 3) / 2)


def test_middlebury_metrics_by_hand():
    truth = np.array([[10.0, 10.0, 10.0, 10.0, nan]])
    estimate = np.array([[10.0, 10.6, 11.5, 15.0, 99.0]])  # errors 0, 0.6, 1.5, 5
    result = metrics.middlebury_metrics(estimate, truth)
    assert result["bad0.5"] == 75.0 and result["bad1"] == 50.0
    assert result["bad2"] == 25.0 and result["bad4"] == 25.0
    assert result["avgerr"] == pytest.approx(7.1 / 4)
    assert result["rms"] == pytest.approx(np.sqrt((0.36 + 2.25 + 25) / 4))
    assert result["A50"] == pytest.approx(1.05)  # between the 2nd and 3rd sorted errors


def test_endpoint_metrics():
    result = metrics.endpoint_metrics(np.array([1.0, 2.0, 8.0, 0.0]),
                                      np.array([1.0, 4.0, 2.0, nan]))
    assert result["epe"] == pytest.approx(8 / 3)
    assert result["bad1"] == pytest.approx(200 / 3) and result["bad3"] == pytest.approx(100 / 3)
