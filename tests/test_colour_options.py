"""--colormap, --color-range and --legend on the commands; the camera flags' consistency."""
import cv2
import numpy as np
import pytest

from stereo_cli import colorize, predict
from stereo_cli.colormap import COLORMAPS, LEGEND_HEIGHT_PX, robust_range
from stereo_cli.io.files import read_npy
from stereo_cli.methods import METHODS
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT
from tests.test_cli import run


def rgb_of(path):
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


EXAMPLE_PAIRS = {"desk": (SAMPLE_LEFT, SAMPLE_RIGHT),
                 "synthetic": (SAMPLE_LEFT.with_name("synthetic_left.png"),
                               SAMPLE_LEFT.with_name("synthetic_right.png"))}


@pytest.fixture(scope="module")
def estimates():
    """Each method's disparity of each example pair the tests use."""
    return {(pair, method): predict(*paths, method=method, runtime="onnxruntime")
            for pair, paths in EXAMPLE_PAIRS.items() for method in METHODS}


@pytest.mark.parametrize("colormap", COLORMAPS)
def test_a_colour_image_of_each_method_in_each_colormap(estimates, colormap):
    for method, disparity in estimates.items():
        rgb = colorize(disparity, colormap)
        valid = np.isfinite(disparity) & (disparity >= 0)
        assert rgb.shape == (*disparity.shape, 3) and rgb.dtype == np.uint8
        assert (rgb[~valid] == 0).all()
        # the scale spans the map: near its 99th percentile, the top colour of the map
        low, high = robust_range(disparity)
        top = colorize(np.array([[high]]), colormap, (low, high))[0, 0]
        assert (rgb[valid & (disparity >= high)] == top).all(), method
        packed = rgb[valid].astype(np.int32) @ np.array([1 << 16, 1 << 8, 1], np.int32)
        assert len(np.unique(packed)) > 20, method  # distinct colours


def test_the_pair_command_takes_a_colormap_a_range_and_a_legend(tmp_path):
    out = tmp_path / "d.npy"
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out, "--method", "sgbm", "--colormap",
                  "magma", "--color-range", "0", "40", "--legend", "-q"])
    assert result.exit_code == 0, result.output
    colour = rgb_of(tmp_path / "d_color.png")
    assert colour.shape == (480 + LEGEND_HEIGHT_PX, 640, 3)
    np.testing.assert_array_equal(colour[:480], colorize(read_npy(out), "magma", (0, 40)))


@pytest.mark.parametrize("args,message", [
    (["--color-range", "30", "10"], "MIN must be below MAX"),
    (["--color-range", "-2", "10"], "0 or more"),
    (["--colormap", "jet"], "'jet' is not one of"),
    (["--sbs", "--top-bottom"], "--sbs and --top-bottom"),
])
def test_bad_colour_and_frame_options_are_one_line_and_exit_2(tmp_path, args, message):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--method", "sgbm",
                  *args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.output
    assert list(tmp_path.iterdir()) == []


def test_a_batch_with_one_range_colours_equal_disparities_equally(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    cv2.imwrite(str(folder / "a_left.png"), left)
    cv2.imwrite(str(folder / "a_right.png"), right)
    # b: the right view shifted by 12 px, so b's disparities (and robust range) are larger
    cv2.imwrite(str(folder / "b_left.png"), left[:, 12:])
    cv2.imwrite(str(folder / "b_right.png"), right[:, :-12])
    for name, extra in (("fixed", ["--color-range", "0", "60"]), ("own", [])):
        result = run(["batch", folder, "-o", tmp_path / name, "--method", "sgbm", "--format",
                      "npy", "-q", *extra])
        assert result.exit_code == 0, result.output
    for key in ("a", "b"):
        disparity = read_npy(tmp_path / "fixed" / f"{key}.npy")
        np.testing.assert_array_equal(rgb_of(tmp_path / "fixed" / f"{key}_color.png"),
                                      colorize(disparity, "turbo", (0, 60)))
    a, b = (read_npy(tmp_path / "own" / f"{k}.npy") for k in "ab")
    assert robust_range(a) != robust_range(b)  # without the range each file has its own scale
    np.testing.assert_array_equal(rgb_of(tmp_path / "own" / "b_color.png"), colorize(b))


def test_write_rectified_makes_its_folder(tmp_path):
    calibration = tmp_path / "rig.yml"
    storage = cv2.FileStorage(str(calibration), cv2.FILE_STORAGE_WRITE)
    k = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    for name, value in (("K1", k), ("K2", k), ("D1", np.zeros((1, 5))), ("D2", np.zeros((1, 5))),
                        ("R", np.eye(3)), ("T", np.array([[-0.1], [0.0], [0.0]]))):
        storage.write(name, value)
    storage.release()
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--rectify", calibration, "--method", "sgbm",
                  "-o", tmp_path / "d.png", "--write-rectified", tmp_path / "new" / "rect", "-q"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "new" / "rect").iterdir()) == \
        ["d_left.png", "d_right.png"]
