"""`--rerun OUT.rrd`: recordings of the pair command, batch, video and bag read back with the
`rerun` command's own `rrd verify` / `rrd print` and with the SDK's reader, against the
same run's PNG, NPY and PLY files; the layout's arithmetic by hand; each bad input's one line."""
import os
import shutil
import signal
import socket
import subprocess
import time

import cv2
import numpy as np
import pytest
from plyfile import PlyData

from stereo_cli.cameras.calibration import cloud_pixels, explicit_calibration
from stereo_cli.colormap import Colouring
from stereo_cli.io.atomic import current_umask
from stereo_cli.io.files import read_kitti_png, view_pixels
from stereo_cli.runs.shards import parse_shard
from stereo_cli.viewer import layout
from stereo_cli.viewer.recording import (RecordingTarget, check_path, check_reachable,
                                        check_target, recording_for, viewer_address)
from tests.bag_scenes import BagScene, rectified_cameras, sample_views, write_bag
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT
from tests.test_video import interrupted_video

EXE = shutil.which("stereo-disp")
RERUN = shutil.which("rerun")
FAST = ["--method", "sgbm", "--threads", "1"]
GEOMETRY = ["--focal", "500", "--baseline", "0.1"]
SIZE = (320, 240)
# what each entity holds: its archetype's first column in `rerun rrd print`
ARCHETYPES = {layout.LEFT_VIEW: "Image", layout.DISPARITY: "Image", layout.DEPTH: "DepthImage",
              layout.CAMERA: "Pinhole", layout.POINTS: "Points3D",
              layout.CONFIDENCE: "Image", layout.SECONDS: "Scalars", layout.LOG: "TextLog"}


def command(*args, **options):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, timeout=300,
                          **options)


def assert_one_line_failure(result, message):
    assert result.returncode != 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr + result.stdout


@pytest.fixture(scope="module")
def rerun_cli(tmp_path_factory):
    """The `rerun` command, with its usage analytics off (a config folder of the tests')."""
    config = tmp_path_factory.mktemp("rerun-config")
    env = {**os.environ, "XDG_CONFIG_HOME": str(config)}
    subprocess.run([RERUN, "analytics", "disable"], env=env, check=True, capture_output=True)

    def call(*args):
        return subprocess.run([RERUN, *map(str, args)], env=env, capture_output=True,
                              text=True, timeout=120)
    return call


def verified(rerun_cli, path) -> str:
    """`rerun rrd verify` passes on the file; `rerun rrd print`'s listing of it."""
    check = rerun_cli("rrd", "verify", path)
    assert check.returncode == 0, check.stderr
    listing = rerun_cli("rrd", "print", path)
    assert listing.returncode == 0, listing.stderr
    return listing.stdout


def assert_listed(listing: str, entities) -> None:
    """Each entity is printed with its archetype's columns."""
    for entity in entities:
        assert f"- /{entity} - data columns: [{ARCHETYPES[entity]}:" in listing, entity


def recorded(path) -> dict:
    """{entity: {frame: {column: the row's values (an arrow array)}}} of the recording's
    data (the SDK's reader), with each row's "stamp" (ns) where it has one."""
    from rerun.chunk import RrdReader

    rows: dict = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "frame" not in batch.schema.names:
            continue  # static
        for i, frame in enumerate(batch.column("frame").to_pylist()):
            row = rows.setdefault(chunk.entity_path.lstrip("/"), {}).setdefault(frame, {})
            for name in batch.schema.names:
                if ":" in name:
                    row[name] = batch.column(name)[i].values
            if "stamp" in batch.schema.names:
                row["stamp"] = batch.column("stamp")[i].value
    return rows


def image_of(row, archetype="Image") -> np.ndarray:
    """An Image or DepthImage row as an array of its shape (float32 for depth)."""
    size = row[f"{archetype}:format"][0].as_py()
    data = np.asarray(row[f"{archetype}:buffer"][0].values, np.uint8)
    if archetype == "DepthImage":
        return np.frombuffer(data.tobytes(), np.float32).reshape(size["height"], size["width"])
    return data.reshape(size["height"], size["width"], -1).squeeze()


def point_count(row) -> int:
    return len(row["Points3D:positions"])


def ply_count(path) -> int:
    return PlyData.read(str(path))["vertex"].count


def rgb(path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


# --- the layout, by hand ------------------------------------------------------------------

def test_the_pinhole_depth_and_confidence_as_the_viewer_takes_them():
    calibration = explicit_calibration(400.0, 0.25, 2.0, 10.0, 20.0, 64, 48)
    assert np.array_equal(layout.pinhole_matrix(calibration),
                          [[400, 0, 10], [0, 400, 20], [0, 0, 1]])
    disparity = np.array([[8.0, np.nan, -2.0, 0.0, 48.0]], np.float32)
    # Z = f B / (d + doffs): 100 / 10, none, none (d + doffs = 0), 100 / 2, 100 / 50
    assert np.allclose(layout.viewer_depth(disparity, calibration),
                       [[10.0, 0.0, 0.0, 50.0, 2.0]])
    confidence = np.array([0.0, 0.5, 1.0, np.nan, 1.5, 0.2], np.float32)
    assert layout.confidence_grey(confidence).tolist() == [0, 128, 255, 0, 255, 51]
    assert view_pixels(np.array([[[-3.0, 127.5, 300.0]]])).tolist() == \
        [[[0, 128, 255]]]


def test_the_cloud_stride_keeps_every_nth_row_and_column_of_the_ply_pixels():
    calibration = explicit_calibration(100.0, 0.1, 0.0, None, None, 5, 4)
    disparity = np.full((4, 5), 10.0, np.float32)
    disparity[0, 2] = np.nan
    disparity[2, 0] = 0.0
    rows, columns, depth = cloud_pixels(disparity, calibration, stride=2)
    # the grid (0, 0) (0, 2) (0, 4) (2, 0) (2, 2) (2, 4), less the two invalid pixels
    assert list(zip(rows.tolist(), columns.tolist())) == [(0, 0), (0, 4), (2, 2), (2, 4)]
    assert np.allclose(depth, 1.0)
    view = layout.PairView("a", np.zeros((4, 5, 3)), disparity, np.zeros((4, 5, 3), np.uint8),
                           "sgbm", 0.5, calibration)
    points, colours = layout.viewer_cloud(view, None, 2)
    all_points, _ = layout.viewer_cloud(view, None, 1)
    assert len(points) == 4 and len(all_points) == 18 and colours.shape == (4, 3)
    assert len(layout.viewer_cloud(view, 0.5, 1)[0]) == 0  # --max-depth 0.5 m: all 1 m away


def test_the_text_line_the_shard_names_and_the_colours_without_the_legend():
    view = layout.PairView("kitti/000001_10", None, None, None, "sgbm", 0.25)
    assert layout.log_line(view) == "kitti/000001_10: sgbm, 0.250 s"
    target = RecordingTarget("out/run.rrd", None, 4)
    assert target.for_shard(parse_shard("2/3")).path == "out/run-2-of-3.rrd"
    assert target.for_shard(None) is target and target.name == "out/run.rrd"
    stream = RecordingTarget(None, "rerun+http://127.0.0.1:9876/proxy")
    assert stream.for_shard(parse_shard("1/2")) is stream
    disparity = np.linspace(0, 20, 12, dtype=np.float32).reshape(3, 4)
    with_legend = Colouring(legend=True, color_range=(0.0, 20.0))
    colours = layout.disparity_colours(with_legend, disparity)
    assert np.array_equal(colours, Colouring(color_range=(0.0, 20.0)).image(disparity))
    assert with_legend.image(disparity).shape[0] > colours.shape[0]
    # a colour image the run drew already is reused, unless it carries the legend's bar
    drawn = with_legend.image(disparity)
    assert np.array_equal(layout.disparity_colours(with_legend, disparity, drawn), colours)
    plain = Colouring(color_range=(0.0, 20.0))
    drawn = plain.image(disparity)
    assert layout.disparity_colours(plain, disparity, drawn) is drawn


def test_paths_and_addresses_refused_before_a_run(tmp_path):
    with pytest.raises(ValueError, match="ends in .rrd"):
        check_path(str(tmp_path / "out.txt"))
    with pytest.raises(ValueError, match="does not exist"):
        check_path(str(tmp_path / "missing" / "out.rrd"))
    (tmp_path / "folder.rrd").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        check_path(str(tmp_path / "folder.rrd"))
    assert check_path(str(tmp_path / "out.rrd")) == tmp_path / "out.rrd"
    with pytest.raises(ValueError, match="looks like"):
        check_reachable("http://127.0.0.1:9876")
    with pytest.raises(OSError, match="no Rerun viewer at"):
        check_reachable(f"rerun+http://127.0.0.1:{free_port()}/proxy")


def test_a_viewer_s_address_and_a_target_checked_before_the_run(tmp_path):
    assert viewer_address("rerun+http://viewer-host/proxy") == ("viewer-host", 9876)
    assert viewer_address("rerun+http://127.0.0.1:9090/proxy") == ("127.0.0.1", 9090)
    check_target(None)
    with pytest.raises(ValueError, match="does not exist"):
        check_target(RecordingTarget(str(tmp_path / "missing" / "run.rrd")))
    with pytest.raises(OSError, match="no Rerun viewer"):
        check_target(RecordingTarget(None, f"rerun+http://127.0.0.1:{free_port()}/proxy"))


@pytest.mark.parametrize("stop, keep, kept", [
    (KeyboardInterrupt, True, True), (KeyboardInterrupt, False, False),
    (SystemExit, False, True), (ValueError, True, False)])
def test_a_recording_is_kept_or_removed_as_the_block_ends(tmp_path, stop, keep, kept):
    path = tmp_path / "run.rrd"
    with pytest.raises(stop):
        with recording_for(RecordingTarget(str(path)), keep_on_interrupt=keep) as recording:
            recording.log(0, layout.PairView("a", np.zeros((4, 6, 3)), np.ones((4, 6)),
                                             np.zeros((4, 6, 3), np.uint8), "sgbm", 0.1))
            raise stop()
    assert path.exists() == kept and recording.steps == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == (["run.rrd"] if kept else [])


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# --- each command's recording, read back ----------------------------------------------------

def test_a_pair_records_every_entity_as_its_files_hold_it(tmp_path, rerun_cli):
    out = tmp_path / "out"
    out.mkdir()
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out / "d.npy", "--depth", out / "z.npy",
                     "--points", out / "p.ply", "--confidence", out / "c.png", *GEOMETRY,
                     "--rerun", out / "run.rrd", "--rerun-stride", "1", "-q")
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""  # -q: silent, and still recorded
    assert_listed(verified(rerun_cli, out / "run.rrd"), ARCHETYPES)
    steps = recorded(out / "run.rrd")
    assert {entity: sorted(frames) for entity, frames in steps.items()} == \
        {entity: [0] for entity in ARCHETYPES}
    step = {entity: frames[0] for entity, frames in steps.items()}
    depth = np.load(out / "z.npy")
    assert np.array_equal(image_of(step[layout.DEPTH], "DepthImage"),
                          np.nan_to_num(depth, nan=0.0))
    assert point_count(step[layout.POINTS]) == ply_count(out / "p.ply")
    assert np.array_equal(image_of(step[layout.DISPARITY]), rgb(out / "d_color.png"))
    assert np.array_equal(image_of(step[layout.LEFT_VIEW]), rgb(SAMPLE_LEFT))
    confidence = cv2.imread(str(out / "c.png"), cv2.IMREAD_UNCHANGED) / 65535
    assert np.abs(image_of(step[layout.CONFIDENCE]) - confidence * 255).max() <= 0.51
    pinhole = np.asarray(step[layout.CAMERA]["Pinhole:image_from_camera"][0].values)
    assert pinhole[0] == 500 and pinhole[4] == 500  # column-major K: f, then f
    assert step[layout.CAMERA]["Pinhole:resolution"][0].as_py() == [640, 480]
    assert step[layout.LOG]["TextLog:text"][0].as_py().startswith("desk_left: sgbm")
    assert 0 < step[layout.SECONDS]["Scalars:scalars"][0].as_py() < 60
    assert (out / "run.rrd").stat().st_mode & 0o777 == 0o666 & ~current_umask()


def test_the_default_stride_keeps_a_sixteenth_of_the_cloud_and_umask_is_kept(tmp_path):
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.npy", "--points",
                     tmp_path / "p.ply", *GEOMETRY, *FAST, "--rerun", tmp_path / "run.rrd",
                     "-q", preexec_fn=lambda: os.umask(0o027))
    assert result.returncode == 0, result.stderr
    disparity = np.load(tmp_path / "d.npy")
    calibration = explicit_calibration(500.0, 0.1, 0.0, None, None, 640, 480)
    strided = len(cloud_pixels(disparity, calibration, stride=layout.DEFAULT_CLOUD_STRIDE)[0])
    step = recorded(tmp_path / "run.rrd")[layout.POINTS][0]
    assert point_count(step) == strided
    assert ply_count(tmp_path / "p.ply") == len(cloud_pixels(disparity, calibration)[0])
    assert 14 * strided < ply_count(tmp_path / "p.ply") < 18 * strided
    assert oct((tmp_path / "run.rrd").stat().st_mode & 0o777) == "0o640"


def pair_folder(root, count):
    """`count` pairs NAME_left.png / NAME_right.png of the sample, each panned 4 px more."""
    root.mkdir()
    left, right = (cv2.resize(cv2.imread(str(p)), SIZE) for p in (SAMPLE_LEFT, SAMPLE_RIGHT))
    for index in range(count):
        cv2.imwrite(str(root / f"p{index}_left.png"), np.roll(left, 4 * index, axis=1))
        cv2.imwrite(str(root / f"p{index}_right.png"), np.roll(right, 4 * index, axis=1))
    return root


def test_a_batch_records_one_step_per_pair_and_a_shard_a_file_of_its_own(tmp_path, rerun_cli):
    folder = pair_folder(tmp_path / "in", 3)
    result = command("batch", folder, "-o", tmp_path / "out", "--depth", "--points",
                     *GEOMETRY, *FAST, "--rerun", tmp_path / "run.rrd", "--rerun-stride", "1",
                     "-q")
    assert result.returncode == 0, result.stderr
    assert_listed(verified(rerun_cli, tmp_path / "run.rrd"),
                  set(ARCHETYPES) - {layout.CONFIDENCE})
    steps = recorded(tmp_path / "run.rrd")
    assert sorted(steps[layout.DEPTH]) == [0, 1, 2] == sorted(steps[layout.POINTS])
    for frame in range(3):
        name = f"p{frame}"
        assert steps[layout.LOG][frame]["TextLog:text"][0].as_py().startswith(f"{name}: ")
        assert point_count(steps[layout.POINTS][frame]) == \
            ply_count(tmp_path / "out" / f"{name}.ply")
        png = read_kitti_png(tmp_path / "out" / f"{name}_depth.png")  # Z * 256, 0 = none
        depth = image_of(steps[layout.DEPTH][frame], "DepthImage")
        assert np.array_equal(depth > 0, png > 0)
        assert np.abs(depth - png)[png > 0].max() <= 1 / 512 + 1e-4
    for shard in ("1/2", "2/2"):
        again = command("batch", folder, "-o", tmp_path / "sharded", "--shard", shard, *FAST,
                        "--rerun", tmp_path / "run.rrd", "-q")
        assert again.returncode == 0, again.stderr
    frames = [sorted(recorded(tmp_path / f"run-{k}-of-2.rrd")[layout.DISPARITY])
              for k in (1, 2)]
    assert sorted(frames[0] + frames[1]) == [0, 1, 2] and frames[0] and frames[1]


def test_ctrl_c_in_a_batch_keeps_the_steps_of_the_pairs_done(tmp_path, monkeypatch, rerun_cli):
    from click.testing import CliRunner

    from stereo_cli.cli import main
    from stereo_cli.methods import sgbm

    folder = pair_folder(tmp_path / "in", 4)
    calls, real = [], sgbm.ClassicalMethod.predict

    def interrupted_on_the_third(self, left, right, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, left, right, *args, **kwargs)
    monkeypatch.setattr(sgbm.ClassicalMethod, "predict", interrupted_on_the_third)
    result = CliRunner().invoke(main, ["batch", str(folder), "-o", str(tmp_path / "out"),
                                       *FAST, "--rerun", str(tmp_path / "run.rrd"), "-q"])
    assert result.exit_code == 130, result.output
    verified(rerun_cli, tmp_path / "run.rrd")
    assert sorted(recorded(tmp_path / "run.rrd")[layout.DISPARITY]) == [0, 1]


def sbs_video(path, count):
    left, right = (cv2.resize(cv2.imread(str(p)), SIZE) for p in (SAMPLE_LEFT, SAMPLE_RIGHT))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10,
                             (2 * SIZE[0], SIZE[1]))
    for index in range(count):
        writer.write(cv2.hconcat([np.roll(left, 3 * index, axis=1),
                                  np.roll(right, 3 * index, axis=1)]))
    writer.release()
    return path


def test_a_video_records_each_frame_with_the_depth_its_frames_hold(tmp_path, rerun_cli):
    video = sbs_video(tmp_path / "in.avi", 4)
    result = command("video", video, "--sbs", "-o", tmp_path / "d.avi", "--frames",
                     tmp_path / "frames", "--depth", *GEOMETRY, *FAST, "--every", "2",
                     "--rerun", tmp_path / "run.rrd", "-q")
    assert result.returncode == 0, result.stderr
    assert_listed(verified(rerun_cli, tmp_path / "run.rrd"),
                  set(ARCHETYPES) - {layout.CONFIDENCE})
    steps = recorded(tmp_path / "run.rrd")
    assert sorted(steps[layout.DEPTH]) == [0, 2] == sorted(steps[layout.LEFT_VIEW])
    for frame in (0, 2):
        png = read_kitti_png(tmp_path / "frames" / f"{frame:06d}_depth.png")
        depth = image_of(steps[layout.DEPTH][frame], "DepthImage")
        assert np.abs(depth - png)[png > 0].max() <= 1 / 512 + 1e-4


def test_ctrl_c_leaves_a_valid_recording_of_every_frame_done(tmp_path, rerun_cli):
    video = sbs_video(tmp_path / "in.avi", 80)

    returncode, stderr = interrupted_video([video, "--sbs", "-o", tmp_path / "d.avi", *FAST,
                                            "--rerun", tmp_path / "run.rrd", "-q"],
                                           tmp_path / "frames", 3)
    assert returncode == 130, stderr
    assert f"(and {tmp_path / 'run.rrd'} their steps)" in stderr
    verified(rerun_cli, tmp_path / "run.rrd")
    frames = sorted(recorded(tmp_path / "run.rrd")[layout.DISPARITY])
    done = len(list((tmp_path / "frames").glob("0*.png")))
    # the signal may fall between a frame's PNG and its step: one PNG more, then
    assert frames == list(range(len(frames))) and len(frames) in (done, done - 1)
    assert 2 <= len(frames) < 80
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_bag_records_its_pairs_on_the_stamp_timeline_too(tmp_path, rerun_cli):
    scene = BagScene(sample_views(3, SIZE), cameras=rectified_cameras(SIZE))
    source = write_bag(tmp_path / "in.bag", scene)
    result = command("bag", source, "-o", tmp_path / "out.bag", *FAST, "--confidence",
                     "--rerun", tmp_path / "run.rrd", "--rerun-stride", "1", "-q")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith(f", {tmp_path / 'run.rrd'}")
    assert_listed(verified(rerun_cli, tmp_path / "run.rrd"), ARCHETYPES)
    steps = recorded(tmp_path / "run.rrd")
    assert sorted(steps[layout.POINTS]) == [0, 1, 2]
    assert [steps[layout.DEPTH][frame]["stamp"] for frame in range(3)] == scene.stamps
    pinhole = np.asarray(steps[layout.CAMERA][0]["Pinhole:image_from_camera"][0].values)
    # the CameraInfo's K (rectified_cameras: f 500, the principal point at the middle)
    assert pinhole[0] == 500 and list(pinhole[6:8]) == [SIZE[0] / 2, SIZE[1] / 2]


def test_streaming_to_a_running_viewer(tmp_path, rerun_cli):
    port = free_port()
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "config")}
    subprocess.run([RERUN, "analytics", "disable"], env=env, check=True, capture_output=True)
    server = subprocess.Popen([RERUN, "--port", str(port), "--save", tmp_path / "live.rrd"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), 1).close()
                break
            except OSError:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", *FAST,
                         "--rerun-connect", f"rerun+http://127.0.0.1:{port}/proxy")
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip().endswith(f"rerun+http://127.0.0.1:{port}/proxy")
        time.sleep(1)
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:  # a busy machine: fail, but leave no viewer behind
            server.kill()
            server.wait()
            raise
    # the viewer's own file, stopped by Ctrl-C, has no footer for `rrd verify`: print it
    listing = rerun_cli("rrd", "print", tmp_path / "live.rrd")
    assert listing.returncode == 0, listing.stderr
    assert_listed(listing.stdout, [layout.LEFT_VIEW, layout.DISPARITY, layout.LOG])
    assert sorted(recorded(tmp_path / "live.rrd")[layout.DISPARITY]) == [0]


# --- bad input ------------------------------------------------------------------------------

def test_without_the_extra_the_option_says_how_to_install_it(tmp_path):
    hidden = tmp_path / "hidden" / "rerun"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text("raise ImportError('rerun-sdk is not installed')\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "hidden")}
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", *FAST, "--rerun",
                     tmp_path / "run.rrd", env=env)
    assert_one_line_failure(result, "--rerun and --rerun-connect need rerun-sdk: pip install "
                                    "'stereo-disp[viewer]'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hidden"]


@pytest.mark.parametrize("args, message", [
    (["--rerun", "{tmp}/missing/run.rrd"], "output folder {tmp}/missing does not exist"),
    (["--rerun", "{tmp}/run.txt"], "a Rerun recording ends in .rrd"),
    (["--rerun", "{tmp}/run.rrd", "--rerun-connect"], "give one of them"),
    (["--rerun-connect", "rerun+http://127.0.0.1:{port}/proxy"], "no Rerun viewer at"),
    (["--rerun", "{tmp}/run.rrd", "--rerun-stride", "0"], "--rerun-stride"),
])
def test_bad_targets_get_one_line_and_nothing_is_written(tmp_path, args, message):
    port = free_port()
    fill = {"tmp": tmp_path, "port": port}
    for commands in ([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png"],
                     ["video", sbs_video(tmp_path / "in.avi", 2), "--sbs", "-o",
                      tmp_path / "d.avi"]):
        result = command(*commands, *FAST, *(a.format(**fill) for a in args))
        assert result.returncode != 0 and message.format(**fill) in result.stderr, \
            result.stderr
        assert "Traceback" not in result.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["in.avi"]


def test_ray_is_refused_and_a_read_only_folder_leaves_nothing(tmp_path, mount_point):
    folder = pair_folder(tmp_path / "in", 1)
    result = command("batch", folder, "-o", tmp_path / "out", "--ray", *FAST, "--rerun",
                     tmp_path / "run.rrd")
    assert_one_line_failure(result, "--rerun records in this process: leave out --ray")
    read_only = mount_point("ro,size=1m")
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", *FAST, "--rerun",
                     read_only / "run.rrd")
    assert_one_line_failure(result, f"{read_only / 'run.rrd'}: Read-only file system")
    assert list(read_only.iterdir()) == [] and not (tmp_path / "d.png").exists()
    # the recording open, the pair run, then its disparity cannot be written: no recording
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", read_only / "d.png", *FAST, "--rerun",
                     tmp_path / "run.rrd")
    assert_one_line_failure(result, f"{read_only / 'd.png'}: Read-only file system")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "mnt"]
