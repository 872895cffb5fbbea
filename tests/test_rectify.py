"""--rectify: a raw pair made by distorting and rotating a rectified pair with a known rig
comes back to the rectified pair's disparity; an identity rig changes nothing."""
import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli.cameras.rectify import (Rectifier, rectification_of, remapped,
                                        undistort_rectify_map)
from stereo_cli.cameras.rig import RawRig
from stereo_cli.cli import main
from stereo_cli.io.files import read_disparity, read_image_rgb
from tests.conftest import REPO

LEFT, RIGHT = REPO / "examples" / "synthetic_left.png", REPO / "examples" / "synthetic_right.png"
WIDTH, HEIGHT = 500, 250


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def raw_rig() -> RawRig:
    """A rig with lens distortion, unequal cameras and a rotated right camera."""
    f = 0.9 * WIDTH
    return RawRig(np.array([[f, 0, WIDTH / 2 - 3], [0, f * 1.01, HEIGHT / 2 + 2], [0, 0, 1]]),
                  np.array([-0.12, 0.03, 0.001, -0.001, 0.0]),
                  np.array([[f * 1.02, 0, WIDTH / 2 + 4], [0, f * 1.03, HEIGHT / 2 - 1],
                            [0, 0, 1]]),
                  np.array([-0.08, 0.01, -0.001, 0.001, 0.0]),
                  cv2.Rodrigues(np.array([0.01, -0.02, 0.015]))[0],
                  np.array([-0.1, 0.002, 0.001]), image_size=(WIDTH, HEIGHT))


def raw_view(rectified: np.ndarray, intrinsics, distortion, rotation, projection):
    """What the raw camera saw: each raw pixel takes the rectified image where the rig's
    rectification sends it (cv2.undistortPoints with R and P)."""
    rows, columns = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    points = np.stack([columns.ravel(), rows.ravel()], axis=1).reshape(-1, 1, 2)
    where = cv2.undistortPoints(points, intrinsics, distortion, R=rotation, P=projection)
    where = where.reshape(HEIGHT, WIDTH, 2).astype(np.float32)
    return cv2.remap(rectified, where[..., 0], where[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REFLECT)


def write_rig(path, rig: RawRig, size=(WIDTH, HEIGHT)):
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("imageSize", np.array(size, np.float64))
    for name, value in zip(("K1", "D1", "K2", "D2", "R", "T"),
                           (rig.left_intrinsics, rig.left_distortion, rig.right_intrinsics,
                            rig.right_distortion, rig.rotation, rig.translation)):
        storage.write(name, np.asarray(value, np.float64))
    storage.release()
    return path


@pytest.fixture(scope="module")
def raw_pair(tmp_path_factory):
    """(raw left path, raw right path, rig file) of the synthetic pair seen by raw_rig()."""
    folder = tmp_path_factory.mktemp("raw")
    rig = raw_rig()
    rectification = rectification_of(rig, (WIDTH, HEIGHT))
    for name, source, k, d, r, p in (
            ("left", LEFT, rig.left_intrinsics, rig.left_distortion,
             rectification.left_rotation, rectification.left_projection),
            ("right", RIGHT, rig.right_intrinsics, rig.right_distortion,
             rectification.right_rotation, rectification.right_projection)):
        raw = raw_view(cv2.imread(str(source)), k, d, r, p)
        cv2.imwrite(str(folder / f"raw_{name}.png"), raw)
    return folder / "raw_left.png", folder / "raw_right.png", write_rig(folder / "rig.yml", rig)


def textured(image_path) -> np.ndarray:
    """Pixels with a horizontal gradient over 20 grey levels per px, 8 px from the border."""
    grey = cv2.cvtColor(read_image_rgb(image_path), cv2.COLOR_RGB2GRAY)
    mask = np.abs(cv2.Sobel(grey, cv2.CV_32F, 1, 0)) > 20
    mask[:8], mask[-8:], mask[:, :8], mask[:, -8:] = False, False, False, False
    return mask


def test_a_raw_pair_rectified_agrees_with_the_rectified_pair(raw_pair, tmp_path):
    raw_left, raw_right, rig = raw_pair
    assert run([LEFT, RIGHT, "-o", tmp_path / "plain.png", "-q"]).exit_code == 0
    unrectified = run([raw_left, raw_right, "-o", tmp_path / "raw.png", "-q"])
    rectified = run([raw_left, raw_right, "--rectify", rig, "-o", tmp_path / "rect.png",
                     "--write-rectified", tmp_path, "-q"])
    assert unrectified.exit_code == 0 and rectified.exit_code == 0, rectified.output
    plain = read_disparity(tmp_path / "plain.png")
    mask = textured(LEFT)
    error_px = np.abs(read_disparity(tmp_path / "rect.png") - plain)[mask]
    assert np.nanmean(error_px) < 0.5
    # the rig is far from rectified: without --rectify the same pixels are far off
    assert np.nanmean(np.abs(read_disparity(tmp_path / "raw.png") - plain)[mask]) > 2.0
    back = read_image_rgb(tmp_path / "rect_left.png")
    assert back.shape == (HEIGHT, WIDTH, 3)
    assert np.abs(back - read_image_rgb(LEFT))[mask].mean() < 8  # resampled twice
    assert (tmp_path / "rect_right.png").is_file()


def test_depth_after_rectify_uses_the_rectified_projection(raw_pair, tmp_path):
    raw_left, raw_right, rig = raw_pair
    result = run([raw_left, raw_right, "--rectify", rig, "-o", tmp_path / "d.pfm",
                  "--depth", tmp_path / "z.npy", "--no-color", "-q"])
    assert result.exit_code == 0, result.output
    rectification = rectification_of(raw_rig(), (WIDTH, HEIGHT))
    f = rectification.left_projection[0, 0]
    baseline = -rectification.right_projection[0, 3] / f
    disparity, depth = read_disparity(tmp_path / "d.pfm"), np.load(tmp_path / "z.npy")
    valid = disparity > 0
    assert np.allclose(depth[valid], f * baseline / disparity[valid], rtol=1e-5)


def test_an_identity_rig_changes_nothing(tmp_path):
    k = np.array([[400.0, 0, 240.0], [0, 400.0, 130.0], [0, 0, 1]])
    identity = RawRig(k, np.zeros(5), k, np.zeros(5), np.eye(3), np.array([-0.1, 0, 0]))
    write_rig(tmp_path / "identity.yml", identity)
    assert run([LEFT, RIGHT, "-o", tmp_path / "plain.png", "-q"]).exit_code == 0
    result = run([LEFT, RIGHT, "--rectify", tmp_path / "identity.yml", "-o",
                  tmp_path / "rect.png", "-q"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "rect.png").read_bytes() == (tmp_path / "plain.png").read_bytes()
    assert undistort_rectify_map(k, np.zeros(5), np.eye(3), np.hstack([k, np.zeros((3, 1))]),
                                 (WIDTH, HEIGHT)) is None
    # a hundredth of a pixel off the identity is a remap
    shifted = k + np.array([[0, 0, 0.01], [0, 0, 0], [0, 0, 0]])
    map_x, map_y = undistort_rectify_map(k, np.zeros(5), np.eye(3),
                                         np.hstack([shifted, np.zeros((3, 1))]), (WIDTH, HEIGHT))
    assert np.allclose(map_x - np.arange(WIDTH), -0.01, atol=1e-4)
    assert np.allclose(map_y - np.arange(HEIGHT)[:, None], 0, atol=1e-4)
    image = np.zeros((2, 2, 3), np.float32)
    assert remapped(image, None) is image


def test_the_maps_are_made_once_per_frame_size():
    rectifier = Rectifier(raw_rig())
    first = rectifier.maps(WIDTH, HEIGHT)
    assert rectifier.maps(WIDTH, HEIGHT) is first and list(rectifier.made) == [(WIDTH, HEIGHT)]
    # alpha 1 keeps every raw pixel: a smaller focal length than alpha 0's zoom
    wide = Rectifier(raw_rig(), alpha=1.0).maps(WIDTH, HEIGHT).rectification
    assert wide.left_projection[0, 0] < first.rectification.left_projection[0, 0]


def vertical_rig() -> RawRig:
    k = np.array([[400.0, 0, 250.0], [0, 400.0, 125.0], [0, 0, 1]])
    return RawRig(k, np.zeros(5), k, np.zeros(5), np.eye(3), np.array([0.0, -0.1, 0.0]),
                  image_size=(WIDTH, HEIGHT))


@pytest.mark.parametrize("extra, message", [
    (["--calib", REPO / "examples" / "desk_calibration.json"], "leave out --calib"),
    (["--focal", "400", "--baseline", "0.1"], "leave out --calib and --focal/--baseline"),
])
def test_rectify_with_another_calibration_is_one_line(raw_pair, tmp_path, extra, message):
    raw_left, raw_right, rig = raw_pair
    result = run([raw_left, raw_right, "--rectify", rig, "-o", tmp_path / "d.png", *extra])
    assert result.exit_code == 1 and message in result.output
    assert len(result.output.splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_bad_rigs_are_one_line_and_write_nothing(raw_pair, tmp_path):
    raw_left, raw_right, _ = raw_pair
    folder = tmp_path / "calib"
    folder.mkdir()
    (folder / "notes.txt").write_text("hello\n")
    write_rig(folder / "small.yml", raw_rig(), size=(640, 480))
    write_rig(folder / "vertical.yml", vertical_rig())
    out = tmp_path / "out"
    out.mkdir()
    for calibration, message in (
            (folder / "notes.txt", "not a raw stereo calibration this tool reads"),
            (folder / "small.yml", "is for 640x480 frames, these are 500x250"),
            (folder / "vertical.yml", "the cameras lie one above the other"),
            (folder / "missing.yml", "no such calibration file")):
        result = run([raw_left, raw_right, "--rectify", calibration, "-o", out / "d.png"])
        assert result.exit_code == 1 and message in result.output, result.output
        assert len(result.output.splitlines()) == 1
    no_rectify = run([raw_left, raw_right, "-o", out / "d.png", "--write-rectified", out])
    assert no_rectify.exit_code == 1 and "give --rectify CALIB" in no_rectify.output
    assert list(out.iterdir()) == []


def test_batch_rectifies_every_pair_and_writes_them_in_the_layout_it_reads(raw_pair, tmp_path):
    raw_left, raw_right, rig = raw_pair
    scene = tmp_path / "in" / "scene"
    scene.mkdir(parents=True)
    (scene / "a_left.png").write_bytes(raw_left.read_bytes())
    (scene / "a_right.png").write_bytes(raw_right.read_bytes())
    result = run(["batch", tmp_path / "in", "-o", tmp_path / "out", "--rectify", rig,
                  "--write-rectified", tmp_path / "rect", "-q", "--no-color"])
    assert result.exit_code == 0, result.output
    assert run([raw_left, raw_right, "--rectify", rig, "-o", tmp_path / "one.png", "-q",
                "--no-color"]).exit_code == 0
    assert (tmp_path / "out/scene/a.png").read_bytes() == (tmp_path / "one.png").read_bytes()
    again = run(["batch", tmp_path / "rect", "-o", tmp_path / "again", "-q", "--no-color"])
    assert again.exit_code == 0 and (tmp_path / "again/scene/a.png").is_file()


def test_the_api_rectifies_as_the_command_does(raw_pair, tmp_path):
    from stereo_cli import predict
    from stereo_cli.io.files import write_kitti_png
    raw_left, raw_right, rig = raw_pair
    assert run([raw_left, raw_right, "--rectify", rig, "-o", tmp_path / "cli.png", "-q",
                "--no-color"]).exit_code == 0
    # onnxruntime, as the command runs one pair (the API takes OpenVINO where installed)
    write_kitti_png(tmp_path / "api.png", predict(raw_left, raw_right, rectify=rig,
                                                 runtime="onnxruntime"))
    assert (tmp_path / "api.png").read_bytes() == (tmp_path / "cli.png").read_bytes()
