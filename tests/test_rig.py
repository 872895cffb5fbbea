"""Raw stereo rigs read from the files each calibration tool writes: OpenCV's stereoCalibrate
results (FileStorage YAML / XML / JSON, OpenCV's samples' intrinsics.yml + extrinsics.yml),
ROS camera_info pairs and KITTI raw calib_cam_to_cam.txt."""
import shutil

import cv2
import numpy as np
import pytest

from stereo_cli.cameras import read_rig
from stereo_cli.cameras.calibration import CalibrationError
from stereo_cli.cameras.rectify import Rectifier, rectification_of

SIZE = (640, 480)


def calibrated_rig():
    """(K1, D1, K2, D2, R, T) as cv2.stereoCalibrate returns them for a chessboard seen by a
    known rig from several poses (its corners projected exactly)."""
    board = np.array([[x * 0.03, y * 0.03, 0] for y in range(6) for x in range(9)], np.float32)
    k_true = np.array([[520.0, 0, 318.0], [0, 522.0, 241.0], [0, 0, 1]])
    d_true = np.array([-0.2, 0.05, 0.001, -0.001, 0.0])
    r_true, t_true = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0], np.array([-0.12, 0.0, 0.0])
    rng = np.random.default_rng(0)
    objects, lefts, rights = [], [], []
    for _ in range(12):
        rvec = rng.uniform(-0.4, 0.4, 3)
        tvec = np.array([rng.uniform(-0.15, 0.0), rng.uniform(-0.1, 0.0), rng.uniform(0.5, 0.9)])
        left, _ = cv2.projectPoints(board, rvec, tvec, k_true, d_true)
        r_board = cv2.Rodrigues(rvec)[0]
        rvec_right = cv2.Rodrigues(r_true @ r_board)[0]
        tvec_right = r_true @ tvec + t_true
        right, _ = cv2.projectPoints(board, rvec_right, tvec_right, k_true, d_true)
        objects.append(board)
        lefts.append(left.astype(np.float32))
        rights.append(right.astype(np.float32))
    k1 = cv2.initCameraMatrix2D(objects, lefts, SIZE)
    _, k1, d1, k2, d2, r, t, *_ = cv2.stereoCalibrate(
        objects, lefts, rights, k1, None, k1.copy(), None, SIZE,
        flags=cv2.CALIB_USE_INTRINSIC_GUESS)
    return k1, d1, k2, d2, r, t


RIG = calibrated_rig()


def test_stereo_calibrate_recovers_the_rig_it_is_given():
    k1, _, _, _, _, t = RIG
    assert np.allclose(k1[0, 0], 520.0, rtol=1e-3) and np.allclose(t.ravel(), [-0.12, 0, 0],
                                                                    atol=1e-3)


def write_storage(path, values: dict, size=SIZE):
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if size:
        storage.write("image_width", size[0])
        storage.write("image_height", size[1])
    for name, value in values.items():
        storage.write(name, np.asarray(value, np.float64))
    storage.release()
    return path


@pytest.mark.parametrize("suffix", [".yml", ".xml", ".json"])
def test_opencv_stereo_calibrate_files_in_each_format(tmp_path, suffix):
    names = ("K1", "D1", "K2", "D2", "R", "T")
    path = write_storage(tmp_path / f"stereo{suffix}", dict(zip(names, RIG)))
    rig = read_rig(path)
    for read, written in zip((rig.left_intrinsics, rig.left_distortion, rig.right_intrinsics,
                              rig.right_distortion, rig.rotation, rig.translation), RIG):
        assert np.allclose(read, np.asarray(written).reshape(read.shape))
    assert rig.image_size == SIZE and rig.source == "OpenCV" and rig.rectification is None


def test_opencv_samples_intrinsics_and_extrinsics_are_one_rig(tmp_path, capfd):
    k1, d1, k2, d2, r, t = RIG
    write_storage(tmp_path / "intrinsics.yml", {"M1": k1, "D1": d1, "M2": k2, "D2": d2}, None)
    write_storage(tmp_path / "extrinsics.yml", {"R": r, "T": t}, size=None)
    for given in (tmp_path / "intrinsics.yml", tmp_path / "extrinsics.yml", tmp_path):
        rig = read_rig(given)
        assert np.allclose(rig.right_intrinsics, k2) and np.allclose(rig.rotation, r)
        assert rig.image_size is None  # stereo_calib.cpp writes none: the frames' is used
    # intrinsics in JSON beside extrinsics in YAML: found after three absent suffixes, which
    # are not opened (OpenCV says nothing on stderr)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    write_storage(mixed / "intrinsics.json", {"M1": k1, "D1": d1, "M2": k2, "D2": d2}, None)
    shutil.copy(tmp_path / "extrinsics.yml", mixed / "extrinsics.yml")
    capfd.readouterr()
    assert np.allclose(read_rig(mixed / "extrinsics.yml").left_intrinsics, k1)
    assert capfd.readouterr().err == ""
    (tmp_path / "extrinsics.yml").unlink()
    with pytest.raises(CalibrationError, match="no R T here, nor in extrinsics.yml"):
        read_rig(tmp_path / "intrinsics.yml")


ROS_CAMERA = """image_width: 640
image_height: 480
camera_name: narrow_stereo/{view}
camera_matrix:
  rows: 3
  cols: 3
  data: [{k}]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [{d}]
rectification_matrix:
  rows: 3
  cols: 3
  data: [{r}]
projection_matrix:
  rows: 3
  cols: 4
  data: [{p}]
"""


def write_ros_pair(folder, rectification):
    """left.yaml and right.yaml as ROS's camera_calibration saves them."""
    folder.mkdir(exist_ok=True)
    k1, d1, k2, d2, _, _ = RIG
    for view, k, d, r, p in (("left", k1, d1, rectification.left_rotation,
                              rectification.left_projection),
                             ("right", k2, d2, rectification.right_rotation,
                              rectification.right_projection)):
        text = ROS_CAMERA.format(view=view, **{name: ", ".join(f"{v:.12g}" for v in
                                                               np.ravel(value))
                                               for name, value in zip("kdrp", (k, d, r, p))})
        (folder / f"{view}.yaml").write_text(text)
    return folder


def opencv_rig():
    from stereo_cli.cameras.rig import RawRig
    k1, d1, k2, d2, r, t = RIG
    return RawRig(k1, d1.ravel(), k2, d2.ravel(), r, t.ravel(), image_size=SIZE)


def test_ros_camera_info_pair_by_folder_or_either_file(tmp_path):
    given = rectification_of(opencv_rig(), SIZE)
    folder = write_ros_pair(tmp_path / "ros", given)
    for path in (folder, folder / "left.yaml", folder / "right.yaml"):
        rig = read_rig(path)
        assert rig.source == "ROS camera_info" and rig.image_size == SIZE
        assert np.allclose(rig.left_intrinsics, RIG[0], rtol=1e-9)
        assert np.allclose(rig.rectification.right_projection, given.right_projection,
                           rtol=1e-9)
    # the same rectification as the OpenCV rig's, so the same calibration once rectified
    ros = Rectifier(read_rig(folder)).calibration(*SIZE)
    opencv = Rectifier(opencv_rig()).calibration(*SIZE)
    for field in ("focal_px", "baseline_m", "cx_px", "cy_px", "doffs_px"):
        assert getattr(ros, field) == pytest.approx(getattr(opencv, field), rel=1e-9, abs=1e-9)
    assert ros.source == "ROS camera_info, rectified" and ros.image_size == SIZE


def test_a_ros_file_without_its_partner_or_a_field(tmp_path):
    folder = write_ros_pair(tmp_path / "ros", rectification_of(opencv_rig(), SIZE))
    text = (folder / "right.yaml").read_text()
    (folder / "right.yaml").unlink()
    with pytest.raises(CalibrationError, match="left.yaml and right.yaml go together, "
                                               "right.yaml is missing"):
        read_rig(folder / "left.yaml")
    (folder / "right.yaml").write_text(text.replace("projection_matrix", "projection"))
    with pytest.raises(CalibrationError, match="right.yaml lacks projection_matrix"):
        read_rig(folder)
    (folder / "camera.yaml").write_text(text)
    with pytest.raises(CalibrationError, match="describes one camera"):
        read_rig(folder / "camera.yaml")


# KITTI raw 2011_09_26 calib_cam_to_cam.txt, cameras 02 and 03 (the colour pair).
KITTI_RAW = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_02: 1.392000e+03 5.120000e+02
K_02: 9.597910e+02 0.000000e+00 6.960217e+02 0.000000e+00 9.569251e+02 2.241806e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_02: -3.691481e-01 1.968681e-01 1.353473e-03 5.677587e-04 -6.770705e-02
R_02: 9.999758e-01 -5.267463e-03 -4.552439e-03 5.251945e-03 9.999804e-01 -3.413835e-03 4.570332e-03 3.389843e-03 9.999838e-01
T_02: 5.956621e-02 2.900141e-04 2.577209e-03
S_rect_02: 1.242000e+03 3.750000e+02
R_rect_02: 9.998817e-01 1.511453e-02 -2.841595e-03 -1.511724e-02 9.998853e-01 -9.338510e-04 2.827154e-03 9.766976e-04 9.999955e-01
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_03: 1.392000e+03 5.120000e+02
K_03: 9.037596e+02 0.000000e+00 6.957519e+02 0.000000e+00 9.019653e+02 2.242509e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_03: -3.639558e-01 1.788651e-01 6.029694e-04 -3.922424e-04 -5.382460e-02
R_03: 9.995599e-01 1.699522e-02 -2.431313e-02 -1.704422e-02 9.998531e-01 -1.809756e-03 2.427880e-02 2.223358e-03 9.997028e-01
T_03: -4.731050e-01 5.551470e-03 -5.250882e-03
S_rect_03: 1.242000e+03 3.750000e+02
R_rect_03: 9.998321e-01 -7.193136e-03 1.685599e-02 7.232804e-03 9.999712e-01 -2.293585e-03 -1.683901e-02 2.415116e-03 9.998553e-01
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""


def test_kitti_raw_cam_to_cam_rectifies_1392x512_frames_to_1242x375(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(KITTI_RAW)
    for given in (path, tmp_path):
        rig = read_rig(given)
        assert rig.source == "KITTI raw" and rig.image_size == (1392, 512)
        assert rig.left_intrinsics[0, 0] == 959.791 and rig.right_distortion[0] == -0.3639558
    rectifier = Rectifier(rig)
    left, right = rectifier.rectify(np.full((512, 1392, 3), 100, np.float32),
                                    np.full((512, 1392, 3), 100, np.float32))
    assert left.shape == right.shape == (375, 1242, 3)
    calibration = rectifier.calibration_of_rectified(1242, 375)
    assert calibration.focal_px == 721.5377 and calibration.image_size == (1242, 375)
    assert calibration.baseline_m == pytest.approx((44.85728 + 339.5242) / 721.5377)
    with pytest.raises(CalibrationError, match="is for 1392x512 frames, these are 1242x375"):
        rectifier.maps(1242, 375)


def test_a_rectified_calibration_is_no_raw_rig(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text("P2: " + " ".join(["1"] * 12) + "\nP3: " + " ".join(["1"] * 12) + "\n")
    with pytest.raises(CalibrationError, match="not a raw stereo calibration .* a rectified "
                                               "pair's calibration goes to --calib"):
        read_rig(path)
    with pytest.raises(CalibrationError, match="no such calibration file"):
        read_rig(tmp_path / "missing.yml")
    (tmp_path / "other.txt").write_text("hello")
    with pytest.raises(CalibrationError, match="no left.yaml"):
        read_rig(tmp_path)


def test_kitti_raw_without_one_of_its_matrices_is_not_read_as_kitti():
    from stereo_cli.cameras.rig import read_kitti_raw

    assert read_kitti_raw(KITTI_RAW) is not None
    partial = "\n".join(line for line in KITTI_RAW.splitlines()
                        if not line.startswith("S_rect_03"))
    assert read_kitti_raw(partial) is None


def test_a_folder_s_only_calibration_file_is_found_beside_images(tmp_path):
    (tmp_path / "calib.txt").write_text(KITTI_RAW)
    cv2.imwrite(str(tmp_path / "frame.png"), np.zeros((4, 4), np.uint8))
    (tmp_path / "notes.yml").mkdir()  # a folder with a calibration's suffix is not a file
    assert read_rig(tmp_path).source == "KITTI raw"


def rectification_with(left_offset: tuple, right_offset: tuple):
    from stereo_cli.cameras.rig import Rectification

    def projection(offset):
        p = np.array([[500.0, 0, 320, 0], [0, 500.0, 240, 0], [0, 0, 1, 0]])
        p[0, 3], p[1, 3] = offset
        return p
    return Rectification(np.eye(3), np.eye(3), projection(left_offset),
                         projection(right_offset), (640, 480))


def test_the_rectified_calibration_of_a_tiny_baseline_and_a_vertical_rig():
    from stereo_cli.cameras.rectify import rectified_calibration

    # 1 mm at f = 500 px: P_right[0, 3] = -f B = -0.5 px m
    tiny = rectified_calibration(rectification_with((0, 0), (-0.5, 0)), "tiny")
    assert tiny.baseline_m == pytest.approx(0.001)
    for left, right in (((0, 0), (-0.5, -60.0)), ((0, 60.0), (-0.5, 0))):  # either camera's
        with pytest.raises(CalibrationError, match="one above the other"):  # offset
            rectified_calibration(rectification_with(left, right), "vertical")


def test_filestorage_nodes_read_as_their_numbers(tmp_path):
    """stereo_cli.cameras.file_storage by hand: a number, nested sequences, an opencv-matrix,
    ROS {rows, cols, data} maps (a one-number data field too), and what is none of them."""
    from stereo_cli.cameras.file_storage import node_numbers, opened_storage, storage_matrix

    path = tmp_path / "nodes.yml"
    path.write_text("%YAML:1.0\n---\n"
                    "number: 2.5\n"
                    "nested: [[1, 2], [3]]\n"
                    "matrix: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n"
                    "   data: [ 4., 5. ]\n"
                    "ros: {rows: 1, cols: 2, data: [6, 7]}\n"
                    "ros_one: {rows: 1, cols: 1, data: 8}\n"
                    "words: text\n"
                    "mixed: [1, text]\n")
    with opened_storage(path) as storage:
        read = {name: node_numbers(storage.getNode(name)) for name in
                ("number", "nested", "matrix", "ros", "ros_one", "words", "mixed", "absent")}
        assert storage_matrix(storage, "nested", (3,)).tolist() == [1, 2, 3]
        assert storage_matrix(storage, "nested", (2, 2)) is None  # three numbers, not four
    assert read == {"number": [2.5], "nested": [1, 2, 3], "matrix": [4, 5], "ros": [6, 7],
                    "ros_one": [8], "words": None, "mixed": None, "absent": None}


@pytest.mark.parametrize("text, size", [
    ("imageSize: [640, 480]\n", (640, 480)),
    ("image_size: [320, 240]\n", (320, 240)),
    ("imageSize: [640, 480, 3]\n", None),  # not a size
    ("image_width: 1242\nimage_height: 375\n", (1242, 375)),
    ("image_width: 1242\n", None),
    ("", None)])
def test_a_files_image_size_by_hand(tmp_path, text, size):
    from stereo_cli.cameras.file_storage import opened_storage, storage_image_size

    path = tmp_path / "size.yml"
    path.write_text("%YAML:1.0\n---\nother: 1\n" + text)
    with opened_storage(path) as storage:
        assert storage_image_size(storage) == size
