"""`stereo-disp video`: videos written by OpenCV here, read back after the command; resuming,
Ctrl-C, and each bad input's one line."""
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli.cli import main
from stereo_cli.io.files import read_kitti_png
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT

EXE = shutil.which("stereo-disp")


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def views(index: int, size=None):
    """The sample pair shifted by 3 px per frame (a camera panning), optionally resized."""
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    if size:
        left, right = cv2.resize(left, size), cv2.resize(right, size)
    return np.roll(left, 3 * index, axis=1), np.roll(right, 3 * index, axis=1)


def write_video(path, frames, width_height=None):
    width, height = width_height or frames[0].shape[1::-1]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (width, height))
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def sbs_video(path, count, size=None):
    return write_video(path, [cv2.hconcat(views(i, size)) for i in range(count)])


def decoded(path):
    """Every frame of a video as OpenCV decodes it (BGR uint8)."""
    capture, frames = cv2.VideoCapture(str(path)), []
    while True:
        ok, frame = capture.read()
        if not ok:
            return frames
        frames.append(frame)


def rig_for(path, size):
    """An OpenCV rig file (no distortion, R = I) stating frames of `size`."""
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("imageSize", np.array(size, np.float64))
    k = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    for name, value in (("K1", k), ("D1", np.zeros(5)), ("K2", k), ("D2", np.zeros(5)),
                        ("R", np.eye(3)), ("T", np.array([-0.1, 0.0, 0.0]))):
        storage.write(name, value)
    storage.release()
    return path


def files_under(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def test_one_output_frame_per_input_frame_and_each_frame_as_the_pair_command_runs(tmp_path):
    video = sbs_video(tmp_path / "in.avi", 4)
    result = run(["video", video, "--sbs", "-o", tmp_path / "out.mp4", "--frames",
                  tmp_path / "frames", "-q"])
    assert result.exit_code == 0, result.output
    assert "in.avi: 4 frames" in result.output
    out = decoded(tmp_path / "out.mp4")
    assert len(out) == 4 and out[0].shape == (*cv2.imread(str(SAMPLE_LEFT)).shape[:2], 3)
    assert files_under(tmp_path / "frames") == [f"{i:06d}.png" for i in range(4)]
    # frame 2 as decoded, through the pair command: the same disparity PNG
    cv2.imwrite(str(tmp_path / "frame2.png"), decoded(video)[2])
    assert run([tmp_path / "frame2.png", "--sbs", "-o", tmp_path / "f2.png", "-q"]).exit_code == 0
    assert (tmp_path / "f2.png").read_bytes() == (tmp_path / "frames/000002.png").read_bytes()


def test_a_video_of_one_frame_gives_one_frame(tmp_path):
    video = sbs_video(tmp_path / "one.avi", 1, size=(160, 120))
    result = run(["video", video, "--sbs", "-o", tmp_path / "out.mp4", "-q"])
    assert result.exit_code == 0, result.output
    assert len(decoded(tmp_path / "out.mp4")) == 1


def test_end_1_runs_the_first_frame_into_a_new_nested_frames_folder(tmp_path):
    video = sbs_video(tmp_path / "three.avi", 3, size=(160, 120))
    frames = tmp_path / "not" / "yet" / "frames"
    result = run(["video", video, "--sbs", "--end", "1", "-o", tmp_path / "out.mp4",
                  "--frames", frames, "-q"])
    assert result.exit_code == 0, result.output
    assert len(decoded(tmp_path / "out.mp4")) == 1
    assert files_under(frames) == ["000000.png"]


def test_two_videos_every_start_end_and_resuming(tmp_path):
    lefts, rights = zip(*(views(i) for i in range(6)))
    left, right = write_video(tmp_path / "l.avi", lefts), write_video(tmp_path / "r.avi", rights)
    frames = tmp_path / "frames"
    first = run(["video", left, right, "-o", tmp_path / "out.avi", "--frames", frames,
                 "--every", "2", "--start", "1", "--end", "5", "-q"])
    assert first.exit_code == 0, first.output
    assert files_under(frames) == ["000001.png", "000003.png"]
    assert len(decoded(tmp_path / "out.avi")) == 2
    assert cv2.VideoCapture(str(tmp_path / "out.avi")).get(cv2.CAP_PROP_FPS) == 5
    kept = (frames / "000001.png").stat().st_mtime_ns
    (frames / "000003.png").unlink()
    again = run(["video", left, right, "-o", tmp_path / "out.avi", "--frames", frames,
                 "--every", "2", "--start", "1", "--end", "5", "-q"])
    assert again.exit_code == 0 and "2 frames (1 read back from" in again.output
    assert (frames / "000001.png").stat().st_mtime_ns == kept and (frames / "000003.png").is_file()
    assert len(decoded(tmp_path / "out.avi")) == 2


def test_depth_per_frame_from_an_explicit_calibration(tmp_path):
    video = sbs_video(tmp_path / "in.avi", 2)
    result = run(["video", video, "--sbs", "-o", tmp_path / "out.mp4", "--frames",
                  tmp_path / "frames", "--depth", "--focal", "500", "--baseline", "0.1", "-q"])
    assert result.exit_code == 0, result.output
    disparity = read_kitti_png(tmp_path / "frames/000001.png")
    depth = cv2.imread(str(tmp_path / "frames/000001_depth.png"), cv2.IMREAD_UNCHANGED) / 256.0
    valid = (disparity > 5) & (depth > 0)
    assert valid.mean() > 0.5
    assert np.allclose(depth[valid], 50.0 / disparity[valid], rtol=0.01, atol=1 / 256)


def interrupted_video(args, frames_dir, frames_first: int) -> tuple[int, str]:
    """(exit code, stderr) of `stereo-disp video ARGS --frames FRAMES_DIR` sent Ctrl-C once
    FRAMES_DIR holds `frames_first` frames."""
    def to_the_default():  # a suite started in the background hands children SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    process = subprocess.Popen([EXE, "video", *args, "--frames", frames_dir],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=to_the_default)
    deadline = time.monotonic() + 120
    while len(list(Path(frames_dir).glob("0*.png"))) < frames_first:
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    return process.returncode, stderr


def test_ctrl_c_leaves_whole_frames_and_a_playable_video(tmp_path):
    video = sbs_video(tmp_path / "in.avi", 60, size=(640, 480))
    out = tmp_path / "out"
    out.mkdir()
    returncode, stderr = interrupted_video([video, "--sbs", "-o", out / "d.mp4", "-q",
                                            "--threads", "1"], out / "frames", 2)
    assert returncode == 130
    done = sorted((out / "frames").glob("0*.png"))
    in_video = len(decoded(out / "d.mp4"))
    assert stderr.strip().splitlines() == [
        f"interrupted after {in_video} of 60 frames, each written whole; {out / 'd.mp4'} "
        "holds them"]
    # the signal may fall between a frame's PNG and its video frame: one more PNG, then
    assert 2 <= len(done) < 60 and in_video in (len(done), len(done) - 1)
    assert not any(name.startswith(".") or "/." in name for name in files_under(out))
    for path in done:
        assert read_kitti_png(path).shape == (480, 640)


DEFERRED_SIGNALS = """
import os, signal, time
from stereo_cli.commands.common import Terminated, raise_terminated, signals_deferred

signal.signal(signal.SIGINT, signal.default_int_handler)  # the handlers a command runs with
signal.signal(signal.SIGTERM, raise_terminated)
for number, raised in ((signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, Terminated)):
    finished = []
    try:
        with signals_deferred():
            os.kill(os.getpid(), number)
            time.sleep(0.01)  # Python runs a handler between statements: here, were it on
            finished += ["write", "count"]
    except raised:
        print(number.name, *finished, "then", raised.__name__)
print(signal.getsignal(signal.SIGINT) is signal.default_int_handler,
      signal.getsignal(signal.SIGTERM) is raise_terminated)
"""


def test_a_signal_inside_a_deferred_block_takes_effect_at_its_end():
    # in a process of its own: late in the suite, with the engines' thread pools of earlier
    # tests alive, a real signal sent to the suite's own process crashes it
    result = subprocess.run([sys.executable, "-c", DEFERRED_SIGNALS], capture_output=True,
                            text=True, cwd=REPO, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["SIGINT write count then KeyboardInterrupt",
                                          "SIGTERM write count then Terminated",
                                          "True True"]


@pytest.mark.parametrize("case, message", [
    ("not a video", "not a video OpenCV can open"),
    ("empty", "not a video OpenCV can open (no frames)"),
    ("one row", "image is 64x1; the model needs at least 16x16"),
    ("lengths", "has 3 frames"),
    ("sizes", "two views must have one size"),
    ("suffix", "the video goes to .mp4 or .avi"),
    ("depth", "give --frames DIR"),
    ("start", "no frame from 7"),
    ("rig", "is for 320x240 frames, these are 640x480"),
])
def test_bad_videos_are_one_line_and_write_nothing(tmp_path, case, message):
    inputs = tmp_path / "in"
    inputs.mkdir()
    left, right = views(0)
    three = write_video(inputs / "three.avi", [left] * 3)
    output = tmp_path / "out" / "d.mp4"
    output.parent.mkdir()
    args = {
        "not a video": [SAMPLE_LEFT, "--sbs"],
        "empty": [write_video(inputs / "empty.avi", [], (1280, 480)), "--sbs"],
        "one row": [write_video(inputs / "row.avi", [np.full((1, 128, 3), 90, np.uint8)] * 3),
                    "--sbs"],
        "lengths": [three, write_video(inputs / "four.avi", [right] * 4)],
        "sizes": [three, write_video(inputs / "small.avi", [cv2.resize(right, (64, 48))] * 3)],
        "suffix": [three, "--sbs"],
        "depth": [three, "--sbs", "--depth", "--focal", "500", "--baseline", "0.1"],
        "start": [three, "--sbs", "--start", "7"],
        "rig": [write_video(inputs / "sbs.avi", [cv2.hconcat([left, right])] * 2), "--sbs",
                "--rectify", rig_for(inputs / "rig.yml", (320, 240))],
    }[case]
    if case == "suffix":
        output = output.with_suffix(".mkv")
    result = run(["video", *args, "-o", output, "--frames", tmp_path / "out" / "frames"]
                 if case != "depth" else ["video", *args, "-o", output])
    assert result.exit_code == 1 and message in result.output, result.output
    assert len(result.output.splitlines()) == 1
    assert list((tmp_path / "out").iterdir()) == []  # not even the --frames folder


def test_the_colour_range_wins_over_max_disp_and_holds_for_every_frame():
    import numpy as np

    from stereo_cli.cameras import Camera
    from stereo_cli.colormap import Colouring, colorize
    from stereo_cli.commands.video_command import FrameRun
    from stereo_cli.methods.options import ModelOptions
    from stereo_cli.runs.outputs import Calibrations

    def frame_run(options, colouring):
        return FrameRun(Camera(), Calibrations(None, {}), options, None, None, False, False,
                        None, "v", colouring)

    first, later = np.full((4, 4), 10.0, np.float32), np.full((4, 4), 40.0, np.float32)
    given = frame_run(ModelOptions(max_disp=30.0), Colouring(color_range=(0.0, 10.0)))
    np.testing.assert_array_equal(given.colour(first), colorize(first, "turbo", (0.0, 10.0)))
    by_max_disp = frame_run(ModelOptions(max_disp=30.0), Colouring())
    np.testing.assert_array_equal(by_max_disp.colour(first), colorize(first, "turbo", (0, 30)))
    own = frame_run(ModelOptions(), Colouring())
    ramp = np.linspace(0, 20, 16, dtype=np.float32).reshape(4, 4)
    scale = (0.0, float(np.percentile(ramp, 99)))
    own.colour(ramp)  # the first frame fixes the scale for the rest
    np.testing.assert_array_equal(own.colour(later), colorize(later, "turbo", scale))
