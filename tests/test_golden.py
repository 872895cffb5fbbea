"""The shipped model's values through every inference path, on a colour pair with ground
truth (examples/synthetic_*.png, made by examples/make_synthetic_pair.py).

Two checks, for the Python API, the pair command, batch and kitti, in both engines:
- an accuracy floor against the ground truth, fixed here and never regenerated: a broken
  pipeline (values 0..1, left and right swapped, a crop off by a row) is far above it;
- the golden outputs (tests/golden/, written by `python -m tests.make_golden` for the shipped
  graphs) within 0.01 px: channel order, padding and resizing bugs that stay under the floor
  move pixels by tenths of a pixel to pixels.
"""
import json
import zipfile

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli import predict
from stereo_cli.cli import main
from stereo_cli.io.files import decode_kitti_png, read_disparity, read_image_rgb
from stereo_cli.methods import DEFAULT_METHOD
from tests.conftest import REPO
from tests.make_golden import (GOLDEN, ITERATIONS, LEFT, RIGHT, OTHER_METHODS, golden_path,
                               graph_digest)
from tests.test_kitti import fake_testing_tree

TRUTH = REPO / "examples" / "synthetic_disp.png"
# The floor: the shipped i2 scored EPE 0.38 px, 1.7 % over 3 px when it was set (run 14);
# 0..1 input scores 9.1 px, swapped views 52 px.
FLOOR_EPE_PX, FLOOR_BAD3_PERCENT = 1.0, 5.0
GOLDEN_TOLERANCE_PX = 0.01  # engines differ by ~1e-4 px, the PNG stores 1/256 px


def errors(disparity):
    truth = read_disparity(TRUTH)
    valid = np.isfinite(truth)
    error = np.abs(disparity - truth)[valid]
    return float(error.mean()), float((error > 3).mean() * 100)


def golden(iterations=2, method="iresnet"):
    return read_disparity(golden_path(method, iterations))


def assert_matches_golden(disparity, iterations=2, method="iresnet"):
    difference = np.abs(disparity - golden(iterations, method))
    assert difference.max() <= GOLDEN_TOLERANCE_PX, (
        f"{method} i{iterations} moved by up to {difference.max():.3f} px "
        f"(mean {difference.mean():.4f})")


def test_the_golden_outputs_belong_to_the_shipped_graphs():
    recorded = json.loads((GOLDEN / "graphs.json").read_text())
    for iterations in ITERATIONS:
        assert recorded[f"i{iterations}"] == graph_digest(iterations), (
            "the shipped graphs changed: check tests/test_golden.py's floor still passes, "
            "then run `python -m tests.make_golden`")


def test_the_example_pair_is_colour_and_its_truth_dense():
    left = read_image_rgb(LEFT)
    assert left.shape == (250, 500, 3)  # neither side a multiple of 64: padding and crop
    assert np.abs(left[..., 0] - left[..., 2]).mean() > 20  # red and blue differ: BGR shows
    assert np.isfinite(read_disparity(TRUTH)).mean() > 0.9


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_python_api_above_the_floor_and_on_the_golden_output(runtime):
    disparity = predict(LEFT, RIGHT, runtime=runtime, threads=1, method="iresnet")
    epe, bad3 = errors(disparity)
    assert epe <= FLOOR_EPE_PX and bad3 <= FLOOR_BAD3_PERCENT, (epe, bad3)
    assert_matches_golden(disparity)
    arrays = predict(read_image_rgb(LEFT), read_image_rgb(RIGHT), runtime=runtime, threads=1,
                     method="iresnet")
    assert_matches_golden(arrays)  # arrays are RGB, files are read as RGB


@pytest.mark.parametrize("method", OTHER_METHODS)
def test_every_method_above_the_floor_and_on_its_golden_output(method):
    disparity = predict(LEFT, RIGHT, runtime="onnxruntime", threads=1, method=method)
    epe, bad3 = errors(disparity)
    assert epe <= FLOOR_EPE_PX and bad3 <= FLOOR_BAD3_PERCENT, (epe, bad3)
    assert_matches_golden(disparity, method=method)


def test_the_fused_method_at_least_as_accurate_as_sgbm_alone():
    fused = errors(predict(LEFT, RIGHT, runtime="onnxruntime", threads=1, method="sgbm-fused"))
    sgbm = errors(predict(LEFT, RIGHT, method="sgbm"))
    assert fused[0] <= sgbm[0] and fused[1] <= sgbm[1], (fused, sgbm)


def test_every_refinement_count_on_its_golden_output():
    for iterations in ITERATIONS:
        assert_matches_golden(predict(LEFT, RIGHT, iterations=iterations, method="iresnet",
                                      runtime="onnxruntime", threads=1), iterations)


@pytest.mark.parametrize("method", ["iresnet", *OTHER_METHODS])
def test_the_floor_and_the_golden_catch_broken_pipelines(method):
    left, right = read_image_rgb(LEFT), read_image_rgb(RIGHT)

    def run_method(a, b):
        return predict(a, b, runtime="onnxruntime", threads=1, method=method)
    assert errors(run_method(right, left))[0] > 3 * FLOOR_EPE_PX  # the views swapped
    if method == "iresnet":
        assert errors(run_method(left / 255, right / 255))[0] > 3 * FLOOR_EPE_PX
    if method != "sgbm":  # SGBM matches image gradients, whose scale and order it ignores
        for wrong in (run_method(left / 255, right / 255),
                      run_method(left[..., ::-1], right[..., ::-1])):
            with pytest.raises(AssertionError):
                assert_matches_golden(wrong, method=method)
    shifted = run_method(np.pad(left, ((1, 0), (0, 0), (0, 0)), mode="edge")[:-1],  # a row off
                         np.pad(right, ((1, 0), (0, 0), (0, 0)), mode="edge")[:-1])
    with pytest.raises(AssertionError):
        assert_matches_golden(shifted, method=method)


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_the_pair_command_writes_the_golden_output(tmp_path):
    result = run([LEFT, RIGHT, "-o", tmp_path / "d.pfm", "--runtime", "onnxruntime",
                  "--threads", "1", "--no-color"])
    assert result.exit_code == 0, result.output
    assert_matches_golden(read_disparity(tmp_path / "d.pfm"), method=DEFAULT_METHOD)
    result = run([LEFT, RIGHT, "-o", tmp_path / "d.png", "--runtime", "openvino", "--iters", "3",
                  "--method", "iresnet"])
    assert result.exit_code == 0
    assert_matches_golden(read_disparity(tmp_path / "d.png"), 3)
    for method in OTHER_METHODS:
        result = run([LEFT, RIGHT, "-o", tmp_path / f"{method}.png", "--method", method])
        assert result.exit_code == 0, result.output
        assert_matches_golden(read_disparity(tmp_path / f"{method}.png"), method=method)


def test_batch_writes_the_golden_output(tmp_path):
    (tmp_path / "in" / "scene").mkdir(parents=True)
    for side, source in (("left", LEFT), ("right", RIGHT)):
        (tmp_path / "in" / "scene" / f"pair_{side}.png").write_bytes(source.read_bytes())
    result = run(["batch", tmp_path / "in", "-o", tmp_path / "out", "-q", "--format", "npy"])
    assert result.exit_code == 0, result.output
    assert_matches_golden(np.load(tmp_path / "out" / "scene" / "pair.npy"),
                          method=DEFAULT_METHOD)


def test_a_kitti_submission_holds_the_golden_output_for_its_frame(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2015")
    for side, folder in ((LEFT, "image_2"), (RIGHT, "image_3")):
        (testing / folder / "000007_10.png").write_bytes(side.read_bytes())
    result = run(["kitti", testing, "-o", tmp_path / "sub.zip", "--benchmark", "2015", "-q"])
    assert result.exit_code == 0, result.output
    with zipfile.ZipFile(tmp_path / "sub.zip") as archive:
        codes = cv2.imdecode(np.frombuffer(archive.read("disp_0/000007_10.png"), np.uint8),
                             cv2.IMREAD_UNCHANGED)
    disparity = decode_kitti_png(codes)
    epe, _ = errors(disparity)
    assert epe <= FLOOR_EPE_PX  # image_2 is the left view
    assert_matches_golden(disparity, method=DEFAULT_METHOD)
