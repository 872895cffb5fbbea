"""`stereo-disp calibrate INPUT [RIGHT_INPUT] --board COLSxROWS -o stereo.yml`: a stereo rig's
calibration from views of a chessboard or ChArUco board, in the file `--rectify` reads."""
from __future__ import annotations

from pathlib import Path

import click
import cv2

from stereo_cli.cameras.boards import Board, parse_size
from stereo_cli.runs.calibration_inputs import calibration_input
from stereo_cli.cameras.rig_calibration import calibrate
from stereo_cli.cameras.rig_files import (check_storage_suffix, preview_image, ros_texts,
                                          storage_text)
from stereo_cli.commands.camera_group import frame_layout
from stereo_cli.commands.common import friendly_errors, progress_bar
from stereo_cli.errors import InputError
from stereo_cli.io.files import encode_png
from stereo_cli.io.atomic import write_bytes

PREVIEW_NAME = "rectified_preview.png"


@click.command("calibrate")
@click.argument("input_path", metavar="INPUT", type=click.Path())
@click.argument("right_path", metavar="[RIGHT_INPUT]", type=click.Path(), required=False)
@click.option("--board", metavar="COLSxROWS",
              help="A chessboard's inner corners, COLSxROWS (OpenCV's patternSize), e.g. 9x6.")
@click.option("--charuco", metavar="COLSxROWS",
              help="A ChArUco board's squares, COLSxROWS (with --dictionary and --marker).")
@click.option("--dictionary", default="DICT_4X4_50", show_default=True, metavar="NAME",
              help="The ChArUco board's ArUco dictionary (cv2.aruco's names).")
@click.option("--marker", type=float, metavar="SIZE",
              help="A ChArUco marker's side, in --square's unit.")
@click.option("--square", type=float, default=1.0, show_default=True, metavar="SIZE",
              help="A square's side, in the unit depth is to come out in (metres for "
                   "--depth and --points); the baseline and T are in it.")
@click.option("--sbs", is_flag=True, help="Each image or video frame holds both views side by "
                                          "side (left half | right half).")
@click.option("--top-bottom", is_flag=True, help="Each image or video frame holds the left "
                                                 "view above the right.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Videos: use every Nth frame.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="The calibration: OpenCV FileStorage .yml/.yaml, .xml or .json.")
@click.option("--ros", "ros_dir", type=click.Path(file_okay=False),
              help="Also write ROS camera_info DIR/left.yaml and DIR/right.yaml.")
@click.option("--preview", "preview_dir", type=click.Path(file_okay=False),
              help=f"Also write DIR/{PREVIEW_NAME}: one pair rectified side by side, with "
                   "horizontal lines (a match lies on its line).")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar; only the summary.")
@friendly_errors
def calibrate_command(input_path, right_path, board, charuco, dictionary, marker, square, sbs,
                      top_bottom, every, output, ros_dir, preview_dir, quiet):
    """Calibrate a stereo rig from views of a board: one folder of pairs (any layout `batch`
    reads, or left01.jpg + right01.jpg), two folders (left, right) matched by name, a folder
    of frames or one video holding both views (--sbs, --top-bottom), or two synchronised
    videos.

    Each camera is calibrated, then the pair; views whose reprojection error is far above
    the others' are dropped and named.  The file written is what --rectify reads:

    \b
      stereo-disp calibrate boards/ --board 9x6 --square 0.025 -o stereo.yml
      stereo-disp raw_left.png raw_right.png --rectify stereo.yml -o disp.png
    """
    layout = frame_layout(sbs, top_bottom)
    chosen = board_of(board, charuco, dictionary, marker, square)
    output = Path(output)
    check_storage_suffix(output.suffix)
    source = calibration_input(input_path, right_path, layout, every)
    with progress_bar("boards", quiet, length=source.count, show_pos=True) as bar:
        rig, report = calibrate(source.views(), chosen, progress=lambda views: counted(views, bar))
    files = {output: storage_text(rig, report, output.suffix).encode()}
    if ros_dir:
        files.update({Path(ros_dir) / name: text.encode()
                      for name, text in ros_texts(rig, report.image_size).items()})
    if preview_dir:  # the first used view, read again (up to it only; a video is closed)
        views = source.views()
        _, left, right = next(v for v in views if v[0] == report.views_used[0])
        views.close()
        files[Path(preview_dir) / PREVIEW_NAME] = encode_png(
            cv2.cvtColor(preview_image(rig, left, right), cv2.COLOR_RGB2BGR))
    for path, data in files.items():  # everything made before anything is written
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, data)
    click.echo(f"{chosen.describe()}, {report.image_size[0]}x{report.image_size[1]} images")
    for line in report.lines(rig):
        click.echo(line)
    click.echo("-> " + ", ".join(str(path) for path in files))


def board_of(board: str | None, charuco: str | None, dictionary: str, marker: float | None,
             square: float) -> Board:
    """The Board of --board or --charuco (exactly one)."""
    if bool(board) == bool(charuco):
        raise InputError("give the board: --board COLSxROWS (a chessboard's inner corners) "
                         "or --charuco COLSxROWS (a ChArUco board's squares)")
    if board:
        return Board(*parse_size(board, "--board"), square=square).check()
    return Board(*parse_size(charuco, "--charuco"), square=square, dictionary=dictionary,
                 marker=marker).check()


def counted(views, bar):
    for view in views:
        yield view
        bar.update(1)
