"""--confidence, --min-confidence and eval --confidence as a user runs them, and the API."""
import json
import shutil

import cv2
import numpy as np
import onnx
import pytest
from click.testing import CliRunner
from plyfile import PlyData

from stereo_cli import predict
from stereo_cli.cli import main
from stereo_cli.confidence.model import METADATA_KEY
from stereo_cli.confidence.sparsification import sparsification, threshold_oracle
from stereo_cli.io.files import read_confidence, read_disparity, read_pfm, write_confidence
from stereo_cli.methods import METHODS
from stereo_cli.network.session import bundled_models_dir
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT

SYNTHETIC_LEFT = REPO / "examples" / "synthetic_left.png"
SYNTHETIC_RIGHT = REPO / "examples" / "synthetic_right.png"
SYNTHETIC_TRUTH = REPO / "examples" / "synthetic_disp.png"
CALIBRATION = REPO / "examples" / "desk_calibration.json"


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args], prog_name="stereo-disp")


@pytest.mark.parametrize("suffix", [".png", ".pfm", ".npy"])
def test_confidence_map_range_size_and_dtype(tmp_path, suffix):
    out = tmp_path / f"conf{suffix}"
    result = run([SYNTHETIC_LEFT, SYNTHETIC_RIGHT, "-o", tmp_path / "d.png", "--confidence",
                  out, "--no-color"])
    assert result.exit_code == 0, result.output
    assert str(out) in result.output
    if suffix == ".png":
        codes = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
        assert codes.dtype == np.uint16 and codes.shape == (250, 500)
    values = read_confidence(out)
    assert values.dtype == np.float32 and values.shape == (250, 500)
    assert 0 <= values.min() and values.max() <= 1 and values.std() > 0.01


def test_confidence_codec_round_trips(tmp_path):
    confidence = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    for suffix in (".png", ".pfm", ".npy"):
        write_confidence(tmp_path / f"c{suffix}", confidence)
        back = read_confidence(tmp_path / f"c{suffix}")
        np.testing.assert_allclose(back, confidence, atol=0.5 / 65535 if suffix == ".png" else 0)


def test_the_confidence_follows_the_error_on_a_pair_with_ground_truth():
    left = cv2.imread(str(SYNTHETIC_LEFT))[:, :, ::-1]
    right = cv2.imread(str(SYNTHETIC_RIGHT))[:, :, ::-1]
    truth = read_disparity(SYNTHETIC_TRUTH)
    disparity, confidence = predict(left, right, confidence=True)
    valid = np.isfinite(truth)
    error, sure = np.abs(disparity - truth)[valid], confidence[valid]
    # this pair's errors are nearly all a third of a pixel; about 1 % are off by more than
    # 1 px: a right pixel outranks a wrong one nine times in ten or more (the ROC area), the
    # least sure 5 % hold the wrong ones at five times their share, and the sparsification
    # area gains over no ranking at all (the mean error) at least half of what a perfect
    # detector of the wrong pixels gains (threshold_oracle; within the right ones the order
    # is noise, so how much any ranking can gain depends on how many are wrong)
    wrong = error > 1.0
    assert 0.002 < wrong.mean() < 0.05
    ranks = np.argsort(np.argsort(sure)) + 1.0
    roc_area = (ranks[~wrong].mean() - (np.sum(~wrong) + 1) / 2) / wrong.sum()
    assert roc_area > 0.9
    least_sure = np.argsort(sure, kind="stable")[:int(0.05 * sure.size)]
    assert wrong[least_sure].mean() > 5 * wrong.mean()
    detector = threshold_oracle(error, 1.0, np.random.default_rng(0))
    detector_gain = error.mean() - sparsification(error, detector)["auc"]
    assert error.mean() - sparsification(error, sure)["auc"] > 0.5 * detector_gain > 0


@pytest.mark.parametrize("method", METHODS)
def test_a_pixel_made_wrong_on_purpose_gets_less_confidence(method):
    left = cv2.imread(str(SYNTHETIC_LEFT))[:, :, ::-1].astype(np.float32)
    right = cv2.imread(str(SYNTHETIC_RIGHT))[:, :, ::-1].astype(np.float32)
    rng = np.random.default_rng(0)
    y, x = 125, 300
    broken = left.copy()  # a patch of noise that matches nothing in the right view
    broken[y - 6:y + 7, x - 6:x + 7] = rng.uniform(0, 255, (13, 13, 3))
    _, before = predict(left, right, method=method, confidence=True)
    _, after = predict(broken, right, method=method, confidence=True)
    ring = np.zeros(left.shape[:2], bool)
    ring[y - 20:y + 21, x - 20:x + 21] = True
    ring[y - 10:y + 11, x - 10:x + 11] = False
    assert after[y, x] < np.median(after[ring])
    assert after[y, x] < before[y, x]


def test_min_confidence_masks_exactly_the_pixels_below_it(tmp_path):
    threshold = 0.5
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "plain.pfm", "--confidence",
                  tmp_path / "c.npy", "--no-color", "-q"])
    assert result.exit_code == 0, result.output
    confidence = np.load(tmp_path / "c.npy")
    below = confidence < threshold
    assert 0.01 < below.mean() < 0.99
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--min-confidence",
                  threshold, "--calib", CALIBRATION, "--depth", tmp_path / "z.npy",
                  "--points", tmp_path / "p.ply", "--confidence", tmp_path / "c2.npy"])
    assert result.exit_code == 0, result.output
    np.testing.assert_array_equal(np.load(tmp_path / "c2.npy"), confidence)
    codes = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(codes == 0, below)  # 0 = invalid, as the devkit reads it
    plain = read_pfm(tmp_path / "plain.pfm")
    np.testing.assert_allclose(read_disparity(tmp_path / "d.png")[~below], plain[~below],
                               atol=1 / 256)
    depth = np.load(tmp_path / "z.npy")
    assert np.isnan(depth[below]).all() and np.isfinite(depth[~below]).mean() > 0.9
    vertices = PlyData.read(str(tmp_path / "p.ply"))["vertex"]
    assert len(vertices) == int((np.isfinite(depth) & ~below).sum())
    assert vertices["confidence"].min() >= threshold
    assert sorted(vertices["confidence"]) == sorted(confidence[np.isfinite(depth) & ~below])


def test_pfm_and_npy_mark_masked_pixels_as_their_formats_do(tmp_path):
    for suffix, invalid in ((".pfm", np.isinf), (".npy", np.isnan)):
        out = tmp_path / f"d{suffix}"
        result = run([SYNTHETIC_LEFT, SYNTHETIC_RIGHT, "-o", out, "--min-confidence", "0.9",
                      "--no-color", "-q"])
        assert result.exit_code == 0, result.output
        raw = read_pfm(out) if suffix == ".pfm" else np.load(out)
        assert 0 < invalid(raw).mean() < 1


def test_batch_writes_a_confidence_map_beside_each_disparity(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(SYNTHETIC_LEFT, folder / "scene_left.png")
    shutil.copy(SYNTHETIC_RIGHT, folder / "scene_right.png")
    result = run(["batch", folder, "-o", tmp_path / "out", "--confidence", "-q", "--no-color"])
    assert result.exit_code == 0, result.output
    codes = cv2.imread(str(tmp_path / "out" / "scene_conf.png"), cv2.IMREAD_UNCHANGED)
    assert codes.dtype == np.uint16 and codes.shape == (250, 500)
    single = tmp_path / "single.png"
    assert run([SYNTHETIC_LEFT, SYNTHETIC_RIGHT, "-o", tmp_path / "d.png", "--confidence",
                single, "-q"]).exit_code == 0
    np.testing.assert_allclose(read_confidence(tmp_path / "out" / "scene_conf.png"),
                               read_confidence(single), atol=2e-3)  # engines agree to ~1e-3


def test_eval_prints_the_sparsification_against_the_optimal(tmp_path):
    scene = tmp_path / "gt" / "synthetic"
    scene.mkdir(parents=True)
    truth = read_disparity(SYNTHETIC_TRUTH)
    from stereo_cli.io.files import write_pfm
    write_pfm(scene / "disp0GT.pfm", truth)
    pred = tmp_path / "pred"
    (pred / "synthetic").mkdir(parents=True)
    assert run([SYNTHETIC_LEFT, SYNTHETIC_RIGHT, "-o", pred / "synthetic" / "disp0.pfm",
                "--confidence", pred / "synthetic" / "disp0_conf.png", "-q"]).exit_code == 0
    result = run(["eval", pred, tmp_path / "gt", "--benchmark", "middlebury", "--confidence",
                  pred, "--json"])
    assert result.exit_code == 0, result.output
    scores = json.loads(result.output)
    assert scores["images"] == 1 and len(scores["epe"]["curve"]) == 20
    assert scores["epe"]["optimal_auc"] <= scores["epe"]["auc"] < scores["epe"]["curve"][-1]
    # an oracle confidence (1 / (1 + the true error)) is optimal
    estimate = read_pfm(pred / "synthetic" / "disp0.pfm")
    oracle = 1 / (1 + np.abs(np.nan_to_num(estimate - truth, nan=0.0)))
    write_confidence(tmp_path / "oracle.pfm", oracle)
    result = run(["eval", pred / "synthetic" / "disp0.pfm", scene / "disp0GT.pfm",
                  "--benchmark", "middlebury", "--confidence", tmp_path / "oracle.pfm"])
    assert result.exit_code == 0, result.output
    assert "AUC EPE" in result.output and "1.00x)" in result.output.splitlines()[-2]


def without_confidence_model(tmp_path):
    """A copy of the shipped i2 graph without its fitted confidence model."""
    tmp_path.mkdir()
    source = bundled_models_dir() / "iresnet-eighth-i2.onnx"
    graph = onnx.load(str(source), load_external_data=False)
    kept = [p for p in graph.metadata_props if p.key != METADATA_KEY]
    del graph.metadata_props[:]
    graph.metadata_props.extend(kept)
    shutil.copy(bundled_models_dir() / "iresnet-eighth.weights", tmp_path)
    onnx.save(graph, str(tmp_path / "bare.onnx"))
    return tmp_path / "bare.onnx"


@pytest.mark.parametrize("case, message, code", [
    (["--confidence", "c.jpg"], "a confidence map goes to .png (16-bit), .pfm or .npy", 1),
    (["--min-confidence", "1.5"], "1.5 is not in the range 0<=x<=1", 2),
    (["--min-confidence", "-0.1"], "is not in the range 0<=x<=1", 2),
])
def test_bad_confidence_options_are_one_line_and_write_nothing(tmp_path, case, message, code):
    case = [str(tmp_path / c) if c.startswith("c.") else c for c in case]
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", *case])
    assert result.exit_code == code and message in result.output
    assert list(tmp_path.iterdir()) == []


def test_a_graph_without_a_confidence_model_is_refused_before_anything_is_written(tmp_path):
    bare = without_confidence_model(tmp_path / "model")
    out = tmp_path / "out"
    out.mkdir()
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out / "d.png", "--model", bare,
                  "--confidence", out / "c.png"])
    assert result.exit_code == 1 and "gives no confidence" in result.output
    assert len(result.output.strip().splitlines()) == 1 and list(out.iterdir()) == []
    plain = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out / "d.png", "--model", bare, "-q"])
    assert plain.exit_code == 0  # without confidence the graph runs as before


def test_the_api_returns_the_confidence_on_request():
    disparity = predict(SYNTHETIC_LEFT, SYNTHETIC_RIGHT)
    both, confidence = predict(SYNTHETIC_LEFT, SYNTHETIC_RIGHT, confidence=True)
    np.testing.assert_array_equal(disparity, both)  # asking for it changes no disparity
    masked = predict(SYNTHETIC_LEFT, SYNTHETIC_RIGHT, min_confidence=0.5)
    np.testing.assert_array_equal(np.isnan(masked), confidence < 0.5)
    with pytest.raises(ValueError, match="0..1"):
        predict(SYNTHETIC_LEFT, SYNTHETIC_RIGHT, min_confidence=2)


def layout(benchmark, root, estimate, truth, confidence):
    """(PRED, GT, CONFIDENCE) paths of one image in the benchmark's layout."""
    from stereo_cli.io.files import write_kitti_png, write_pfm
    pred, gt, conf = root / "pred", root / "gt", root / "conf"
    if benchmark == "2015":
        (gt / "disp_occ_0").mkdir(parents=True)
        write_kitti_png(gt / "disp_occ_0" / "000000_10.png", truth)
        pred.mkdir()
        write_kitti_png(pred / "000000_10.png", estimate)
        conf.mkdir()
        write_confidence(conf / "000000_10_conf.png", confidence)
    else:  # Scene Flow: a tree of .pfm ground truth, predictions and maps at the same places
        for folder in (gt / "a", pred / "a", conf / "a"):
            folder.mkdir(parents=True)
        write_pfm(gt / "a" / "0001.pfm", truth)
        write_pfm(pred / "a" / "0001.pfm", estimate)
        write_confidence(conf / "a" / "0001_conf.npy", confidence)
    return pred, gt, conf


@pytest.mark.parametrize("benchmark", ["2015", "sceneflow"])
def test_eval_confidence_reads_the_kitti_and_scene_flow_layouts(tmp_path, benchmark):
    truth = np.tile(np.linspace(10, 40, 32, dtype=np.float32), (24, 1))
    error = np.zeros_like(truth)
    error[:, :8] = 6.0  # a quarter of the pixels 6 px off
    estimate = truth + error
    oracle = np.where(error > 0, 0.1, 0.9).astype(np.float32)
    pred, gt, conf = layout(benchmark, tmp_path, estimate, truth, oracle)
    result = run(["eval", pred, gt, "--benchmark", benchmark, "--confidence", conf, "--json"])
    assert result.exit_code == 0, result.output
    scores = json.loads(result.output)
    # the 75 % most confident are exact (KITTI PNGs keep 1/256 px), the rest 6 px off
    assert scores["epe"]["curve"][14] == pytest.approx(0.0, abs=0.01)
    assert scores["epe"]["curve"][-1] == pytest.approx(1.5, abs=0.01)
    assert scores["epe"]["ratio"] == pytest.approx(1.0, abs=0.01)
    write_confidence(next(p for p in conf.rglob("*_conf.*")), 1 - oracle)  # the wrong way round
    worst = json.loads(run(["eval", pred, gt, "--benchmark", benchmark, "--confidence", conf,
                            "--json"]).output)
    assert worst["epe"]["curve"][0] == pytest.approx(6.0, abs=0.01) and worst["epe"]["ratio"] > 3


def test_eval_confidence_without_a_map_is_one_line(tmp_path):
    truth = np.full((8, 8), 10.0, np.float32)
    pred, gt, conf = layout("sceneflow", tmp_path, truth, truth, np.ones_like(truth))
    for path in conf.rglob("*_conf.*"):
        path.unlink()
    result = run(["eval", pred, gt, "--benchmark", "sceneflow", "--confidence", conf])
    assert result.exit_code == 1 and "no confidence map for a/0001" in result.output


def test_both_engines_give_the_same_confidence():
    maps = [predict(SYNTHETIC_LEFT, SYNTHETIC_RIGHT, runtime=runtime, confidence=True)[1]
            for runtime in ("onnxruntime", "openvino")]
    np.testing.assert_allclose(maps[0], maps[1], atol=2e-3)  # the signals come from the graph
