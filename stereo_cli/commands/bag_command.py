"""`stereo-disp bag INPUT -o OUTPUT`: every stereo pair of a ROS 1 or ROS 2 bag to a bag of
DisparityImage, PointCloud2 and the rest (stereo_cli/ros), as stereo_image_proc would publish
them, without a ROS install."""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import click

from stereo_cli.cameras import AUTO
from stereo_cli.colormap import Colouring

from stereo_cli.commands.camera_group import two_view_camera_options
from stereo_cli.commands.common import (counting_bar, finished_or_kept, friendly_errors,
                                        model_options, output_options, signals_deferred)
from stereo_cli.commands.grouping import request_group
from stereo_cli.errors import InputError
from stereo_cli.io.files import write_disparity
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.options import CameraOptions, OutputOptions
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.viewer.layout import PairView, disparity_colours
from stereo_cli.viewer.recording import check_target, recording_for

SGBM_STEP_PX = 1 / 16  # OpenCV SGBM's disparities are 1/16 px apart
NETWORK_STEP_PX = 1 / 256  # the network's are continuous: KITTI PNG's step


@dataclass(frozen=True)
class BagRequest:
    """The bag command's own arguments: the bags, the topics and how their images pair, what
    each pair writes besides its disparity, and which pairs run."""
    input_path: str
    output: str
    left: str | None
    right: str | None
    left_info: str | None
    right_info: str | None
    slop_s: float
    storage: str | None
    write_depth_too: bool
    confidence: bool
    copy_input: bool
    frames_dir: str | None
    every: int
    start_s: float
    end_s: float | None
    overwrite: bool


@click.command("bag")
@click.argument("input_path", metavar="INPUT", type=click.Path())
@click.option("-o", "--output", type=click.Path(), required=True,
              help="The output bag: NAME.bag is ROS 1, anything else a ROS 2 bag folder.")
@click.option("--left", help="The left image topic (default: the one pair of image topics "
                             "named alike but for left/right).")
@click.option("--right", help="The right image topic.")
@click.option("--left-info", help="The left CameraInfo topic (default: camera_info beside "
                                  "the image topic, as image_transport finds it).")
@click.option("--right-info", help="The right CameraInfo topic.")
@click.option("--slop", "slop_s", type=click.FloatRange(min=0), default=0.0,
              show_default=True,
              help="Pair left and right images whose stamps are up to this many seconds "
                   "apart (each with its nearest); 0 pairs equal stamps only.")
@click.option("--storage", type=click.Choice(["sqlite3", "mcap"]),
              help="A ROS 2 output's storage (default: the input's; sqlite3 for a ROS 1 "
                   "input).")
@click.option("--depth", "write_depth_too", is_flag=True,
              help="Also write <ns>/depth/image (32FC1, metres) and its camera_info.")
@click.option("--confidence", is_flag=True,
              help="Also write <ns>/confidence/image (32FC1, 0..1, higher = more reliable).")
@click.option("--copy-input", is_flag=True,
              help="Copy the input's messages (from the first pair to the last) too.")
@click.option("--frames", "frames_dir", type=click.Path(file_okay=False),
              help="Also write each pair's disparity as DIR/STAMP.png (KITTI 16-bit; STAMP: "
                   "the left image's header stamp in nanoseconds).")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Run every Nth pair.")
@click.option("--start", "start_s", type=click.FloatRange(min=0), default=0.0,
              show_default=True, help="First pair to run, seconds from the bag's start.")
@click.option("--end", "end_s", type=click.FloatRange(min=0),
              help="Run the pairs before this, seconds from the bag's start.")
@click.option("--overwrite", is_flag=True, help="Replace OUTPUT where it exists.")
@output_options(quiet_help="No progress bar; only the summary.", write_rectified=False)
@two_view_camera_options
@model_options
@friendly_errors
@request_group(BagRequest)
def bag_command(request: BagRequest, camera: CameraOptions, outputs: OutputOptions,
                model_options: ModelOptions):
    """Disparity of every stereo pair of a ROS 1 (.bag) or ROS 2 (folder, .db3, .mcap) bag,
    written as a bag: per pair, stamped as its left image, <ns>/disparity
    (stereo_msgs/DisparityImage), <ns>/points2 (sensor_msgs/PointCloud2, with a
    calibration) and the rectified left view, where <ns> is the image topics' namespace.

    Raw topics are rectified with their CameraInfo (K, D, R, P), as --rectify rectifies
    with ROS camera_info files; image_rect topics are used as they are.  Ctrl-C keeps a valid
    bag of the pairs done so far.  --rerun records the pairs for the Rerun viewer too, in
    --colormap's colours.  Needs the ROS extra: pip install 'stereo-disp[ros]'.
    """
    run_bag(request, camera, outputs, model_options)


def check_request(request: BagRequest) -> None:
    """InputError for options that contradict each other, before the bag is opened."""
    if request.end_s is not None and request.end_s <= request.start_s:
        raise InputError(f"--end {request.end_s:g} is not after --start {request.start_s:g}")


def run_bag(request: BagRequest, camera_options: CameraOptions, outputs: OutputOptions,
            model_options: ModelOptions) -> None:
    """The bag command's work: check the options, the output and the first pair, then run
    the pairs in bag order into the output bag; print one summary line."""
    from stereo_cli.ros import BagStereo, BagWriter
    from stereo_cli.ros.bags import check_output, input_storage
    from stereo_cli.ros.topics import output_namespace

    check_request(request)
    if camera_options.rectify_path == AUTO:
        raise InputError("--rectify auto is for pairs without a calibration; a bag's cameras "
                         "bring theirs (CameraInfo), or give --rectify CALIB")
    output, source_path = Path(request.output), Path(request.input_path)
    check_output(output, request.overwrite, request.storage)
    check_target(outputs.recording)
    # read once: checks that the options agree, and gives --calib's or --focal's calibration
    calibrations = camera_options.calibrations(camera_options.camera(), needed=False)
    if request.confidence:
        model_options = replace(model_options, confidence=True)
    with BagStereo(source_path, request.left, request.right, request.left_info,
                   request.right_info, request.slop_s, camera_options.rectify_path,
                   camera_options.rectify_alpha, request.start_s, request.end_s,
                   request.every) as source:
        pairs = (with_calibration(pair, calibrations) for pair in source)
        first = next(pairs)
        if request.write_depth_too and first.calibration is None:
            raise InputError("--depth needs a calibration: a CameraInfo, --rectify, --calib "
                             "or --focal/--baseline")
        model = model_options.load(pairs=len(source.pairs))
        model.check_pair(first.left, first.right)
        topics = result_topics(model_options, outputs, request,
                               output_namespace(source.choice.left, source.choice.right))
        folder = Path(request.frames_dir) if request.frames_dir else None
        if folder:
            folder.mkdir(parents=True, exist_ok=True)
        storage = request.storage or input_storage(source_path) or "sqlite3"
        with recording_for(outputs.recording, outputs.max_depth_m) as recording:
            writer = BagWriter(output, storage, request.overwrite)
            run = BagRun(model, model_options, writer, topics, folder)
            run.recording, run.colouring = recording, outputs.colouring
            started = time.perf_counter()
            copied = run_all_pairs(source, first, pairs, run, request, outputs.quiet)
        seconds = time.perf_counter() - started
        recorded = f", {outputs.recording.name}" if outputs.recording else ""
        click.echo(summary(source, run, seconds, copied, model.describe(), output) + recorded)


def run_all_pairs(source, first, pairs, run: BagRun, request: BagRequest, quiet: bool):
    """The input copied (--copy-input) and every pair run into the output bag, finished
    whole; interrupted (Ctrl-C, SIGTERM), a valid bag of the pairs done so far kept, one line
    said, and the exit 130 / 143.  Returns (messages copied, ROS 1 types left out)."""
    def interrupted_line(_) -> str:
        recorded = " (and the recording their steps)" if run.recording else ""
        return (f"interrupted after {run.done} of {len(source.pairs)} pairs; {request.output} "
                f"holds them{recorded}")
    copied = (0, 0)
    with finished_or_kept(run.writer, interrupted_line):
        copied = source.copy_into(run.writer) if request.copy_input else copied
        run_pairs(first, pairs, run, len(source.pairs), quiet)
    return copied


def with_calibration(pair, calibrations: Calibrations):
    """The pair with --calib's or --focal/--baseline's calibration where one is given (it
    overrides the CameraInfo's; --rectify's is the pair's already)."""
    if calibrations.camera is not None:
        return pair
    calibration = calibrations.for_pair("bag", pair.left.shape[1], pair.left.shape[0])
    return replace(pair, calibration=calibration) if calibration else pair


def searched_max_px(model, options: ModelOptions, height: int, width: int) -> float:
    """The largest disparity a pair's run can give: --max-disp, else the network's range at
    the scale the pair runs at, else what SGBM searched."""
    if options.max_disp:
        return float(options.max_disp)
    for graph in (getattr(model, "network", None), getattr(model, "refiner", None), model):
        if hasattr(graph, "max_disparity_px"):
            return graph.max_disparity_px / options.run_scale(model, height, width)
    return float(model.searched - 1)


def result_topics(options: ModelOptions, outputs: OutputOptions, request: BagRequest,
                  namespace: str):
    """What each pair writes, and under which namespace."""
    from stereo_cli.ros.results import ResultTopics

    step = SGBM_STEP_PX if options.method == "sgbm" else NETWORK_STEP_PX
    return ResultTopics(namespace, step, outputs.max_depth_m, request.write_depth_too,
                        request.confidence)


class BagRun:
    """Each pair to its disparity (estimate, in the matching thread) and its messages in the
    output bag and --frames PNG (write, in the thread that reads the bag)."""

    def __init__(self, model, options: ModelOptions, writer, topics, folder: Path | None):
        self.model, self.options, self.writer, self.topics = model, options, writer, topics
        self.folder = folder
        self.done = self.messages = 0
        # where each pair is recorded (--rerun), in which colours
        self.recording, self.colouring = None, Colouring()

    def estimate(self, pair) -> tuple:
        """(the pair, its disparity, its confidence or None, the largest disparity it could
        have, the seconds the method took)."""
        started = time.perf_counter()
        disparity, confidence = self.options.estimate(self.model, pair.left, pair.right)
        seconds = time.perf_counter() - started
        return pair, disparity, confidence, searched_max_px(self.model, self.options,
                                                            *disparity.shape), seconds

    def write(self, pair, disparity, confidence, searched_px: float, seconds: float) -> None:
        from stereo_cli.ros.results import write_results

        with signals_deferred():  # a pair's messages, its step and its count stay one
            self.messages += write_results(self.writer, self.topics, pair, disparity,
                                           searched_px, confidence)
            if self.folder:
                write_disparity(self.folder / f"{pair.stamp_ns}.png", disparity, "png")
            if self.recording:
                self.recording.log(self.done, PairView(
                    str(pair.stamp_ns), pair.left, disparity,
                    disparity_colours(self.colouring, disparity), self.model.describe(),
                    seconds, pair.calibration, confidence), stamp_ns=pair.stamp_ns)
            self.done += 1


def run_pairs(first, pairs, run: BagRun, count: int, quiet: bool) -> None:
    """The pairs in bag order, each matched in a worker thread while this thread writes the
    one before and reads the one after (the bag stays in this thread: its sqlite3 storage
    must); a progress bar with pairs per second and the time left."""
    with ThreadPoolExecutor(max_workers=1) as matcher, \
            counting_bar("pairs", quiet, count, lambda: run.done, "pairs") as bar:
        pair, pending = first, matcher.submit(run.estimate, first)
        while pair is not None:
            following = next(pairs, None)  # read while this pair is matched
            result = pending.result()
            if following is not None:
                pending = matcher.submit(run.estimate, following)
            run.write(*result)  # while the next pair is matched
            bar.update(1, run.done)
            pair = following


def summary(source, run: BagRun, seconds: float, copied: tuple, described: str,
            output: Path) -> str:
    rate = f", {run.done / seconds:.2f} pairs/s" if run.done and seconds > 0 else ""
    how = f"rectified by {source.rectified_by}" if source.rectified_by else "used as recorded"
    copied_text = f", {copied[0]} input messages copied" if copied[0] else ""
    if copied[1]:
        copied_text += f" ({copied[1]} of ROS 1 types that ROS 2 does not know left out)"
    return (f"{source.path.name}: {run.done} pairs of {source.choice.left} + "
            f"{source.choice.right} ({how}; {source.unpaired} images unpaired){rate}"
            f"{copied_text}  [{described}]  -> {output} ({run.messages} messages)")

