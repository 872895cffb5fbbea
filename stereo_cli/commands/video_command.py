"""`stereo-disp video INPUT [RIGHT_INPUT] -o OUT.mp4`: the disparity of every frame of a
stereo video, as a colour video and, with --frames DIR, a KITTI 16-bit PNG per frame."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import click
import numpy as np

from stereo_cli.cameras import Camera
from stereo_cli.cameras.calibration import disparity_to_depth
from stereo_cli.cameras.video import StereoVideo, VideoOutput, check_video_output
from stereo_cli.colormap import Colouring, robust_range
from stereo_cli.commands.common import (counting_bar, finished_or_kept, friendly_errors,
                                        pair_run_options, signals_deferred)
from stereo_cli.commands.grouping import request_group
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.options import CameraOptions, OutputOptions
from stereo_cli.runs.outputs import Calibrations, depth_labels
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_kitti_png, write_depth, write_disparity
from stereo_cli.viewer.layout import PairView, disparity_colours
from stereo_cli.viewer.recording import check_target, recording_for


@dataclass(frozen=True)
class VideoRequest:
    """The video command's own arguments: the video (or two), the output video, the frames
    to run and the per-frame files."""
    input_path: str
    right_path: str | None
    output: str
    frames_dir: str | None
    every: int
    start: int
    end: int | None
    overwrite: bool
    write_depth_too: bool


@click.command("video")
@click.argument("input_path", metavar="INPUT", type=click.Path())
@click.argument("right_path", metavar="[RIGHT_INPUT]", type=click.Path(), required=False)
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="The colour disparity video: .mp4 (MPEG-4) or .avi (Motion JPEG).")
@click.option("--frames", "frames_dir", type=click.Path(file_okay=False),
              help="Also write each frame's disparity, DIR/NNNNNN.png (KITTI 16-bit, NNNNNN = "
                   "the frame's index); frames already there are read back, not run again.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Run every Nth frame (the output video's rate is the input's / N).")
@click.option("--start", type=click.IntRange(min=0), default=0, show_default=True,
              help="First frame to run (an index from 0).")
@click.option("--end", type=click.IntRange(min=1),
              help="Stop before this frame index (default: the video's end).")
@click.option("--overwrite", is_flag=True, help="Run again the frames that --frames DIR holds.")
@click.option("--depth", "write_depth_too", is_flag=True,
              help="Also write DIR/NNNNNN_depth.png (16-bit Z*256, 0 = invalid) per frame; "
                   "needs --frames and a calibration (--calib, --focal/--baseline or "
                   "--rectify).")
@pair_run_options(quiet_help="No progress bar; only the summary.", write_rectified=False,
                  photos=False)
@friendly_errors
@request_group(VideoRequest)
def video_command(request: VideoRequest, camera: CameraOptions, outputs: OutputOptions,
                  model_options: ModelOptions):
    """Disparity of a stereo video: one video whose frames hold both views (--sbs,
    --top-bottom), or two synchronised videos INPUT (left) and RIGHT_INPUT.

    The colour video has one colour scale for every frame: --color-range, else 0 to
    --max-disp, else 0 to the first frame's 99th percentile.  Ctrl-C keeps the frames done so far: a
    playable video of them, and every --frames PNG whole (run again to go on).
    """
    run_video(request, camera, outputs, model_options)


def run_video(request: VideoRequest, camera_options: CameraOptions, outputs: OutputOptions,
              model_options: ModelOptions) -> None:
    """The video command's work: check the inputs and outputs, then run the frames in order,
    the next one read while one runs; print one summary line."""
    input_path, right_path, frames_dir = request.input_path, request.right_path, \
        request.frames_dir
    start, end, every, write_depth_too = request.start, request.end, request.every, \
        request.write_depth_too
    layout = camera_options.frame_layout
    if right_path and layout:
        raise InputError(f"two videos are the two views: --{layout} is for one video whose "
                         "frames hold both")
    if not right_path and not layout:
        raise click.UsageError("Missing argument 'RIGHT_INPUT' (or --sbs / --top-bottom for "
                               "one video whose frames hold both views).",
                               click.get_current_context())
    if write_depth_too and not frames_dir:
        raise InputError("--depth writes DIR/NNNNNN_depth.png per frame: give --frames DIR")
    output = Path(request.output)
    check_video_output(output)
    check_target(outputs.recording)
    camera = camera_options.camera()
    calibrations = camera_options.calibrations(camera, needed=write_depth_too)
    video = StereoVideo(input_path, right_path)
    try:
        frames = range(start, min(end or video.info.frame_count, video.info.frame_count), every)
        if not frames:
            raise InputError(f"{input_path}: no frame from {start} to {end or 'the end'} (the "
                             f"video has {video.info.frame_count})")
        views = check_views(camera, calibrations, video.info, str(input_path),
                            write_depth_too or outputs.recording is not None)
        model = model_options.load(pairs=len(frames))
        model.check_pair(*views)  # a frame size the method takes, before anything is written
        folder = Path(frames_dir) if frames_dir else None
        if folder:
            folder.mkdir(parents=True, exist_ok=True)
        with recording_for(outputs.recording, outputs.max_depth_m) as recording:
            sink = VideoOutput(output, video.info.fps / every)
            run = FrameRun(camera, calibrations, model_options, model, folder,
                           request.overwrite, write_depth_too, outputs.max_depth_m,
                           str(input_path), outputs.colouring)
            run.recording, run.method = recording, model.describe()
            started = time.perf_counter()
            run_all_frames(video.frames(start, end, every), run, sink, len(frames), outputs,
                           output)
    finally:
        video.close()
    seconds = time.perf_counter() - started
    ran = run.done - run.read_back
    rate = f", {ran / seconds:.2f} frames/s" if ran and seconds > 0 else ""
    read_back = f" ({run.read_back} read back from {folder})" if run.read_back else ""
    recorded = f", {outputs.recording.name}" if outputs.recording else ""
    click.echo(f"{Path(input_path).name}: {run.done} frames{read_back}{rate}  "
               f"[{model.describe()}]  -> {output}" + (f", {folder}/" if folder else "")
               + recorded)


def run_all_frames(frames, run: FrameRun, sink: VideoOutput, count: int,
                   outputs: OutputOptions, output: Path) -> None:
    """run_frames into `sink`, finished whole; interrupted (Ctrl-C, SIGTERM), the video of
    the frames done so far kept playable, one line said, and the exit 130 / 143."""
    def interrupted_line(kept: bool) -> str:
        where = f"; {output} holds them" if kept else ""
        recorded = f" (and {outputs.recording.name} their steps)" if run.recording else ""
        return (f"interrupted after {sink.frames_written} of {count} frames, each written "
                f"whole{where}{recorded}")
    with finished_or_kept(sink, interrupted_line):
        run_frames(frames, run, sink, count, outputs.quiet)


def check_views(camera: Camera, calibrations: Calibrations, info, name: str,
                depth: bool) -> tuple[np.ndarray, np.ndarray]:
    """Before the model is loaded and anything is written: the frames split into two views,
    the rig's calibration for their size, and the calibration for their size where depth
    (`depth`: --depth, or a recording's) takes it.  Returns a blank pair of the views'
    size."""
    frame = np.zeros((info.height, info.width, 3), np.float32)
    left, right = camera.views(frame, None if camera.frame_layout else frame, name=name)
    if depth:
        calibrations.for_pair("video", left.shape[1], left.shape[0])
    return left, right


class FrameRun:
    """One video run's frames, each to its disparity (run, or read back from --frames DIR)
    and its colour frame on the run's one colour scale."""

    def __init__(self, camera: Camera, calibrations: Calibrations, options, model,
                 folder: Path | None, overwrite: bool, depth: bool, max_depth_m, name: str,
                 colouring: Colouring = Colouring()):
        self.camera, self.calibrations, self.options, self.model = \
            camera, calibrations, options, model
        self.folder, self.overwrite, self.depth, self.name = folder, overwrite, depth, name
        # one scale for every frame: --color-range, else 0..--max-disp, else (on the first
        # frame) that frame's robust range
        scale = colouring.color_range or ((0.0, options.max_disp) if options.max_disp else None)
        self.colouring = replace(colouring, color_range=scale)
        self.depth_of = None  # the legend's depth labels, made on the first frame
        self.done = self.read_back = 0
        self.recording, self.method = None, ""  # where each frame is recorded (--rerun)

    def disparity(self, index: int, left: np.ndarray, right: np.ndarray | None) -> tuple:
        """(the frame's disparity (H, W) float32 px, its rectified left view, the seconds
        the method took), the disparity written to --frames DIR (depth first, the disparity
        last: a frame counts as done once its PNG exists)."""
        path = self.folder / f"{index:06d}.png" if self.folder else None
        name = f"{self.name} frame {index}"
        if path and path.exists() and not self.overwrite:
            self.read_back += 1
            left = self.camera.views(left, right, name=name)[0] if self.recording else left
            return read_kitti_png(path), left, 0.0
        left, right = self.camera.views(left, right, name=name)
        started = time.perf_counter()
        disparity = self.options.estimate(self.model, left, right)[0]  # --min-confidence
        seconds = time.perf_counter() - started
        if path:
            if self.depth:
                calibration = self.calibrations.for_pair(path.stem, left.shape[1],
                                                         left.shape[0])
                write_depth(self.folder / f"{index:06d}_depth.png",
                            disparity_to_depth(disparity, calibration))
            write_disparity(path, disparity, "png")
        return disparity, left, seconds

    def record(self, index: int, left: np.ndarray, disparity: np.ndarray, seconds: float,
               colour: np.ndarray) -> None:
        """The frame as one step of the recording (where the run records); `colour`: its
        colour frame, the viewer's colours too unless it carries a legend."""
        if self.recording is None:
            return
        calibration = self.calibrations.for_pair("video", disparity.shape[1],
                                                 disparity.shape[0])
        self.recording.log(index, PairView(
            f"frame {index}", left, disparity,
            disparity_colours(self.colouring, disparity, colour), self.method, seconds,
            calibration))

    def colour(self, disparity: np.ndarray) -> np.ndarray:
        """The colour frame (H, W, 3) uint8 RGB on one scale for every frame: --color-range,
        else 0..--max-disp, else the first frame's robust range."""
        if self.colouring.color_range is None:
            self.colouring = replace(self.colouring, color_range=robust_range(disparity))
        if self.depth and self.colouring.legend and self.depth_of is None:
            self.depth_of = depth_labels(self.calibrations.for_pair(
                "video", disparity.shape[1], disparity.shape[0]))
        return self.colouring.image(disparity, self.depth_of)


def run_frames(frames, run: FrameRun, sink: VideoOutput, count: int, quiet: bool) -> None:
    """Every frame of `frames` through `run` into `sink`, the next frame decoded while one
    runs; a progress bar with frames per second."""
    # one frame is decoded ahead at a time: a larger pool would read frames out of order
    with ThreadPoolExecutor(max_workers=1) as reader, \
            counting_bar("frames", quiet, count, lambda: run.done, "frames") as bar:
        pending = reader.submit(next, frames, None)
        while True:
            item = pending.result()
            if item is None:
                break
            pending = reader.submit(next, frames, None)
            disparity, left, seconds = run.disparity(*item)
            colour = run.colour(disparity)
            with signals_deferred():  # the video's frames, their count and steps stay one
                sink.write(colour)
                run.record(item[0], left, disparity, seconds, colour)
            run.done += 1
            bar.update(1, run.done)
