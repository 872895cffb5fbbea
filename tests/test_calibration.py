"""Calibration readers, depth and point clouds, checked against hand computations and OpenCV."""
import json
import os
import re
import stat

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from plyfile import PlyData

from stereo_cli import disparity_to_depth, point_cloud, read_calibration
from stereo_cli.cameras.calibration import (Calibration, CalibrationError, explicit_calibration,
                                            ply_bytes)
from stereo_cli.cli import main
from stereo_cli.io.files import read_pfm
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT

# KITTI 2015 calib_cam_to_cam.txt / benchmark calib values (P2, P3 of the colour pair).
P2 = "7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 " \
     "1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03"
P3 = "7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 " \
     "1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03"
KITTI_BASELINE_M = (44.85728 + 339.5242) / 721.5377


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_depth_by_hand():
    calib = Calibration(focal_px=500.0, baseline_m=0.1, cx_px=0, cy_px=0, doffs_px=2.0)
    depth = disparity_to_depth(np.array([[8.0, 0.0, -2.0, np.nan]]), calib)
    # Z = 500 * 0.1 / (d + 2): 50 / 10 = 5 m, 50 / 2 = 25 m, d + doffs = 0 and NaN: invalid
    assert np.allclose(depth[0, :2], [5.0, 25.0]) and np.isnan(depth[0, 2:]).all()


def test_points_equal_opencv_reprojection_with_the_implied_q():
    calib = Calibration(focal_px=400.0, baseline_m=0.12, cx_px=30.5, cy_px=20.0, doffs_px=1.5)
    rng = np.random.default_rng(0)
    disparity = rng.uniform(1, 40, (40, 60)).astype(np.float32)
    disparity[3, 4] = 0.0  # never a point
    left = rng.integers(0, 256, (40, 60, 3)).astype(np.uint8)
    points, colours = point_cloud(disparity, left, calib)
    expected = cv2.reprojectImageTo3D(disparity, calib.q_matrix())
    keep = disparity > 0
    assert len(points) == keep.sum() == 40 * 60 - 1
    assert np.allclose(points, expected[keep], rtol=1e-5, atol=1e-6)
    assert np.array_equal(colours, left[keep])
    near, _ = point_cloud(disparity, left, calib, max_depth_m=3.0)
    assert len(near) == (disparity_to_depth(disparity, calib)[keep] <= 3.0).sum() < len(points)


def test_a_plane_of_disparity_comes_back_as_the_plane_it_images():
    # d = a u + b v + c is the image of the plane a f X + b f Y + (a cx + b cy + c) Z = f B.
    f, b, cx, cy = 450.0, 0.075, 320.0, 240.0
    a, bv, c = 0.02, 0.05, 10.0
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    disparity = a * u + bv * v + c
    points, _ = point_cloud(disparity, np.zeros((480, 640, 3)), Calibration(f, b, cx, cy))
    x, y, z = points.astype(np.float64).T
    assert np.allclose(a * f * x + bv * f * y + (a * cx + bv * cy + c) * z, f * b, rtol=1e-5)


def test_kitti_benchmark_and_raw_files(tmp_path):
    benchmark = tmp_path / "000000.txt"
    benchmark.write_text("\n".join(f"P{i}: {P2 if i % 2 == 0 else P3}" for i in range(4)) +
                         "\nR0_rect: 1 0 0 0 1 0 0 0 1\n")
    calib = read_calibration(benchmark)
    assert np.isclose(calib.focal_px, 721.5377) and np.isclose(calib.baseline_m, KITTI_BASELINE_M)
    assert (calib.cx_px, calib.cy_px, calib.doffs_px) == (609.5593, 172.854, 0.0)
    assert calib.image_size is None
    raw = tmp_path / "calib_cam_to_cam.txt"
    raw.write_text("calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
                   f"S_rect_02: 1.242000e+03 3.750000e+02\nP_rect_02: {P2}\n"
                   f"S_rect_03: 1.242000e+03 3.750000e+02\nP_rect_03: {P3}\n")
    calib = read_calibration(raw)
    assert np.isclose(calib.baseline_m, KITTI_BASELINE_M) and calib.image_size == (1242, 375)


def test_middlebury_calib_txt(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text("cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]\n"
                    "cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]\n"
                    "doffs=131.111\nbaseline=193.001\nwidth=2964\nheight=1988\nndisp=280\n")
    calib = read_calibration(path)
    assert (calib.focal_px, calib.doffs_px, calib.image_size) == (3997.684, 131.111, (2964, 1988))
    assert np.isclose(calib.baseline_m, 0.193001) and calib.source == "Middlebury"
    depth = disparity_to_depth(np.array([[100.0]]), calib)  # Middlebury: Z = B f / (d + doffs)
    assert np.isclose(depth[0, 0], 0.193001 * 3997.684 / 231.111)


@pytest.mark.parametrize("suffix", [".yml", ".xml", ".json"])
def test_opencv_filestorage_from_stereo_rectify(tmp_path, suffix):
    k = np.array([[700.0, 0, 320], [0, 700.0, 240], [0, 0, 1]])
    rotation, translation = np.eye(3), np.array([[-0.12], [0.0], [0.0]])  # right camera 12 cm right
    _, _, p1, p2, q, _, _ = cv2.stereoRectify(k, np.zeros(5), k, np.zeros(5), (640, 480),
                                              rotation, translation, alpha=0)
    with_q, with_p = tmp_path / f"q{suffix}", tmp_path / f"p{suffix}"
    storage = cv2.FileStorage(str(with_q), cv2.FILE_STORAGE_WRITE)
    storage.write("Q", q)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.release()
    storage = cv2.FileStorage(str(with_p), cv2.FILE_STORAGE_WRITE)
    storage.write("P1", p1)
    storage.write("P2", p2)
    storage.release()
    from_q, from_p = read_calibration(with_q), read_calibration(with_p)
    for calib in (from_q, from_p):
        assert np.isclose(calib.baseline_m, 0.12) and np.isclose(calib.focal_px, p1[0, 0])
        assert np.isclose(calib.doffs_px, p2[0, 2] - p1[0, 2], atol=1e-9)
    assert from_q.image_size == (640, 480)
    assert np.allclose(from_q.q_matrix(), q)  # the Q we rebuild is OpenCV's own


def test_oakd_json_beside_the_sample_pair():
    calib = read_calibration(REPO / "examples" / "desk_calibration.json")
    assert (calib.focal_px, calib.baseline_m, calib.image_size) == \
        (451.0344543457031, 0.075, (640, 480))
    assert calib.doffs_px == 0.0 and calib.source == "OAK-D JSON"


def test_ply_read_back_by_plyfile(tmp_path):
    points = np.array([[0.5, -1.0, 2.0], [1.0, 2.0, 3.5]], np.float32)
    colours = np.array([[255, 0, 10], [1, 2, 3]], np.uint8)
    (tmp_path / "c.ply").write_bytes(ply_bytes(points, colours))
    ply = PlyData.read(str(tmp_path / "c.ply"))
    vertex = ply["vertex"]
    assert ply.text is False and ply.byte_order == "<" and vertex.count == 2
    assert [p.name for p in vertex.properties] == ["x", "y", "z", "red", "green", "blue"]
    assert np.allclose(np.stack([vertex["x"], vertex["y"], vertex["z"]], 1), points)
    assert np.array_equal(np.stack([vertex["red"], vertex["green"], vertex["blue"]], 1), colours)


def middlebury_calib(folder, width, height, doffs=3.0):
    path = folder / "calib.txt"
    path.write_text(f"cam0=[500 0 {width / 2}; 0 500 {height / 2}; 0 0 1]\n"
                    f"cam1=[500 0 {width / 2 + doffs}; 0 500 {height / 2}; 0 0 1]\n"
                    f"doffs={doffs}\nbaseline=100\nwidth={width}\nheight={height}\n")
    return path


def test_command_writes_depth_and_points_that_agree_with_the_disparity(tmp_path):
    calib = middlebury_calib(tmp_path, 640, 480)
    out = tmp_path / "d.pfm"
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out, "--calib", calib, "--depth",
                  tmp_path / "z.png", "--points", tmp_path / "c.ply", "--max-depth", "2"])
    assert result.exit_code == 0, result.output
    written = [out, tmp_path / "d_color.png", tmp_path / "z.png", tmp_path / "c.ply"]
    assert result.output.endswith(f"-> {', '.join(map(str, written))}\n")
    run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out, "--calib", calib, "--depth", tmp_path / "z.npy",
         "--depth", tmp_path / "z.pfm", "--no-color"])
    disparity = read_pfm(out)
    expected = 500 * 0.1 / (disparity + 3.0)
    codes = cv2.imread(str(tmp_path / "z.png"), cv2.IMREAD_UNCHANGED)
    assert codes.dtype == np.uint16
    valid = codes > 0
    assert valid.mean() > 0.99
    assert np.allclose(codes[valid] / 256.0, expected[valid], rtol=0.005)
    assert np.allclose(read_pfm(tmp_path / "z.pfm"), expected, rtol=1e-5)
    vertex = PlyData.read(str(tmp_path / "c.ply"))["vertex"]
    # 2 m leaves the far half of the desk out (depth 50 / (d + 3) m)
    assert 0 < vertex.count <= (expected <= 2).sum() < expected.size / 2
    assert vertex["z"].max() <= 2


def test_batch_matches_kitti_calibrations_by_frame(tmp_path):
    for side in ("image_2", "image_3"):
        (tmp_path / "in" / side).mkdir(parents=True)
    image = cv2.imread(str(SAMPLE_LEFT))[:128, :256]
    cv2.imwrite(str(tmp_path / "in" / "image_2" / "000007_10.png"), image)
    cv2.imwrite(str(tmp_path / "in" / "image_3" / "000007_10.png"), np.roll(image, -4, 1))
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "000007.txt").write_text(f"P2: {P2}\nP3: {P3}\n")
    result = run(["batch", tmp_path / "in", "-o", tmp_path / "out", "--calib",
                  tmp_path / "calib", "--depth", "--points", "-q"])
    assert result.exit_code == 0, result.output
    disparity = cv2.imread(str(tmp_path / "out" / "000007_10.png"), cv2.IMREAD_UNCHANGED) / 256
    depth = cv2.imread(str(tmp_path / "out" / "000007_10_depth.png"), cv2.IMREAD_UNCHANGED) / 256
    valid = (depth > 0) & (disparity > 1)
    assert valid.mean() > 0.5
    expected = 721.5377 * KITTI_BASELINE_M / disparity[valid]
    assert np.allclose(depth[valid], expected, rtol=0.01)  # disparity PNG floors to 1/256 px
    assert (tmp_path / "out" / "000007_10.ply").stat().st_size > 200


@pytest.mark.parametrize("content, message", [
    ("hello\n", "not a calibration"),
    ("P2: 0 0 0 0 0 0 0 0 0 0 1 0\nP3: 0 0 0 0 0 0 0 0 0 0 1 0\n", "focal length"),
    (json.dumps({"fx": 400, "cx0": 1, "cx1": 1, "cy": 1, "baseline_meters": -0.1}), "baseline"),
    (json.dumps({"fx": 400, "cx0": 1, "cx1": 1, "cy": 1, "baseline_meters": 0.1, "width": 64,
                 "height": 48}), "is for 64x48 images, the pair is 640x480"),
])
def test_bad_calibrations_get_one_line_and_no_output(tmp_path, content, message):
    calib = tmp_path / "calib.txt"
    calib.write_text(content)
    out = tmp_path / "out"
    out.mkdir()
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out / "d.png", "--calib", calib,
                  "--depth", out / "z.png"])
    assert result.exit_code == 1
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert "Traceback" not in result.output and list(out.iterdir()) == []


def test_depth_needs_a_calibration_and_focal_needs_a_baseline(tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--depth", tmp_path / "z.png"])
    assert result.exit_code == 1 and "need --calib" in result.output
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--focal", "400",
                  "--depth", tmp_path / "z.png"])
    assert result.exit_code == 1 and "--focal and --baseline go together" in result.output
    assert list(tmp_path.iterdir()) == []
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--focal", "400",
                  "--baseline", "0.1", "--depth", tmp_path / "z.npy", "--method", "iresnet"])
    assert result.exit_code == 0
    depth = np.load(tmp_path / "z.npy")
    disparity = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED) / 256.0
    # f B = 40 px m; the PNG floors the disparity to 1/256 px
    assert np.allclose(depth, 40.0 / disparity, rtol=0.005)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_outputs_get_the_users_umask(tmp_path, umask, mode):
    previous = os.umask(umask)
    try:
        result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--calib",
                      REPO / "examples" / "desk_calibration.json", "--points", tmp_path / "c.ply"])
    finally:
        os.umask(previous)
    assert result.exit_code == 0, result.output
    for name in ("d.png", "d_color.png", "c.ply"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode


MIDDLEBURY_CAMS = ("cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]\n"
                   "cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]\n")


def test_middlebury_principal_point_doffs_from_the_cameras_and_no_size(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(MIDDLEBURY_CAMS + "baseline=193.001\nwidth=2964\n")  # no doffs, no height
    calib = read_calibration(path)
    assert (calib.cx_px, calib.cy_px) == (1176.728, 1011.728)
    assert np.isclose(calib.doffs_px, 1307.839 - 1176.728)  # cx of cam1 minus cx of cam0
    assert calib.image_size is None


@pytest.mark.parametrize("content, message", [
    ("cam0=[1 2; 3 4]\nbaseline=100\ndoffs=0\n",
     "Middlebury calibration: cam0/cam1 must be 3x3 matrices"),
    (MIDDLEBURY_CAMS + "baseline=wide\n", "Middlebury calibration: could not convert"),
    (MIDDLEBURY_CAMS.replace("cam0", "camA") + "baseline=100\n", "not a calibration"),
    ("P2: 0 0 0 0 0 0 0 0 0 0 1 0\nP3: 0 0 0 0 0 0 0 0 0 0 1 0\n",
     "calibration (KITTI): focal length must be positive, got 0"),
])
def test_calibration_errors_name_the_file_and_the_format(tmp_path, content, message):
    path = tmp_path / "calib.txt"
    path.write_text(content)
    with pytest.raises(CalibrationError) as caught:
        read_calibration(path)
    assert str(caught.value).startswith(f"{path}: ") and message in str(caught.value)


def write_storage(path, **nodes):
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in nodes.items():
        storage.write(name, value)
    storage.release()


def test_opencv_q_with_a_disparity_offset_and_an_image_size_node(tmp_path):
    rig = Calibration(700.0, 0.12, 320.0, 240.0, doffs_px=15.0)
    path = tmp_path / "rig.yml"
    write_storage(path, Q=rig.q_matrix(), imageSize=np.array([[640], [480]], np.float64))
    calib = read_calibration(path)
    assert np.isclose(calib.doffs_px, 15.0) and np.isclose(calib.baseline_m, 0.12)
    assert (calib.cx_px, calib.cy_px, calib.image_size) == (320.0, 240.0, (640, 480))
    assert calib.source == "OpenCV"
    write_storage(path, Q=rig.q_matrix(), image_size=np.array([[1280], [720]], np.float64))
    assert read_calibration(path).image_size == (1280, 720)


def test_opencv_sizes_need_both_sides_and_p1_needs_p2(tmp_path):
    rig = Calibration(700.0, 0.12, 320.0, 240.0)
    p1 = np.array([[700.0, 0, 320, 0], [0, 700, 240, 0], [0, 0, 1, 0]])
    path = tmp_path / "rig.yml"
    write_storage(path, P1=p1, Q=rig.q_matrix(), image_width=640)  # no height, no P2: Q
    calib = read_calibration(path)
    assert calib.image_size is None and np.isclose(calib.baseline_m, 0.12)
    calib.check_size(640, 480)  # no size stated: any pair fits
    p2 = p1.copy()
    p2[0, 3] = -700.0 * 0.3
    write_storage(path, P1=p1, P2=p2, image_width=640, image_height=480)
    calib = read_calibration(path)
    assert np.isclose(calib.baseline_m, 0.3) and calib.image_size == (640, 480)
    assert calib.source == "OpenCV"


@pytest.mark.parametrize("q_entry, message", [((3, 2), "Q[3,2] is 0, no baseline"),
                                              ((2, 3), "calibration (OpenCV): focal length")])
def test_opencv_q_without_baseline_or_focal_length(tmp_path, q_entry, message):
    q = Calibration(700.0, 0.12, 320.0, 240.0).q_matrix()
    q[q_entry] = 0.0
    path = tmp_path / "rig.yml"
    write_storage(path, Q=q)
    with pytest.raises(CalibrationError, match=re.escape(message)):
        read_calibration(path)


def test_an_opencv_file_without_q_or_projections_is_not_a_calibration(tmp_path):
    path = tmp_path / "camera.yml"
    write_storage(path, K=np.eye(3), image_width=640, image_height=480)  # one camera only
    with pytest.raises(CalibrationError, match="not a calibration this tool reads"):
        read_calibration(path)


def test_kitti_files_with_blank_lines_and_short_matrices(tmp_path):
    path = tmp_path / "000000.txt"
    path.write_text(f"P0: {P2}\n\nP1: {P3}\n\nP2: {P2}\nP3: {P3}\n")  # edited by hand
    assert np.isclose(read_calibration(path).baseline_m, KITTI_BASELINE_M)
    path.write_text(f"P2: {P2}\nP3: {P3.rsplit(' ', 1)[0]}\n")  # 11 values
    with pytest.raises(CalibrationError, match="KITTI calibration: P2/P3 need 12 values"):
        read_calibration(path)


def test_oakd_json_with_a_missing_field_names_it(tmp_path):
    path = tmp_path / "oakd.json"
    path.write_text(json.dumps({"cx0": 1, "cx1": 1, "cy": 1, "baseline_meters": 0.1}))
    with pytest.raises(CalibrationError, match="OAK-D calibration: missing or bad field 'fx'"):
        read_calibration(path)


def test_explicit_calibration_defaults_the_principal_point_to_the_image_centre():
    centred = explicit_calibration(500.0, 0.1, 0.0, None, None, 640, 480)
    assert (centred.cx_px, centred.cy_px, centred.doffs_px) == (319.5, 239.5, 0.0)
    given = explicit_calibration(500.0, 0.1, 2.0, 300.0, 200.0, 640, 480)
    assert (given.focal_px, given.baseline_m) == (500.0, 0.1)
    assert (given.cx_px, given.cy_px, given.doffs_px) == (300.0, 200.0, 2.0)
    with pytest.raises(CalibrationError, match="baseline must be positive"):
        explicit_calibration(500.0, 0.0, 0.0, None, None, 640, 480)


def test_point_cloud_keeps_positive_disparities_within_the_depth_limit():
    calib = Calibration(100.0, 0.5, 1.0, 0.0)  # Z = 50 / d
    disparity = np.array([[0.0, 0.5, 10.0, 50.0, np.nan]])
    left = np.array([[[0, 0, 0], [10, 20, 30], [-5.0, 254.6, 300.0], [1, 2, 3], [9, 9, 9]]])
    points, colours = point_cloud(disparity, left, calib, max_depth_m=5.0)
    # d = 0.5: Z = 100 > 5 m, left out; d = 10: Z = 5 m, exactly the limit, kept
    assert points.dtype == np.float32 and colours.dtype == np.uint8
    assert np.allclose(points, [[(2 - 1) * 5 / 100, 0.0, 5.0], [(3 - 1) * 1 / 100, 0.0, 1.0]])
    assert colours.tolist() == [[0, 255, 255], [1, 2, 3]]  # rounded, clipped to 0..255
    points, _ = point_cloud(disparity, left, calib)
    assert np.allclose(points[:, 2], [100.0, 5.0, 1.0])
    points, _ = point_cloud(np.array([[0.5, 1.0]]), left[:, :2], calib)  # d < 1 px counts
    assert len(points) == 2


def test_a_missing_calibration_file_is_named(tmp_path):
    with pytest.raises(CalibrationError) as caught:
        read_calibration(tmp_path / "nothing.txt")
    assert str(caught.value) == f"{tmp_path / 'nothing.txt'}: no such calibration file"


def test_depth_is_float32_with_nan_where_d_plus_doffs_is_not_positive():
    calib = Calibration(100.0, 0.5, 0.0, 0.0, doffs_px=-1.0)  # Z = 50 / (d - 1)
    depth = disparity_to_depth(np.array([[0.5, 1.0, 1.5, 11.0, np.nan]]), calib)
    assert depth.dtype == np.float32
    assert np.isnan(depth[0, [0, 1, 4]]).all() and depth[0, 2:4].tolist() == [100.0, 5.0]


def test_a_single_pair_takes_its_calibration_from_a_kitti_calib_folder_by_frame(tmp_path):
    image = cv2.imread(str(SAMPLE_LEFT))[:128, :256]
    cv2.imwrite(str(tmp_path / "000007_10.png"), image)
    cv2.imwrite(str(tmp_path / "right.png"), np.roll(image, -4, 1))
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "000007.txt").write_text(f"P2: {P2}\nP3: {P3}\n")
    result = run([tmp_path / "000007_10.png", tmp_path / "right.png", "-o", tmp_path / "d.pfm",
                  "--calib", tmp_path / "calib", "--depth", tmp_path / "z.pfm", "-q"])
    assert result.exit_code == 0, result.output
    disparity, depth = read_pfm(tmp_path / "d.pfm"), read_pfm(tmp_path / "z.pfm")
    valid = disparity > 1
    assert np.allclose(depth[valid], 721.5377 * KITTI_BASELINE_M / disparity[valid], rtol=1e-4)
    (tmp_path / "calib" / "000007.txt").rename(tmp_path / "calib" / "000008.txt")
    missing = run([tmp_path / "000007_10.png", tmp_path / "right.png", "-o",
                   tmp_path / "e.pfm", "--calib", tmp_path / "calib", "--depth",
                   tmp_path / "y.pfm"])
    assert missing.exit_code == 1 and "000007.txt" in missing.output


def test_depth_goes_to_a_known_suffix_before_anything_runs(tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--focal", "700",
                  "--baseline", "0.1", "--depth", tmp_path / "z.tif"])
    assert result.exit_code == 1
    assert result.output == f"Error: {tmp_path / 'z.tif'}: depth goes to .png, .pfm or .npy\n"
    assert list(tmp_path.iterdir()) == []


def test_a_point_cloud_with_its_confidence_reads_back_vertex_by_vertex():
    points = np.array([[1.0, 2.0, 3.0], [-1.5, 0.5, 9.0]], np.float32)
    colours = np.array([[255, 0, 10], [1, 2, 3]], np.uint8)
    data = ply_bytes(points, colours, np.array([0.25, 1.0], np.float32))
    header, body = data.split(b"end_header\n")
    assert b"element vertex 2" in header and b"property float confidence" in header
    vertices = np.frombuffer(body, dtype=[("xyz", "<f4", 3), ("rgb", "u1", 3),
                                          ("confidence", "<f4")])  # 19 bytes each
    assert len(body) == 2 * 19
    assert np.array_equal(vertices["xyz"], points) and np.array_equal(vertices["rgb"], colours)
    assert vertices["confidence"].tolist() == [0.25, 1.0]
