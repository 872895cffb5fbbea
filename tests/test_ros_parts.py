"""stereo_cli/ros's pure parts against values worked out by hand: image encodings, stamps from
bytes, pairing, topic names, CameraInfo, and the messages' arrays."""
import struct

import cv2
import numpy as np
import pytest

from stereo_cli.cameras.calibration import Calibration, CalibrationError, point_cloud
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_image_rgb
from stereo_cli.ros.camera_info import CameraInfo, rectified_calibration_of, rig_of
from stereo_cli.ros.images import (compressed_view, float_image_fields, image_view,
                                   pixel_rows)
from stereo_cli.ros.messages import (fields_of, organised_cloud, packed_rgb, ros_disparity,
                                     valid_window)
from stereo_cli.ros.pairing import header_stamp_ns, paired_indices, seconds_to_ns
from stereo_cli.ros.topics import (camera_info_topic, is_raw_name, is_rectified_name,
                                   output_namespace, stereo_topic_pairs)
from tests.bag_scenes import mosaic


def test_rows_are_cut_at_their_pixels_and_big_endian_values_are_read_as_such():
    # 2 rows of 3 mono16 pixels, each row padded to 8 bytes; big-endian
    values = [[1, 2, 258], [65535, 0, 256]]
    data = b"".join(struct.pack(">3H", *row) + b"\xff\xee" for row in values)
    assert pixel_rows(data, 2, 3, 8, np.uint16, 1, big_endian=True).tolist() == values
    little = b"".join(struct.pack("<3H", *row) + b"\x00\x00" for row in values)
    assert pixel_rows(little, 2, 3, 8, np.uint16, 1).tolist() == values


def test_a_message_cut_short_is_refused():
    with pytest.raises(InputError, match="cut short"):
        pixel_rows(bytes(8), 2, 3, 6, np.uint8, 1)  # 6 + 3 bytes needed


@pytest.mark.parametrize("encoding, pixels, rgb", [
    ("mono8", [[7]], [7, 7, 7]), ("8UC1", [[9]], [9, 9, 9]),
    ("mono16", [[257 * 10]], [10, 10, 10]),
    ("bgr8", [[[1, 2, 3]]], [3, 2, 1]), ("8UC3", [[[1, 2, 3]]], [3, 2, 1]),
    ("rgb8", [[[1, 2, 3]]], [1, 2, 3]), ("bgra8", [[[1, 2, 3, 4]]], [3, 2, 1]),
    ("rgba8", [[[1, 2, 3, 4]]], [1, 2, 3]),
])
def test_each_plain_encoding_gives_rgb_in_0_to_255(encoding, pixels, rgb):
    array = np.array(pixels, np.uint16 if encoding == "mono16" else np.uint8)
    view = image_view(encoding, 1, 1, array.nbytes, array.tobytes())
    assert view.dtype == np.float32 and view.shape == (1, 1, 3)
    assert view[0, 0].tolist() == rgb


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_each_bayer_pattern_is_debayered_to_its_colour(pattern):
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[...] = (200, 120, 40)
    view = image_view(f"bayer_{pattern}8", 8, 8, 8, mosaic(rgb, pattern).tobytes())
    assert np.array_equal(view[2:-2, 2:-2], np.broadcast_to([200.0, 120.0, 40.0], (4, 4, 3)))


def test_an_unknown_encoding_is_named():
    with pytest.raises(InputError, match="'32FC1' is not one this tool reads"):
        image_view("32FC1", 1, 1, 4, bytes(4))


def test_compressed_images_decode_as_image_files_do(tmp_path):
    from tests.conftest import SAMPLE_LEFT

    bgr = cv2.imread(str(SAMPLE_LEFT))[:40, :60]
    for suffix, name in ((".png", "png"), (".jpg", "rgb8; jpeg compressed bgr8")):
        ok, data = cv2.imencode(suffix, bgr)
        (tmp_path / f"view{suffix}").write_bytes(data.tobytes())
        assert np.array_equal(compressed_view(name, data.tobytes()),
                              read_image_rgb(tmp_path / f"view{suffix}"))
    with pytest.raises(InputError, match="JPEG or PNG"):
        compressed_view("16UC1; compressedDepth png", data.tobytes())
    with pytest.raises(InputError, match="does not decode"):
        compressed_view("jpeg", b"not a jpeg")


def test_float_images_are_32fc1_little_endian_rows():
    fields = float_image_fields(np.array([[1.5, -1.0, 2.0]], np.float32))
    assert (fields["encoding"], fields["step"], fields["height"], fields["width"]) == \
        ("32FC1", 12, 1, 3)
    assert fields["data"].tobytes() == struct.pack("<3f", 1.5, -1.0, 2.0)


def test_stamps_read_from_the_bytes_of_both_generations():
    ros1 = struct.pack("<III", 5, 12, 345) + b"rest"
    assert header_stamp_ns(ros1, ros2=False) == 12 * 10 ** 9 + 345
    little = bytes([0, 1, 0, 0]) + struct.pack("<iI", 12, 345)
    big = bytes([0, 0, 0, 0]) + struct.pack(">iI", 12, 345)
    assert header_stamp_ns(little, ros2=True) == header_stamp_ns(big, ros2=True) == \
        12 * 10 ** 9 + 345
    with pytest.raises(InputError, match="no header"):
        header_stamp_ns(b"\x00" * 8, ros2=True)


def test_exact_pairing_takes_equal_stamps_only_and_each_image_once():
    assert paired_indices([10, 20, 30, 30], [30, 10, 25]) == [(0, 1), (2, 0)]
    assert paired_indices([], [1]) == []


def test_approximate_pairing_takes_mutual_nearest_within_the_slop():
    left, right = [0, 100, 200, 300], [3, 104, 250, 296]
    # 200's nearest is 250 (50 apart) and 250's is 200 too, but beyond a slop of 10
    assert paired_indices(left, right, 10) == [(0, 0), (1, 1), (3, 3)]
    assert paired_indices(left, right, 60) == [(0, 0), (1, 1), (2, 2), (3, 3)]
    # two left images near one right one: only its nearest gets it
    assert paired_indices([100, 104], [103], 10) == [(1, 0)]
    assert seconds_to_ns(0.005) == 5_000_000


def test_stereo_topics_differ_only_in_left_and_right():
    topics = ["/stereo/left/image_raw", "/stereo/right/image_raw", "/stereo/left/camera_info",
              "/cam_left/image", "/cam_right/image", "/left/only"]
    assert stereo_topic_pairs(topics) == [("/cam_left/image", "/cam_right/image"),
                                          ("/stereo/left/image_raw", "/stereo/right/image_raw")]


def test_camera_info_and_names_as_image_transport_finds_them():
    assert camera_info_topic("/ns/left/image_raw") == "/ns/left/camera_info"
    assert camera_info_topic("/ns/left/image_raw/compressed", compressed=True) == \
        "/ns/left/camera_info"
    assert camera_info_topic("/ns/left/image_raw/compressed") == \
        "/ns/left/image_raw/camera_info"  # an Image topic that happens to be called that
    assert is_rectified_name("/a/left/image_rect_color/compressed", compressed=True)
    assert not is_rectified_name("/a/left/image_raw")
    assert is_raw_name("/a/left/image_raw") and not is_raw_name("/a/left/image")
    assert output_namespace("/stereo/left/image_raw", "/stereo/right/image_raw") == "/stereo"
    assert output_namespace("/left/image", "/right/image") == ""


def info(projection, distortion=(0.0,) * 5, rotation=np.eye(3), size=(64, 48)):
    k = np.array(projection, np.float64)[:, :3]
    return CameraInfo(size[0], size[1], "plumb_bob", np.array(distortion, np.float64), k,
                      np.asarray(rotation, np.float64), np.array(projection, np.float64))


def test_rectified_camera_info_gives_f_baseline_and_doffs():
    left = info([[400, 0, 30, 0], [0, 400, 20, 0], [0, 0, 1, 0]])
    right = info([[400, 0, 32, -40], [0, 400, 20, 0], [0, 0, 1, 0]])
    calibration = rectified_calibration_of(left, right)
    assert (calibration.focal_px, calibration.baseline_m, calibration.cx_px,
            calibration.cy_px, calibration.doffs_px) == (400, 0.1, 30, 20, 2)
    assert not left.is_raw and info(left.projection, distortion=(0.1, 0, 0, 0, 0)).is_raw
    with pytest.raises(CalibrationError, match="swap the two views"):
        rectified_calibration_of(right, left)


def test_a_rig_needs_an_opencv_distortion_model_and_one_size():
    left = info([[400, 0, 30, 0], [0, 400, 20, 0], [0, 0, 1, 0]])
    fisheye = CameraInfo(64, 48, "equidistant", np.zeros(4), left.intrinsics, left.rotation,
                         left.projection)
    with pytest.raises(CalibrationError, match="'equidistant'"):
        rig_of(fisheye, left)
    with pytest.raises(CalibrationError, match="differ in image size"):
        rig_of(left, info(left.projection, size=(32, 24)))
    assert rig_of(left, left).rectification.size == (64, 48)


CALIBRATION = Calibration(focal_px=100.0, baseline_m=0.5, cx_px=1.0, cy_px=0.5, doffs_px=0.0)


def test_disparity_image_values_mark_invalid_pixels_below_the_minimum():
    disparity = np.array([[4.0, np.nan, -2.0, 0.0]], np.float32)
    assert ros_disparity(disparity, CALIBRATION).tolist() == [[4.0, -1.0, -1.0, 0.0]]
    shifted = Calibration(100.0, 0.5, 1.0, 0.5, doffs_px=2.0)
    assert ros_disparity(disparity, shifted).tolist() == [[6.0, -1.0, -1.0, 2.0]]


def test_the_valid_window_bounds_the_valid_disparities():
    disparity = np.full((4, 5), np.nan, np.float32)
    disparity[1, 2] = disparity[2, 3] = 1.0
    assert valid_window(disparity) == (2, 1, 2, 2)
    assert valid_window(np.full((2, 2), np.nan)) == (0, 0, 0, 0)


def test_rgb_is_packed_as_pcl_packs_it():
    assert packed_rgb(np.array([[[1.0, 2.0, 3.0]]])).tolist() == [[0x010203]]


def test_the_organised_cloud_holds_the_ply_points_and_nan_elsewhere():
    disparity = np.array([[10.0, 0.0], [np.nan, 25.0]], np.float32)
    rgb = np.full((2, 2, 3), 9.0, np.float32)
    cloud = organised_cloud(disparity, rgb, CALIBRATION)
    # pixel (0, 0): Z = f B / d = 100 * 0.5 / 10 = 5 m, X = (0 - 1) * 5 / 100, Y = -0.5 * 5 / 100
    assert cloud[0, 0].tolist() == pytest.approx((-0.05, -0.025, 5.0, 0x090909))
    assert np.isnan(cloud["z"][0, 1]) and np.isnan(cloud["z"][1, 0])
    points, _ = point_cloud(disparity, rgb, CALIBRATION)
    assert np.isfinite(cloud["z"]).sum() == len(points)
    near = organised_cloud(disparity, rgb, CALIBRATION, max_depth_m=3.0)
    assert np.isfinite(near["z"]).sum() == 1 and near["z"][1, 1] == pytest.approx(2.0)


def test_fields_take_each_generations_names():
    assert fields_of(["seq", "stamp", "frame_id"], {"stamp": 1, "frame_id": "x"}) == \
        {"seq": 0, "stamp": 1, "frame_id": "x"}
    assert fields_of(["K", "T"], {"k": 1, "t": 2}) == {"K": 1, "T": 2}
