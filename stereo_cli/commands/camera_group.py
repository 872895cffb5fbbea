"""The inputs-and-camera option group of the commands that run pairs: how the inputs hold
their views (--sbs, --top-bottom, --views), what rectifies them (--rectify, --rectify-alpha,
--save-rectification) and what gives them geometry (--calib, --focal, --baseline, --doffs,
--cx, --cy), given to a command as one runs.options.CameraOptions."""
from __future__ import annotations

import click

from stereo_cli.cameras.stereo_photos import parse_views
from stereo_cli.commands.grouping import with_options_as_one
from stereo_cli.errors import InputError
from stereo_cli.runs.options import CameraOptions


def frame_layout(sbs: bool, top_bottom: bool) -> str | None:
    """'sbs', 'top-bottom' or None of the two flags; a usage error (one line, exit 2) for
    both."""
    if sbs and top_bottom:
        raise click.UsageError("--sbs and --top-bottom: give one (how each frame holds the "
                               "two views)")
    return "sbs" if sbs else "top-bottom" if top_bottom else None


CAMERA_OPTION_NAMES = ("sbs", "top_bottom", "rectify_path", "rectify_alpha", "calib_path",
                       "focal_px", "baseline_m", "doffs_px", "cx_px", "cy_px")
FRAME_LAYOUT_NAMES = ("sbs", "top_bottom")
PHOTO_OPTION_NAMES = ("photo_views", "save_rectification_path")


def camera_options_from(given: dict) -> CameraOptions:
    """The inputs-and-camera options' values, as click parses them, as one CameraOptions."""
    given = dict(given)
    layout = frame_layout(given.pop("sbs", False), given.pop("top_bottom", False))
    return CameraOptions(frame_layout=layout, **given)


def camera_options(command, photos: bool = True):
    """--calib, --focal, --baseline, --doffs, --cx, --cy, --sbs, --top-bottom, --rectify,
    --rectify-alpha, and with `photos` --views and --save-rectification, given to the
    command as one `camera` (runs.options.CameraOptions)."""
    names = CAMERA_OPTION_NAMES + (PHOTO_OPTION_NAMES if photos else ())
    return with_options_as_one(command, camera_option_list(photos=photos), names, "camera",
                               camera_options_from)


def two_view_camera_options(command):
    """camera_options without --sbs, --top-bottom, --views and --save-rectification, for a
    command whose two views always come apart (bag: two topics)."""
    names = tuple(name for name in CAMERA_OPTION_NAMES if name not in FRAME_LAYOUT_NAMES)
    return with_options_as_one(command, camera_option_list(frame_layouts=False, photos=False),
                               names, "camera", camera_options_from)


def parsed_views(ctx, param, value):
    """--views's callback: 'I,J' -> (I, J) (one usage line otherwise)."""
    try:
        return parse_views(value)
    except InputError as error:
        raise click.BadParameter(str(error).removeprefix(f"--views {value}: ")) from None


def photo_option_list() -> list:
    """--views and --save-rectification as click options."""
    return [
        click.option("--views", "photo_views", metavar="I,J", callback=parsed_views,
                     help="An MPO 3D photo's frames to take as the left and right views "
                          "(from 0; default 0,1)."),
        click.option("--save-rectification", "save_rectification_path",
                     type=click.Path(dir_okay=False),
                     help="With --rectify auto: also write the estimated rectification "
                          "(two homographies and the converged shift), which --rectify FILE "
                          "reads back."),
    ]


def camera_option_list(frame_layouts: bool = True, photos: bool = True) -> list:
    """The camera options as click options (--sbs and --top-bottom only with
    `frame_layouts`, --views and --save-rectification only with `photos`)."""
    layout_options = [
        click.option("--sbs", is_flag=True,
                     help="Each input is one frame holding both views side by side (left "
                          "half | right half), as ZED and most USB stereo cameras give them."),
        click.option("--top-bottom", is_flag=True,
                     help="Each input is one frame holding the left view above the right."),
    ] if frame_layouts else []
    return [
        click.option("--calib", "calib_path",
                     # a plain string parses the same: click.Path() only names it PATH in --help
                     type=click.Path(),  # pragma: no mutate
                     help="Calibration of the pair: KITTI calib (P2/P3 or P_rect_02/03), "
                          "Middlebury calib.txt, OpenCV FileStorage with Q or P1/P2, or the "
                          "OAK-D JSON; told apart by content."),
        click.option("--focal", "focal_px", type=float,
                     help="Focal length, px (instead of --calib; with --baseline)."),
        click.option("--baseline", "baseline_m", type=float,
                     help="Baseline, metres (instead of --calib; with --focal)."),
        click.option("--doffs", "doffs_px", default=0.0, show_default=True,  # float, as 0.0 is
                     help="cx_right - cx_left, px (with --focal/--baseline)."),
        click.option("--cx", "cx_px", type=float,
                     help="Principal point x, px (default: image centre)."),
        click.option("--cy", "cy_px", type=float,
                     help="Principal point y, px (default: image centre)."),
        *layout_options,
        click.option("--rectify", "rectify_path",
                     type=click.Path(),  # pragma: no mutate (a string parses the same)
                     help="Undistort and rectify raw views first, by their calibration: "
                          "OpenCV FileStorage with K1 D1 K2 D2 R T (stereoCalibrate's), a "
                          "folder of ROS camera_info left.yaml + right.yaml, or KITTI raw "
                          "calib_cam_to_cam.txt; or 'auto': estimated from the views "
                          "themselves (no calibration; a folder gets one from its first "
                          "pairs).  Outputs are in the rectified left camera's frame, and "
                          "--depth/--points use its projection."),
        click.option("--rectify-alpha", type=click.FloatRange(0, 1), default=0.0,
                     show_default=True,
                     help="cv2.stereoRectify's alpha (OpenCV rigs): 0 keeps only valid "
                          "pixels (zoomed in), 1 keeps every raw pixel (black borders)."),
        *(photo_option_list() if photos else []),
    ]
