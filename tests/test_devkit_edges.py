"""The devkits' edge cases, by hand: values exactly on the D1 and 2012 thresholds (strict),
code 1 (0 px, valid) against code 0 (a hole), occ/noc ground truth kept apart, Middlebury's
quantiles."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli import metrics
from stereo_cli.cli import main
from stereo_cli.io.files import encode_kitti_png, write_kitti_png

STEP = 1 / 256  # one KITTI PNG code


def test_d1_is_strict_on_both_thresholds():
    truth = np.array([[10.0, 10.0, 100.0, 100.0]])
    estimate = np.array([[13.0, 13.0 + STEP, 105.0, 105.0 + STEP]])
    # 3 px exactly (30 %): not; a code more: yes; 5 px on 100 (5 % exactly, > 3 px): not
    assert metrics.d1_outliers(estimate, truth).tolist() == [[False, True, False, True]]


def test_kitti2012_thresholds_are_strict():
    truth = np.full((1, 5), 20.0)
    estimate = truth + np.array([[2.0, 3.0, 4.0, 5.0, 5.0 + STEP]])
    result = metrics.kitti2012_image(estimate, truth)
    assert [result[f"out{t}"] for t in (2, 3, 4, 5)] == [80.0, 60.0, 40.0, 20.0]


def kitti_tree(root, benchmark, truth_all, truth_noc, estimate):
    all_name, noc_name = ("disp_occ_0", "disp_noc_0") if benchmark == "2015" else \
        ("disp_occ", "disp_noc")
    for folder in (all_name, noc_name, "pred"):
        (root / folder).mkdir(parents=True)
    write_kitti_png(root / all_name / "000000_10.png", truth_all)
    write_kitti_png(root / noc_name / "000000_10.png", truth_noc)
    write_kitti_png(root / "pred" / "000000_10.png", estimate)
    result = CliRunner().invoke(main, ["eval", str(root / "pred"), str(root), "--benchmark",
                                       benchmark, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_eval_2015_on_the_boundaries_through_png_files(tmp_path):
    truth = np.array([[10.0, 10.0, 100.0, 100.0]])
    estimate = np.array([[13.0, 13.0 + STEP, 105.0, 105.0 + STEP]])
    scores = kitti_tree(tmp_path, "2015", truth, truth, estimate)
    assert scores["noc"]["D1-all"] == 50.0 and scores["all"]["D1-all"] == 50.0


def test_code_1_is_zero_px_and_valid_code_0_is_a_hole(tmp_path):
    assert encode_kitti_png(np.array([[0.0, np.nan]])).tolist() == [[1, 0]]
    truth = np.array([[STEP, 50.0, 50.0]])
    estimate = np.array([[0.0, 50.0, np.nan]])  # codes 1, 12800, 0
    scores = kitti_tree(tmp_path, "2015", truth, truth, estimate)
    # code 1 decodes to 1/256 px: exact; the hole is filled from its left neighbour (50)
    assert scores["all"]["D1-all"] == 0.0
    assert scores["all"]["density"] == pytest.approx(200 / 3)


@pytest.mark.parametrize("kind", ["2015", "2012"])  # not "benchmark": pytest-benchmark's
def test_eval_keeps_occluded_and_non_occluded_ground_truth_apart(tmp_path, kind):
    truth_all = np.array([[20.0, 20.0, 20.0, 20.0]])
    truth_noc = np.array([[20.0, 20.0, 20.0, np.nan]])  # the last pixel is occluded
    estimate = np.array([[20.0, 20.0, 20.0, 40.0]])  # wrong only where occluded
    scores = kitti_tree(tmp_path, kind, truth_all, truth_noc, estimate)
    if kind == "2015":
        assert scores["noc"]["D1-all"] == 0.0 and scores["all"]["D1-all"] == 25.0
    else:
        assert scores["noc"]["out3"] == 0.0 and scores["all"]["out3"] == 25.0
        assert scores["all"]["avg"] == 5.0 and scores["noc"]["avg"] == 0.0


def test_middlebury_quantiles_by_hand():
    truth = np.full((1, 4), 10.0)
    estimate = truth + np.array([[0.0, 0.6, 1.5, 5.0]])  # sorted errors 0, 0.6, 1.5, 5
    result = metrics.middlebury_metrics(estimate, truth)
    # linear between order statistics: A50 at position 1.5 -> (0.6 + 1.5) / 2; A90 at 2.7
    assert result["A50"] == pytest.approx(1.05)
    assert result["A90"] == pytest.approx(1.5 + 0.7 * 3.5)
    assert result["A95"] == pytest.approx(1.5 + 0.85 * 3.5)  # position 2.85
    assert result["A99"] == pytest.approx(1.5 + 0.97 * 3.5)


def test_an_estimate_without_any_value_counts_as_minus_one_px():
    """The devkit keeps invalid estimates at -1 after background interpolation finds nothing
    to copy: against GT 10 each pixel errs by 11 px."""
    truth = np.full((2, 3), 10.0)
    nothing = np.full((2, 3), np.nan)
    assert metrics.kitti2012_image(nothing, truth)["avg"] == 11.0
    assert metrics.middlebury_metrics(nothing, truth)["avgerr"] == 11.0


def test_an_image_without_ground_truth_scores_nan_not_zero():
    nothing = np.full((2, 3), np.nan)
    result = metrics.kitti2012_image(np.ones((2, 3)), nothing)
    assert sorted(result) == ["avg", "out2", "out3", "out4", "out5"]
    assert all(np.isnan(v) for v in result.values())
    assert metrics.middlebury_metrics(np.ones((2, 3)), nothing) == {}


def test_middlebury_on_the_thresholds_and_one_pixel():
    truth = np.full((1, 4), 10.0)
    estimate = truth + np.array([[0.5, 1.0, 2.0, 4.0]])  # each exactly on a threshold
    result = metrics.middlebury_metrics(estimate, truth)
    assert [result[f"bad{t:g}"] for t in (0.5, 1, 2, 4)] == [75.0, 50.0, 25.0, 0.0]
    one = metrics.middlebury_metrics(np.array([[12.0]]), np.array([[10.0]]))
    assert one["avgerr"] == 2.0 and one["A50"] == 2.0 and one["bad1"] == 100.0
