"""`stereo-disp calibrate`: every input layout, the files it writes read back by --rectify,
and bad input as one line with nothing written."""
import cv2
import numpy as np
import pytest

from stereo_cli.cameras.rig import read_rig
from tests.board_scenes import SQUARE_M, charuco_texture, stereo_views, true_rig
from tests.test_cli import run

TRUE_BASELINE = float(np.linalg.norm(true_rig().translation))


@pytest.fixture(scope="session")
def views():
    return stereo_views(8, seed=1)


def write_pairs(folder, views, left_name, right_name):
    """Each view as two PNGs, named by left_name(i) and right_name(i) under `folder`."""
    for i, (left, right) in enumerate(views):
        for name, image in ((left_name(i), left), (right_name(i), right)):
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), image)
    return folder


def calibrated(tmp_path, *args):
    """Run the command; return (its result, the rig it wrote)."""
    out = tmp_path / "stereo.yml"
    result = run(["calibrate", *args, "--square", SQUARE_M, "-o", out, "-q"])
    assert result.exit_code == 0, result.output
    return result, read_rig(out)


def assert_true_baseline(rig, within=0.01):
    assert abs(np.linalg.norm(rig.translation) / TRUE_BASELINE - 1) < within


@pytest.mark.parametrize("left_name,right_name", [
    (lambda i: f"left{i + 1:02d}.jpg", lambda i: f"right{i + 1:02d}.jpg"),  # OpenCV's samples
    (lambda i: f"p{i}_left.png", lambda i: f"p{i}_right.png"),
    (lambda i: f"left/{i:03d}.png", lambda i: f"right/{i:03d}.png"),
    (lambda i: f"image_2/{i:06d}_10.png", lambda i: f"image_3/{i:06d}_10.png"),
])
def test_one_folder_of_pairs_in_any_layout(tmp_path, views, left_name, right_name):
    folder = write_pairs(tmp_path / "boards", views, left_name, right_name)
    result, rig = calibrated(tmp_path, folder, "--board", "9x6")
    assert_true_baseline(rig)
    assert "8 used, 0 dropped" in result.output and "rms reprojection error" in result.output


def test_two_folders_matched_by_name(tmp_path, views):
    write_pairs(tmp_path, views, lambda i: f"cam0/{i:02d}.png", lambda i: f"cam1/{i:02d}.png")
    _, rig = calibrated(tmp_path, tmp_path / "cam0", tmp_path / "cam1", "--board", "9x6")
    assert_true_baseline(rig)


@pytest.mark.parametrize("flag,axis", [("--sbs", 1), ("--top-bottom", 0)])
def test_frames_holding_both_views(tmp_path, views, flag, axis):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, (left, right) in enumerate(views):
        cv2.imwrite(str(folder / f"f{i}.png"), np.concatenate([left, right], axis=axis))
    _, rig = calibrated(tmp_path, folder, flag, "--board", "9x6")
    assert_true_baseline(rig)
    assert rig.image_size == (640, 480)


def write_video(path, frames):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10,
                             frames[0].shape[1::-1])
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def test_a_side_by_side_video_and_two_synchronised_ones(tmp_path, views):
    sbs = write_video(tmp_path / "sbs.avi", [np.hstack(v) for v in views for _ in range(2)])
    result, rig = calibrated(tmp_path, sbs, "--sbs", "--board", "9x6", "--every", "2")
    assert "8 used" in result.output  # 16 frames, every 2nd
    assert_true_baseline(rig, within=0.02)  # Motion JPEG's losses
    left = write_video(tmp_path / "left.avi", [v[0] for v in views])
    right = write_video(tmp_path / "right.avi", [v[1] for v in views])
    _, rig = calibrated(tmp_path, left, right, "--board", "9x6")
    assert_true_baseline(rig, within=0.02)


def test_a_charuco_board(tmp_path):
    texture = charuco_texture((10, 7), cv2.aruco.DICT_4X4_50, 0.7 * SQUARE_M)
    views = stereo_views(8, seed=5, texture=texture)
    folder = write_pairs(tmp_path / "boards", views, lambda i: f"{i}_left.png",
                         lambda i: f"{i}_right.png")
    result, rig = calibrated(tmp_path, folder, "--charuco", "10x7", "--dictionary",
                             "DICT_4X4_50", "--marker", 0.7 * SQUARE_M)
    assert_true_baseline(rig)
    assert "ChArUco 10x7" in result.output


def test_calibrate_then_rectify_on_the_next_line(tmp_path, views):
    folder = write_pairs(tmp_path / "boards", views, lambda i: f"{i}_left.png",
                         lambda i: f"{i}_right.png")
    out = tmp_path / "stereo.yml"
    result = run(["calibrate", folder, "--board", "9x6", "--square", SQUARE_M, "-o", out,
                  "--ros", tmp_path / "ros", "--preview", tmp_path / "preview", "-q"])
    assert result.exit_code == 0, result.output
    for calibration in (out, tmp_path / "ros"):
        rectified = run([folder / "0_left.png", folder / "0_right.png", "--rectify",
                         calibration, "--method", "sgbm", "-o", tmp_path / "d.png",
                         "--write-rectified", tmp_path / "rect", "-q"])
        assert rectified.exit_code == 0, rectified.output
        pair = [cv2.imread(str(tmp_path / "rect" / f"d_{side}.png"), cv2.IMREAD_GRAYSCALE)
                for side in ("left", "right")]
        found = [cv2.findChessboardCornersSB(v, (9, 6))[1].reshape(-1, 2) for v in pair]
        assert np.abs(found[0][:, 1] - found[1][:, 1]).mean() < 0.3
    preview = cv2.imread(str(tmp_path / "preview" / "rectified_preview.png"))
    assert preview.shape == (480, 1280, 3)


def assert_refused(result, tmp_path, message):
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.output
    assert not (tmp_path / "stereo.yml").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".stereo")]


def refused(tmp_path, *args):
    return run(["calibrate", *args, "-o", tmp_path / "stereo.yml", "-q"])


def test_bad_input_gets_one_line_and_nothing_written(tmp_path, views):
    folder = write_pairs(tmp_path / "few", views[:4], lambda i: f"{i}_left.png",
                         lambda i: f"{i}_right.png")
    assert_refused(refused(tmp_path, folder, "--board", "9x6"), tmp_path, "at least 5")
    assert_refused(refused(tmp_path, folder, "--board", "9by6"), tmp_path, "--board '9by6'")
    assert_refused(refused(tmp_path, folder), tmp_path, "give the board")
    assert_refused(refused(tmp_path, folder, "--board", "9x6", "--sbs", "--top-bottom"),
                   tmp_path, "--sbs and --top-bottom")
    assert_refused(run(["calibrate", folder, "--board", "9x6", "-o", tmp_path / "s.txt"]),
                   tmp_path, ".yml, .yaml, .xml or .json")
    assert_refused(refused(tmp_path, tmp_path / "nowhere", "--board", "9x6"), tmp_path,
                   "no such file or folder")


def test_mismatched_inputs_are_refused(tmp_path, views):
    write_pairs(tmp_path, views, lambda i: f"a/{i}.png", lambda i: f"b/{i}.png")
    (tmp_path / "b" / "0.png").unlink()
    assert_refused(refused(tmp_path, tmp_path / "a", tmp_path / "b", "--board", "9x6"),
                   tmp_path, "holds 8 images and")
    sizes = write_pairs(tmp_path / "sizes", views, lambda i: f"{i}_left.png",
                        lambda i: f"{i}_right.png")
    cv2.imwrite(str(sizes / "3_right.png"), cv2.resize(views[3][1], (320, 240)))
    assert_refused(refused(tmp_path, sizes, "--board", "9x6"), tmp_path,
                   "every image of a calibration has one size")
    broken = write_pairs(tmp_path / "broken", views, lambda i: f"{i}_left.png",
                         lambda i: f"{i}_right.png")
    (broken / "2_left.png").write_bytes(b"not a png")
    result = refused(tmp_path, broken, "--board", "9x6")
    assert_refused(result, tmp_path, "2_left.png")


def test_opencv_sample_names_pair_only_numbered_views_with_a_partner(tmp_path):
    from stereo_cli.runs.calibration_inputs import sample_named_pairs

    for name in ("left01.jpg", "right01.jpg", "left02.jpg", "left.png", "right.png"):
        cv2.imwrite(str(tmp_path / name), np.zeros((4, 4), np.uint8))
    pairs = sample_named_pairs(tmp_path)
    assert [(p.left.name, p.right.name) for p in pairs] == [("left01.jpg", "right01.jpg")]
