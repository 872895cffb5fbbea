"""stereo_cli.cameras.boards, rig_calibration and rig_files: boards found, a rig solved from
rendered views of a known rig, outliers dropped, and the files --rectify reads."""
import cv2
import numpy as np
import pytest

from stereo_cli.cameras import calibrate
from stereo_cli.cameras.boards import (Board, BoardFinder, FoundBoard, canonical_order,
                                       common_corners, parse_size)
from stereo_cli.cameras.rectify import Rectifier
from stereo_cli.cameras.rig import read_rig
from stereo_cli.cameras.rig_calibration import (BoardView, CalibrationReport, calibrate_views,
                                                outliers)
from stereo_cli.cameras.rig_files import preview_image, ros_texts, storage_text
from stereo_cli.errors import InputError
from tests.board_scenes import SQUARE_M, charuco_texture, stereo_views, true_rig

BOARD = Board(9, 6, SQUARE_M)


@pytest.fixture(scope="session")
def views():
    """12 rendered (left, right) grey views of a 9x6 chessboard by true_rig()."""
    return stereo_views(12)


@pytest.fixture(scope="session")
def calibrated(views):
    return calibrate([(f"v{i:02d}", left, right) for i, (left, right) in enumerate(views)],
                     BOARD)


def test_board_sizes_parse_and_bad_ones_get_one_line():
    assert parse_size("9x6") == (9, 6) and parse_size("11X8") == (11, 8)
    for bad in ("9", "9x", "ax6", "9x6x2", "1x6", ""):
        with pytest.raises(InputError, match="--board"):
            parse_size(bad)


def test_board_points_count_row_by_row_in_the_squares_unit():
    points = Board(3, 2, square=2.0).points
    assert points.tolist() == [[0, 0, 0], [2, 0, 0], [4, 0, 0], [0, 2, 0], [2, 2, 0],
                               [4, 2, 0]]
    # a ChArUco board of 4 x 3 squares has 3 x 2 inner corners
    charuco = Board(4, 3, square=1.0, dictionary="DICT_4X4_50", marker=0.7).points
    assert charuco.shape == (6, 3) and charuco[2].tolist() == [2, 0, 0]


def test_charuco_boards_are_checked():
    with pytest.raises(InputError, match="marker"):
        Board(5, 4, 0.04, dictionary="DICT_4X4_50", marker=0.05).check()
    with pytest.raises(InputError, match="--dictionary"):
        Board(5, 4, 0.04, dictionary="DICT_9X9_1", marker=0.03).check()
    with pytest.raises(InputError, match="--square"):
        Board(9, 6, square=0.0).check()


def test_canonical_order_undoes_the_boards_half_turn():
    grid = np.array([[10, 10], [20, 10], [10, 20], [20, 20]], np.float32)  # 2 x 2, row-major
    assert canonical_order(grid[::-1].copy()).tolist() == grid.tolist()
    assert canonical_order(grid).tolist() == grid.tolist()
    level = np.array([[30, 5], [10, 5]], np.float32)  # first and last on one row: left first
    assert canonical_order(level).tolist() == [[10, 5], [30, 5]]


def test_common_corners_match_ids_across_the_views():
    left = FoundBoard(np.array([[0, 0], [1, 1], [2, 2]], np.float32), np.array([4, 1, 7]))
    right = FoundBoard(np.array([[5, 5], [6, 6]], np.float32), np.array([7, 4]))
    ids, left_px, right_px = common_corners(left, right)
    assert ids.tolist() == [4, 7]
    assert left_px.tolist() == [[0, 0], [2, 2]] and right_px.tolist() == [[6, 6], [5, 5]]


def test_outliers_are_far_above_the_median_and_above_the_floor():
    errors = np.array([[0.1, 0.12], [0.11, 0.1], [0.1, 0.1], [0.12, 0.1], [0.1, 2.0]])
    assert outliers(errors).tolist() == [False, False, False, False, True]
    # 3.5x the median, but under the 0.5 px floor: kept
    assert not outliers(np.array([[0.1, 0.1], [0.1, 0.1], [0.35, 0.1]])).any()


def test_the_chessboard_is_found_within_a_tenth_of_a_pixel(views):
    from tests.board_scenes import board_poses

    rig = true_rig()
    rotation, translation = board_poses(1)[0]
    truth = cv2.projectPoints(BOARD.points.astype(np.float64), cv2.Rodrigues(rotation)[0],
                              translation, rig.left_intrinsics,
                              rig.left_distortion)[0].reshape(-1, 2)
    found = BoardFinder(BOARD).find(views[0][0])
    assert np.linalg.norm(found.corners_px - truth, axis=1).mean() < 0.1
    assert BoardFinder(BOARD).find(np.full((480, 640), 200, np.uint8)) is None


def test_a_rendered_rig_comes_back(calibrated):
    rig, report = calibrated
    truth = true_rig()
    for found, true in ((rig.left_intrinsics, truth.left_intrinsics),
                        (rig.right_intrinsics, truth.right_intrinsics)):
        assert abs(found[0, 0] / true[0, 0] - 1) < 0.005
        assert abs(found[1, 1] / true[1, 1] - 1) < 0.005
        assert np.abs(found[:2, 2] - true[:2, 2]).max() < 2.0
    baseline = np.linalg.norm(rig.translation)
    assert abs(baseline / np.linalg.norm(truth.translation) - 1) < 0.01
    assert report.rms_px < 0.3 and report.vertical_disparity_px < 0.3
    assert len(report.views_used) == 12 and not report.views_dropped
    assert report.view_errors_px.shape == (12, 2)
    assert report.image_size == (640, 480)


def test_calibrated_then_rectified_the_corners_share_their_rows(views, calibrated):
    rig, _ = calibrated
    rectifier = Rectifier(rig)
    finder = BoardFinder(BOARD)
    differences = []
    for left, right in views[:4]:
        rgb = [np.repeat(v[:, :, None].astype(np.float32), 3, axis=2) for v in (left, right)]
        rectified = [np.rint(v[:, :, 0]).astype(np.uint8) for v in rectifier.rectify(*rgb)]
        found = [finder.find(v) for v in rectified]
        differences.append(found[0].corners_px[:, 1] - found[1].corners_px[:, 1])
    assert np.abs(np.concatenate(differences)).mean() < 0.3


def test_a_view_of_mismatched_frames_is_dropped_and_named(views):
    mixed = [(f"v{i:02d}", left, right) for i, (left, right) in enumerate(views)]
    mixed[3] = ("v03", views[3][0], views[7][1])  # the right camera's frame of another pose
    rig, report = calibrate(mixed, BOARD)
    assert report.views_dropped == ["v03"] and "v03" not in report.views_used
    assert abs(np.linalg.norm(rig.translation) / np.linalg.norm(true_rig().translation) - 1) \
        < 0.01


def misdetected_views(views, count: int) -> list[BoardView]:
    """The first `count` views, the third with two rows of its right corners swapped (as a
    detector that mis-orders them would)."""
    finder = BoardFinder(BOARD)
    board_views = []
    for i, (left, right) in enumerate(views[:count]):
        found_left, found_right = finder.find(left), finder.find(right)
        right_px = found_right.corners_px
        if i == 2:
            right_px = right_px.reshape(6, 9, 2)[[1, 0, 2, 3, 4, 5]].reshape(-1, 2)
        board_views.append(BoardView(f"v{i}", BOARD.points, found_left.corners_px, right_px))
    return board_views


def test_a_misdetected_board_is_dropped(views):
    report = CalibrationReport(image_size=(640, 480))
    calibrate_views(misdetected_views(views, 8), (640, 480), report)
    assert report.views_dropped == ["v2"] and report.rms_px < 0.3


def test_a_misdetected_board_is_never_used_even_when_it_leaves_too_few_views(views):
    """Five views, one misdetected: each camera's own round finds it, and the four left are
    too few; the calibration is refused rather than solved with the bad view."""
    report = CalibrationReport(image_size=(640, 480))
    with pytest.raises(InputError, match=r"^v2: the board's corners there fit far worse .* "
                                         r"4 view\(s\) are left, and a calibration needs at "
                                         r"least 5$"):
        calibrate_views(misdetected_views(views, 5), (640, 480), report)


def test_too_few_views_and_mixed_sizes_are_refused(views):
    with pytest.raises(InputError, match="at least 5"):
        calibrate([(f"v{i}", left, right) for i, (left, right) in enumerate(views[:4])], BOARD)
    blank = np.full((480, 640), 200, np.uint8)
    one_sided = [(f"v{i}", left, right if i > 1 else blank)
                 for i, (left, right) in enumerate(views[:6])]
    with pytest.raises(InputError, match=r"4 view\(s\) \(2 more had it in one image only\)"):
        calibrate(one_sided, BOARD)
    resized = [(f"v{i}", left, right) for i, (left, right) in enumerate(views[:6])]
    resized[2] = ("v2", cv2.resize(views[2][0], (320, 240)), cv2.resize(views[2][1], (320, 240)))
    with pytest.raises(InputError, match="v2: an image of 320x240, the first was 640x480"):
        calibrate(resized, BOARD)


def test_a_board_in_one_image_only_is_skipped_and_counted(views):
    blank = np.full((480, 640), 200, np.uint8)
    given = [(f"v{i}", left, right) for i, (left, right) in enumerate(views)]
    given[5] = ("v5", views[5][0], blank)
    given[6] = ("v6", blank, blank)
    _, report = calibrate(given, BOARD)
    assert report.views_one_side == ["v5"] and report.views_without_board == ["v6"]
    assert report.views_found == 10 and len(report.views_used) == 10
    assert "board in one image only (skipped): v5" in report.lines(calibrate(given, BOARD)[0])


def test_charuco_boards_calibrate_too():
    texture = charuco_texture((10, 7), cv2.aruco.DICT_4X4_50, 0.7 * SQUARE_M)
    views = stereo_views(10, texture=texture, seed=3)
    board = Board(10, 7, SQUARE_M, dictionary="DICT_4X4_50", marker=0.7 * SQUARE_M)
    rig, report = calibrate([(f"v{i}", l, r) for i, (l, r) in enumerate(views)], board)
    truth = true_rig()
    assert abs(rig.left_intrinsics[0, 0] / truth.left_intrinsics[0, 0] - 1) < 0.005
    assert abs(np.linalg.norm(rig.translation) / np.linalg.norm(truth.translation) - 1) < 0.01
    assert report.rms_px < 0.3


@pytest.mark.parametrize("suffix", [".yml", ".xml", ".json"])
def test_the_written_file_is_the_rig_rectify_reads(calibrated, tmp_path, suffix):
    rig, report = calibrated
    path = tmp_path / f"stereo{suffix}"
    path.write_text(storage_text(rig, report, suffix))
    back = read_rig(path)
    for name in ("left_intrinsics", "left_distortion", "right_intrinsics", "right_distortion",
                 "rotation", "translation"):
        np.testing.assert_allclose(getattr(back, name), getattr(rig, name), rtol=1e-12)
    assert back.image_size == (640, 480)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert storage.getNode("rms").real() == pytest.approx(report.rms_px)
    assert storage.getNode("per_view_errors").mat().shape == (12, 2)
    assert storage.getNode("E").mat().shape == (3, 3) and storage.getNode("F").mat().shape == (3, 3)


def test_ros_files_rectify_as_the_opencv_file_does(calibrated, tmp_path):
    rig, report = calibrated
    for name, text in ros_texts(rig, report.image_size).items():
        (tmp_path / name).write_text(text)
    ros = Rectifier(read_rig(tmp_path))
    opencv = Rectifier(rig)
    image = np.random.default_rng(0).uniform(0, 255, (480, 640, 3)).astype(np.float32)
    for a, b in zip(ros.rectify(image, image), opencv.rectify(image, image)):
        assert np.abs(a - b).mean() < 0.05
    assert ros.calibration(640, 480).baseline_m == pytest.approx(
        opencv.calibration(640, 480).baseline_m, rel=1e-6)


def test_the_preview_draws_rows_over_the_rectified_pair(views, calibrated):
    rig, _ = calibrated
    frame = preview_image(rig, views[0][0], views[0][1], every_px=32)
    assert frame.shape == (480, 1280, 3) and frame.dtype == np.uint8
    assert (frame[::32] == (0, 255, 0)).all() and not (frame[1::32] == (0, 255, 0)).all()
    # black and white views stay black and white between the lines, grey as grey
    for level in (0, 255):
        flat = np.full((480, 640), level, np.uint8)
        frame = preview_image(rig, flat, flat, every_px=32)
        assert (np.delete(frame, np.s_[::32], axis=0) == level).all()


def test_views_opencv_cannot_solve_are_one_clear_error():
    points = np.array([[i * 0.03, 0, 0] for i in range(9)], np.float32)  # a line, not a board
    corners = np.array([[100 + 30 * i, 200] for i in range(9)], np.float32)
    views = [BoardView(f"v{k}", points, corners + k, corners + k - 20) for k in range(6)]
    with pytest.raises(InputError, match="could not solve the calibration"):
        calibrate_views(views, (640, 480), CalibrationReport(image_size=(640, 480)))


def test_no_views_at_all_is_one_clear_error():
    with pytest.raises(InputError, match="no images to calibrate from"):
        calibrate(iter([]), Board(9, 6, 0.025))


def test_an_rgba_image_is_calibrated_from_its_colours():
    from stereo_cli.cameras.rig_calibration import to_grey

    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., 0], rgba[..., 3] = 200, 255  # red, opaque
    grey = to_grey(rgba)
    assert grey.shape == (4, 5) and grey.dtype == np.uint8
    assert grey[0, 0] == cv2.cvtColor(rgba[..., :3], cv2.COLOR_RGB2GRAY)[0, 0]


def test_canonical_order_by_hand():
    row = np.array([[10.0, 20.0], [30.0, 20.5], [50.0, 20.5]], np.float32)
    # the last corner is half a pixel below the first: already in order
    assert np.array_equal(canonical_order(row), row)
    assert np.array_equal(canonical_order(row[::-1].copy()), row)  # the last above: reversed
    level = np.array([[50.0, 20.0], [10.0, 20.0]], np.float32)  # level: left first
    assert np.array_equal(canonical_order(level), level[::-1])


def test_a_ros_camera_names_its_distortion_model_by_its_coefficients():
    from stereo_cli.cameras.rig_files import ros_camera_info_text

    def model(count):
        text = ros_camera_info_text("left", np.eye(3), np.zeros(count), np.eye(3),
                                    np.zeros((3, 4)), (640, 480))
        return next(line for line in text.splitlines() if line.startswith("distortion_model"))
    assert model(5) == "distortion_model: plumb_bob"
    assert model(8) == "distortion_model: rational_polynomial"
