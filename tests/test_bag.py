"""`stereo-disp bag`: bags written by rosbags here, run, and read back with rosbags, with
Debian's ROS 1 rosbag and with the mcap library's own ROS 2 decoder; against the pair
command on the same images; every bad input's one line."""
import json
import os
import subprocess

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.highlevel import AnyReader

from stereo_cli.cameras.calibration import disparity_to_depth
from stereo_cli.cameras.rig_files import ros_camera_info_text
from stereo_cli.cli import main
from stereo_cli.io.files import read_kitti_png
from stereo_cli.ros import read_pairs
from tests.bag_scenes import (PERIOD_NS, START_NS, BagScene, raw_cameras, rectified_cameras,
                              sample_views, write_bag)

SIZE = (320, 240)
FAST = ["--method", "sgbm"]


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def output_messages(path, topic):
    """[(bag time, message)] of `topic` in a bag, read back by rosbags."""
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:  # (rosbags reads every topic for none)
            return []
        return [(time, reader.deserialize(raw, c.msgtype))
                for c, time, raw in reader.messages(connections)]


def disparity_of(message):
    image = message.image
    return np.frombuffer(image.data, "<f4").reshape(image.height, image.width)


def pair_command_disparity(tmp_path, left_bgr, right_bgr, *options, suffix=".png"):
    """The pair command's disparity (as .npy float32) on views written as image files."""
    folder = tmp_path / "pair"
    folder.mkdir(exist_ok=True)
    paths = []
    for name, view in (("left", left_bgr), ("right", right_bgr)):
        paths.append(folder / f"{name}{suffix}")
        cv2.imwrite(str(paths[-1]), view)
    result = run([*paths, "-o", folder / "d.npy", *options])
    assert result.exit_code == 0, result.output
    return np.load(folder / "d.npy")


def ros_rig_folder(folder, cameras):
    """ROS camera_info left.yaml + right.yaml of the cameras, as --rectify reads them."""
    folder.mkdir()
    for side, camera in zip(("left", "right"), cameras):
        (folder / f"{side}.yaml").write_text(ros_camera_info_text(
            side, camera.intrinsics, camera.distortion, camera.rotation, camera.projection,
            SIZE))
    return folder


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("output_name, storage", [("out.bag", None), ("out", "sqlite3"),
                                                  ("out_mcap", "mcap")])
def test_each_generation_gives_the_pair_commands_disparities_and_fields(tmp_path, output_name,
                                                                       storage):
    scene = BagScene(sample_views(2, SIZE), cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / ("in.bag" if output_name.endswith(".bag") else "in"), scene,
                       storage or "sqlite3")
    output = tmp_path / output_name
    result = run(["bag", source, "-o", output, *FAST, "--depth", "-q"] +
                 (["--storage", storage] if storage else []))
    assert result.exit_code == 0, result.output
    assert "2 pairs of /stereo/left/image_rect + /stereo/right/image_rect" in result.output
    disparities = output_messages(output, "/stereo/disparity")
    assert [time for time, _ in disparities] == scene.stamps
    for (time, message), (left, right) in zip(disparities, scene.views):
        expected = pair_command_disparity(tmp_path, left, right, *FAST)
        assert np.array_equal(disparity_of(message), np.where(np.isfinite(expected), expected,
                                                              -1.0))
        stamp = message.header.stamp
        assert stamp.sec * 10 ** 9 + stamp.nanosec == time
        assert message.header.frame_id == "stereo_left_optical"
        # f and T from the P matrices: f = 500, T = -P_right[0,3] / f = 50 / 500
        assert (message.f, message.t if hasattr(message, "t") else message.T) == \
            pytest.approx((500.0, 0.1))
        assert (message.min_disparity, message.delta_d) == (0.0, 1 / 16)
        assert message.max_disparity >= np.nanmax(expected)
        window = message.valid_window
        assert (window.x_offset, window.y_offset, window.width, window.height) == \
            (0, 0, SIZE[0], SIZE[1])
    clouds = output_messages(output, "/stereo/points2")
    depth = output_messages(output, "/stereo/depth/image")
    assert len(clouds) == len(depth) == 2
    cloud = np.frombuffer(clouds[0][1].data, "<f4").reshape(SIZE[1], SIZE[0], 4)
    d = disparity_of(disparities[0][1])
    row, column = 100, 150
    # one point by hand: Z = f T / d, X = (u - cx) Z / f, Y = (v - cy) Z / f
    z = 500 * 0.1 / d[row, column]
    assert cloud[row, column, :3] == pytest.approx(
        [(column - 160) * z / 500, (row - 120) * z / 500, z], rel=1e-5)
    depth_image = np.frombuffer(depth[0][1].data, "<f4").reshape(SIZE[1], SIZE[0])
    assert depth_image[row, column] == pytest.approx(z, rel=1e-6)


def test_the_default_method_too_gives_the_pair_commands_disparity_bit_for_bit(tmp_path):
    scene = BagScene(sample_views(1), cameras=rectified_cameras((640, 480)))
    source = write_bag(tmp_path / "in.bag", scene)
    result = run(["bag", source, "-o", tmp_path / "out.bag", "-q"])
    assert result.exit_code == 0, result.output
    (_, message), = output_messages(tmp_path / "out.bag", "/stereo/disparity")
    expected = pair_command_disparity(tmp_path, *scene.views[0])
    assert np.array_equal(disparity_of(message), expected)
    assert message.delta_d == 1 / 256 and message.max_disparity == 160


def test_raw_topics_are_rectified_as_rectify_rectifies_their_camera_info_files(tmp_path):
    cameras = raw_cameras(SIZE)
    scene = BagScene(sample_views(1, SIZE), image="image_raw", cameras=cameras)
    source = write_bag(tmp_path / "raw.bag", scene)
    result = run(["bag", source, "-o", tmp_path / "out.bag", *FAST])
    assert result.exit_code == 0, result.output
    assert "rectified by their CameraInfo" in result.output
    rig = ros_rig_folder(tmp_path / "rig", cameras)
    expected = pair_command_disparity(tmp_path, *scene.views[0], *FAST, "--rectify", rig)
    (_, message), = output_messages(tmp_path / "out.bag", "/stereo/disparity")
    assert np.array_equal(disparity_of(message), np.where(np.isfinite(expected), expected, -1))


def test_approximate_pairing_and_the_unpaired_count(tmp_path):
    scene = BagScene(sample_views(3, SIZE), right_lag_ns=3_000_000, unpartnered_left=1)
    source = write_bag(tmp_path / "late", scene, "mcap")
    refused = run(["bag", source, "-o", tmp_path / "exact", *FAST])
    assert refused.exit_code == 1 and "no left and right image with equal stamps" in \
        refused.output and not (tmp_path / "exact").exists()
    result = run(["bag", source, "-o", tmp_path / "out", *FAST, "--slop", "0.01", "-q"])
    assert result.exit_code == 0, result.output
    assert "3 pairs" in result.output and "1 images unpaired" in result.output
    assert len(output_messages(tmp_path / "out", "/stereo/disparity")) == 3
    assert output_messages(tmp_path / "out", "/stereo/points2") == []  # no CameraInfo


def test_compressed_topics_give_the_pair_commands_disparity_on_the_jpegs(tmp_path):
    scene = BagScene(sample_views(1, SIZE), encoding="jpeg", cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / "jpeg.bag", scene)
    result = run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "-q"])
    assert result.exit_code == 0, result.output
    decoded = [cv2.imdecode(cv2.imencode(".jpg", view)[1], cv2.IMREAD_COLOR)
               for view in scene.views[0]]
    expected = pair_command_disparity(tmp_path, *decoded, *FAST)  # PNGs of the decoded JPEGs
    (_, message), = output_messages(tmp_path / "out.bag", "/stereo/disparity")
    assert np.array_equal(disparity_of(message), np.where(np.isfinite(expected), expected, -1))


def test_bayer_and_mono_topics_run(tmp_path):
    for encoding in ("bayer_rggb8", "mono16"):
        source = write_bag(tmp_path / f"{encoding}.bag",
                           BagScene(sample_views(1, SIZE), encoding=encoding))
        result = run(["bag", source, "-o", tmp_path / f"{encoding}-out.bag", *FAST, "-q"])
        assert result.exit_code == 0, result.output
        (_, message), = output_messages(tmp_path / f"{encoding}-out.bag", "/stereo/disparity")
        assert np.isfinite(disparity_of(message)).all()
        (_, left), = output_messages(tmp_path / f"{encoding}-out.bag",
                                     "/stereo/left/image_rect_color")
        pixels = np.frombuffer(left.data, np.uint8).reshape(SIZE[1], SIZE[0], 3)
        grey = cv2.cvtColor(scene_left(SIZE), cv2.COLOR_BGR2GRAY)
        if encoding == "mono16":
            assert np.array_equal(pixels[:, :, 0], grey)
        else:  # debayered: near the original colours
            assert np.abs(pixels.astype(int) - scene_left(SIZE)[:, :, ::-1]).mean() < 12


def scene_left(size):
    return sample_views(1, size)[0][0]


def test_frames_every_start_end_copy_confidence_and_the_api(tmp_path):
    scene = BagScene(sample_views(5, SIZE), cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / "in.bag", scene)
    result = run(["bag", source, "-o", tmp_path / "out", *FAST, "--every", "2", "--start",
                  "0.05", "--end", "0.45", "--frames", tmp_path / "frames", "--copy-input",
                  "--confidence", "-q"])
    assert result.exit_code == 0, result.output
    # pairs at 0.1, 0.2, 0.3, 0.4 s from the start; every second one: 0.1 and 0.3
    chosen = [scene.stamps[1], scene.stamps[3]]
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == \
        [f"{stamp}.png" for stamp in chosen]
    disparities = output_messages(tmp_path / "out", "/stereo/disparity")
    assert [time for time, _ in disparities] == chosen
    png = read_kitti_png(tmp_path / "frames" / f"{chosen[0]}.png")
    assert np.abs(png - disparity_of(disparities[0][1]))[png > 0].max() <= 1 / 256
    copied = output_messages(tmp_path / "out", "/stereo/left/image_rect")
    assert [time for time, _ in copied] == scene.stamps[1:4]
    confidence = output_messages(tmp_path / "out", "/stereo/confidence/image")
    values = np.frombuffer(confidence[0][1].data, "<f4")
    assert len(confidence) == 2 and 0 <= values.min() and values.max() <= 1
    pairs = list(read_pairs(source, start_s=0.25))
    assert [p.stamp_ns for p in pairs] == scene.stamps[3:]
    assert pairs[0].calibration.focal_px == 500 and pairs[0].left.shape == (*SIZE[::-1], 3)


def test_ctrl_c_leaves_a_valid_bag_of_the_pairs_done(tmp_path, monkeypatch):
    from stereo_cli.commands import bag_command

    source = write_bag(tmp_path / "in.bag", BagScene(sample_views(3, SIZE)))
    real_write = bag_command.BagRun.write

    def interrupted_on_the_second(self, *result):
        if self.done == 1:
            raise KeyboardInterrupt
        real_write(self, *result)

    monkeypatch.setattr(bag_command.BagRun, "write", interrupted_on_the_second)
    result = run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "-q"])
    assert result.exit_code == 130
    assert "interrupted after 1 of 3 pairs" in result.output
    assert len(output_messages(tmp_path / "out.bag", "/stereo/disparity")) == 1
    assert leftovers(tmp_path) == []


def test_the_output_gets_the_users_umask(tmp_path):
    source = write_bag(tmp_path / "in.bag", BagScene(sample_views(1, SIZE)))
    previous = os.umask(0o027)
    try:
        assert run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "-q"]).exit_code == 0
        assert run(["bag", source, "-o", tmp_path / "out2", *FAST, "-q"]).exit_code == 0
    finally:
        os.umask(previous)
    assert (tmp_path / "out.bag").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "out2").stat().st_mode & 0o777 == 0o750


def bad(tmp_path, args, message):
    result = run(["bag", *args, "-o", tmp_path / "out.bag", *FAST])
    assert result.exit_code != 0
    assert message in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output
    assert not (tmp_path / "out.bag").exists() and leftovers(tmp_path) == []


def test_bad_bags_topics_and_images_get_one_line(tmp_path):
    (tmp_path / "text.bag").write_text("not a bag")
    bad(tmp_path, [tmp_path / "text.bag"], "not a readable bag")
    good = write_bag(tmp_path / "good.bag", BagScene(sample_views(2, SIZE)))
    (tmp_path / "cut.bag").write_bytes(good.read_bytes()[:good.stat().st_size // 2])
    bad(tmp_path, [tmp_path / "cut.bag"], "not a readable bag")
    bad(tmp_path, [tmp_path / "notes.txt"], "no such bag")
    bad(tmp_path, [good, "--left", "/nope"], "--left /nope: the bag has no such image topic "
        "(its image topics: /stereo/left/image_rect, /stereo/right/image_rect)")
    float_bag = write_bag(tmp_path / "f.bag", BagScene(sample_views(1, SIZE),
                                                       encoding="32FC1"))
    bad(tmp_path, [float_bag], "image encoding '32FC1' is not one this tool reads")
    bad(tmp_path, [good, "--slop", "-1"], "-1")


def test_bad_geometry_gets_one_line(tmp_path):
    left, right = sample_views(1, SIZE)[0]
    mixed = write_bag(tmp_path / "mixed.bag", BagScene([(left, cv2.resize(right, (160, 120)))]))
    bad(tmp_path, [mixed], "differ in size: 320x240 and 160x120")
    other_size = write_bag(tmp_path / "info.bag", BagScene(sample_views(1, SIZE),
                                                           cameras=rectified_cameras((64, 48))))
    bad(tmp_path, [other_size], "its CameraInfo is for 64x48 images, they are 320x240")
    raw = write_bag(tmp_path / "raw.bag", BagScene(sample_views(1, SIZE), image="image_raw"))
    bad(tmp_path, [raw], "raw images without a CameraInfo")
    bad(tmp_path, [raw, "--depth", "--rectify", tmp_path / "none.yaml"], "none.yaml")


def test_an_existing_output_is_kept_unless_overwrite(tmp_path):
    source = write_bag(tmp_path / "in.bag", BagScene(sample_views(1, SIZE)))
    (tmp_path / "out.bag").write_text("keep me")
    result = run(["bag", source, "-o", tmp_path / "out.bag", *FAST])
    assert result.exit_code == 1 and "exists: give --overwrite" in result.output
    assert (tmp_path / "out.bag").read_text() == "keep me"
    assert run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "--overwrite",
                "-q"]).exit_code == 0
    assert len(output_messages(tmp_path / "out.bag", "/stereo/disparity")) == 1


ROSBAG_READER = """
import hashlib, json, sys, rosbag
bag = rosbag.Bag(sys.argv[1])
out = []
for topic, msg, t in bag.read_messages(topics=['/stereo/disparity', '/stereo/points2']):
    if topic == '/stereo/disparity':
        out.append({'type': msg._type, 'f': msg.f, 'T': msg.T, 'stamp': msg.header.stamp.to_nsec(),
                    'encoding': msg.image.encoding,
                    'sha': hashlib.sha256(msg.image.data).hexdigest()})
    else:
        out.append({'fields': [f.name for f in msg.fields], 'step': msg.point_step,
                    'size': [msg.width, msg.height]})
print(json.dumps(out))
"""
DEBIAN_PYTHON = "/usr/bin/python3"


def debian_rosbag() -> bool:
    return os.path.exists(DEBIAN_PYTHON) and subprocess.run(
        [DEBIAN_PYTHON, "-c", "import rosbag"], capture_output=True).returncode == 0


@pytest.mark.skipif(not debian_rosbag() and not os.environ.get("CI"),
                    reason="Debian's python3-rosbag is not installed (.ci/run installs it)")
def test_debian_ros1_rosbag_reads_the_ros1_output(tmp_path):
    import hashlib

    source = write_bag(tmp_path / "in.bag", BagScene(sample_views(1, SIZE),
                                                     cameras=rectified_cameras(SIZE)))
    assert run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "-q"]).exit_code == 0
    printed = subprocess.run([DEBIAN_PYTHON, "-c", ROSBAG_READER, str(tmp_path / "out.bag")],
                             capture_output=True, text=True, check=True).stdout
    disparity, cloud = json.loads(printed)
    (_, message), = output_messages(tmp_path / "out.bag", "/stereo/disparity")
    assert disparity == {"type": "stereo_msgs/DisparityImage", "f": 500.0,
                         "T": pytest.approx(0.1), "stamp": START_NS, "encoding": "32FC1",
                         "sha": hashlib.sha256(disparity_of(message).tobytes()).hexdigest()}
    assert cloud == {"fields": ["x", "y", "z", "rgb"], "step": 16, "size": list(SIZE)}


def test_the_mcap_librarys_own_ros2_decoder_reads_the_mcap_output(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    scene = BagScene(sample_views(2, SIZE), cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / "in", scene, "mcap")
    assert run(["bag", source, "-o", tmp_path / "out", *FAST, "--depth", "-q"]).exit_code == 0
    expected = [disparity_of(m) for _, m in output_messages(tmp_path / "out",
                                                            "/stereo/disparity")]
    (file,) = (tmp_path / "out").glob("*.mcap")
    seen = {}
    with open(file, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, record, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, []).append((schema.name, record.log_time, decoded))
    disparities = seen["/stereo/disparity"]
    assert [name for name, _, _ in disparities] == ["stereo_msgs/msg/DisparityImage"] * 2
    assert [time for _, time, _ in disparities] == [START_NS, START_NS + PERIOD_NS]
    for (_, _, message), values in zip(disparities, expected):
        image = message.image
        assert np.array_equal(np.frombuffer(bytes(image.data), "<f4").reshape(
            image.height, image.width), values)
        assert (message.f, message.t) == pytest.approx((500.0, 0.1))
    (_, _, depth), _ = seen["/stereo/depth/image"]
    calibration = read_pairs(source).__next__().calibration
    assert np.allclose(np.frombuffer(bytes(depth.data), "<f4").reshape(SIZE[1], SIZE[0]),
                       disparity_to_depth(expected[0], calibration), equal_nan=True)


def test_rectify_calib_and_focal_override_the_camera_info(tmp_path):
    cameras = raw_cameras(SIZE)
    scene = BagScene(sample_views(1, SIZE), image="image_raw")  # no CameraInfo recorded
    source = write_bag(tmp_path / "raw.bag", scene)
    rig = ros_rig_folder(tmp_path / "rig", cameras)
    result = run(["bag", source, "-o", tmp_path / "out.bag", *FAST, "--rectify", rig, "-q"])
    assert result.exit_code == 0 and "rectified by --rectify" in result.output, result.output
    expected = pair_command_disparity(tmp_path, *scene.views[0], *FAST, "--rectify", rig)
    (_, message), = output_messages(tmp_path / "out.bag", "/stereo/disparity")
    assert np.array_equal(disparity_of(message), np.where(np.isfinite(expected), expected, -1))
    assert len(output_messages(tmp_path / "out.bag", "/stereo/points2")) == 1
    rectified = write_bag(tmp_path / "rect.bag", BagScene(sample_views(1, SIZE)))
    result = run(["bag", rectified, "-o", tmp_path / "focal.bag", *FAST, "--focal", "400",
                  "--baseline", "0.2", "-q"])
    assert result.exit_code == 0, result.output
    (_, message), = output_messages(tmp_path / "focal.bag", "/stereo/disparity")
    assert (message.f, message.T) == pytest.approx((400.0, 0.2))


def test_camera_info_topics_named_or_missing_on_one_side(tmp_path):
    scene = BagScene(sample_views(1, SIZE), cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / "in", scene)
    result = run(["bag", source, "-o", tmp_path / "named", *FAST, "-q", "--left-info",
                  "/stereo/left/camera_info", "--right-info", "/stereo/right/camera_info"])
    assert result.exit_code == 0, result.output
    # the left camera's for both: no baseline
    bad(tmp_path, [source, "--right-info", "/stereo/left/camera_info"],
        "baseline must be positive, got 0")
    bad(tmp_path, [source, "--right-info", "/nope"],
        "--right-info /nope: the bag has no such CameraInfo topic")
    bad(tmp_path, [source, "--left-info", "/stereo/left/image_rect"],
        "--left-info /stereo/left/image_rect: the bag has no such CameraInfo topic")


def test_options_that_do_not_go_with_a_bag_get_one_line(tmp_path):
    source = write_bag(tmp_path / "in.bag", BagScene(sample_views(1, SIZE)))
    bad(tmp_path, [source, "--sbs"], "No such option '--sbs'")
    bad(tmp_path, [source, "--start", "2", "--end", "1"], "--end 1 is not after --start 2")
    bad(tmp_path, [source, "--start", "5"], "no pair from 5 s to the end")
    bad(tmp_path, [source, "--depth"], "--depth needs a calibration")
    result = run(["bag", source, "-o", tmp_path / "x.bag", "--storage", "mcap", *FAST])
    assert result.exit_code == 1 and "a .bag output is ROS 1" in result.output
    other = write_bag(tmp_path / "other.bag", BagScene(sample_views(1, SIZE),
                                                       namespace="/other"))
    merged = merge_bags(tmp_path / "both.bag", [source, other])
    bad(tmp_path, [merged], "several stereo pairs of image topics: give --left and --right "
        "(/other/left/image_rect + /other/right/image_rect; /stereo/left/image_rect + "
        "/stereo/right/image_rect)")


def merge_bags(path, sources):
    """One ROS 1 bag of every message of `sources`."""
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    writer.open()
    for source in sources:
        with AnyReader([source]) as reader:
            made = {}
            for connection, time, raw in reader.messages():
                if connection.topic not in made:
                    made[connection.topic] = writer.add_connection(
                        connection.topic, connection.msgtype, msgdef=connection.msgdef.data,
                        md5sum=connection.digest)
                writer.write(made[connection.topic], time, raw)
    writer.close()
    return path
