"""`stereo-disp LEFT RIGHT -o OUT.png`: one pair."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import click

from stereo_cli.cameras.calibration import CalibrationError
from stereo_cli.commands.common import (check_colour_path, colour_path_for,
                                        confidence_path_option, format_for, friendly_errors,
                                        pair_run_options)
from stereo_cli.commands.grouping import request_group
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.options import CameraOptions, OutputOptions
from stereo_cli.cameras.stereo_photos import is_stereo_photo
from stereo_cli.runs.outputs import (depth_labels, rectification_summary, write_geometry,
                                     write_rectified_views, write_saved_rectification)
from stereo_cli.errors import InputError
from stereo_cli.viewer.layout import PairView, disparity_colours
from stereo_cli.viewer.recording import check_target, recording_for
from stereo_cli.io.files import (DEPTH_SUFFIXES, DISPARITY_FORMATS, check_confidence_path,
                           write_confidence, write_disparity, write_rgb_png)


def check_folder_of(path) -> None:
    """An output's folder must exist (checked before the network runs, not after)."""
    folder = Path(path).parent if path else None
    if folder is not None and not folder.is_dir():
        raise InputError(f"{path}: output folder {folder} does not exist")


@dataclass(frozen=True)
class PredictRequest:
    """The pair command's own arguments: the pair, and the files it writes."""
    left: str
    right: str | None
    output: str | None
    fmt: str | None
    colour_path: str | None
    no_colour: bool
    depth_path: str | None
    points_path: str | None
    confidence_path: str | None


@click.command("predict")
@click.argument("left", type=click.Path())
@click.argument("right", type=click.Path(), required=False)
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Disparity file (default: LEFT's name + _disp, in the current folder).")
@click.option("--format", "fmt", type=click.Choice(DISPARITY_FORMATS),
              help="png: KITTI 16-bit (d*256, 0 = invalid); pfm: Middlebury float; "
                   "npy: float32.  Default: from OUTPUT's suffix, else png.")
@click.option("--color", "colour_path", type=click.Path(dir_okay=False),
              help="Colour image path (default: OUTPUT's name + _color.png beside it).")
@click.option("--no-color", "no_colour", is_flag=True, help="Do not write the colour image.")
@click.option("--depth", "depth_path", type=click.Path(dir_okay=False),
              help="Depth in metres (needs a calibration): .png 16-bit Z*256 (0 = invalid), "
                   ".pfm float32 (inf = invalid) or .npy float32 (NaN = invalid).")
@click.option("--points", "points_path", type=click.Path(dir_okay=False),
              help="Coloured point cloud, binary PLY, metres in the left camera's frame "
                   "(needs a calibration).")
@confidence_path_option
@pair_run_options(quiet_help="Print nothing on success.")
@friendly_errors
@request_group(PredictRequest)
def predict_command(request: PredictRequest, camera: CameraOptions, outputs: OutputOptions,
                    model_options: ModelOptions):
    """Disparity of one rectified pair LEFT RIGHT (PNG or JPEG; 8/16-bit; grey, RGB, RGBA),
    of one frame holding both views (LEFT alone, with --sbs or --top-bottom), of a 3D photo
    (LEFT alone: .mpo, .jps), or of a raw pair with its calibration (--rectify CALIB) or
    without one (--rectify auto).

    Writes the disparity (KITTI 16-bit PNG by default) and a colour image (turbo by default,
    from 0 to the 99th percentile of the valid disparities; invalid pixels black).
    """
    predict_pair(request, camera, outputs, model_options)


def predict_pair(request: PredictRequest, camera_options: CameraOptions,
                 outputs: OutputOptions, model_options: ModelOptions) -> None:
    """The predict command's work: check every output path, run the pair, write all the
    files or none, print one line."""
    left, right, output, fmt = request.left, request.right, request.output, request.fmt
    depth_path, points_path = request.depth_path, request.points_path
    confidence_path, rectified_dir = request.confidence_path, outputs.rectified_dir
    left_path = Path(left)
    output = Path(output) if output else Path(f"{left_path.stem}_disp.{fmt or 'png'}")
    fmt = format_for(output, fmt)
    colour = None if request.no_colour else check_colour_path(
        Path(request.colour_path) if request.colour_path else colour_path_for(output))
    if confidence_path:
        confidence_path = check_confidence_path(confidence_path)
        model_options = replace(model_options, confidence=True)
    if not right and not camera_options.frame_layout and not is_stereo_photo(left):
        raise click.UsageError("Missing argument 'RIGHT' (or --sbs / --top-bottom for one "
                               "frame holding both views).", click.get_current_context())
    check_target(outputs.recording)
    camera = camera_options.camera(rectified_dir)
    saved_path = camera_options.save_rectification_path
    check_folder_of(saved_path)
    left_image, right_image = camera.read(left, right)
    height, width = left_image.shape[:2]
    calibrations = camera_options.calibrations(camera, needed=bool(depth_path or points_path))
    calibration = calibrations.for_pair(left_path.stem, width, height)
    if depth_path and Path(depth_path).suffix.lower() not in DEPTH_SUFFIXES:
        raise CalibrationError(f"{depth_path}: depth goes to .png, .pfm or .npy")
    for path in (output, colour, depth_path, points_path, confidence_path):
        check_folder_of(path)
    written: list[str] = []
    try:  # all the files, or none of them
        with recording_for(outputs.recording, outputs.max_depth_m,
                           keep_on_interrupt=False) as recording:
            model = model_options.load(pairs=1)
            started = time.perf_counter()
            disparity, confidence = model_options.estimate(model, left_image, right_image)
            seconds = time.perf_counter() - started
            write_pair_files(written, request, outputs, output, fmt, colour, confidence_path,
                             calibration, left_image, right_image, disparity, confidence)
            written += write_saved_rectification(saved_path, camera)
            if recording:
                recording.log(0, PairView(left_path.stem, left_image, disparity,
                                          disparity_colours(outputs.colouring, disparity),
                                          model.describe(), seconds, calibration,
                                          confidence))
    except BaseException:
        for path in written:
            Path(path).unlink(missing_ok=True)
        raise
    if recording:
        written.append(outputs.recording.name)
    if not outputs.quiet:
        scale = model_options.run_scale(model, height, width)
        scaled = f"  network run at {scale:.3g}x" if scale < 1 else ""
        click.echo(f"{left_path.name} {width}x{height}  {model.describe()}  "
                   f"{seconds:.2f} s{scaled}  -> {', '.join(written)}")
        summary = rectification_summary(camera)
        if summary:
            click.echo(summary)


def write_pair_files(written: list[str], request: PredictRequest, outputs: OutputOptions,
                     output: Path, fmt: str, colour: Path | None, confidence_path, calibration,
                     left_image, right_image, disparity, confidence) -> None:
    """Every file of the pair's besides the saved rectification, each path appended to
    `written` once it is whole (for the caller to remove them all when one fails)."""
    write_disparity(output, disparity, fmt)
    written.append(str(output))
    if colour:
        write_rgb_png(colour, outputs.colouring.image(
            disparity, depth_labels(calibration, request.depth_path)))
        written.append(str(colour))
    if confidence_path:
        write_confidence(confidence_path, confidence)
        written.append(str(confidence_path))
    if calibration:
        written += write_geometry(disparity, left_image, calibration, request.depth_path,
                                  request.points_path, outputs.max_depth_m, confidence)
    if outputs.rectified_dir:
        written += write_rectified_views(Path(outputs.rectified_dir), output.stem, left_image,
                                         right_image)
