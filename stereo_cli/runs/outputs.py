"""What a pair's run writes besides its disparity, shared by the commands and the batch
runs: each pair's calibration (`Calibrations`), its depth and point cloud, its rectified
views, a legend's depth labels; and the exceptions a user can cause, which a run reports in
one line and goes on from (USER_ERRORS)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from stereo_cli.cameras import Camera
from stereo_cli.cameras.auto_rectify import saved_text
from stereo_cli.cameras.calibration import (Calibration, CalibrationError, cloud_pixels,
                                            disparity_to_depth, explicit_calibration,
                                            ply_bytes, point_cloud, read_calibration)
from stereo_cli.errors import InputError, ModelError
from stereo_cli.evaluation.evaluate import EvaluationError
from stereo_cli.evaluation.kitti import SubmissionError
from stereo_cli.io.files import ImageError, view_pixels, write_depth, write_rgb_png
from stereo_cli.io.atomic import write_bytes

# Exceptions a user can cause; each becomes one line and exit code 1, never a traceback.
# Our own types and OSError only: any other exception is a bug and shows its traceback.
USER_ERRORS = (ImageError, InputError, ModelError, SubmissionError, CalibrationError,
               EvaluationError, OSError)



def explicit_or_none(focal_px=None, baseline_m=None, doffs_px=0.0, cx_px=None, cy_px=None,
                     # the size only places a default principal point, which the check-only
                     # call in Calibrations discards: other defaults are equivalent mutants
                     width=0, height=0):  # pragma: no mutate
    """The calibration --focal/--baseline/... describe, or None when neither is given."""
    if focal_px is None and baseline_m is None:
        return None
    if focal_px is None or baseline_m is None:
        raise CalibrationError("--focal and --baseline go together")
    return explicit_calibration(focal_px, baseline_m, doffs_px, cx_px, cy_px, width, height)


class Calibrations:
    """The calibration of each pair of a command: one file for all, a KITTI `calib/` folder
    matched by frame name (000123_10 -> calib/000123.txt), --focal/--baseline, or the
    rectified projection of --rectify's rig (`camera`).  After --rectify auto, the file's or
    --focal's doffs takes back the converged shift the rectified views hold.  Bad options or
    a bad single file stop the command before any pair runs."""

    def __init__(self, calib_path: str | None, explicit: dict, needed: bool = False,
                 camera: Camera | None = None):
        self.path = Path(calib_path) if calib_path else None
        self.explicit = explicit
        rectifier = camera.rectifier if camera else None
        self.camera = camera if rectifier and rectifier.gives_calibration else None
        self.shifting = rectifier if rectifier and not rectifier.gives_calibration else None
        self.read: dict[Path, Calibration] = {}
        given = explicit_or_none(**explicit)  # checks f and B given together, > 0
        if given and self.path:
            raise CalibrationError("give --calib or --focal/--baseline, not both")
        if self.camera and (given or self.path):
            raise CalibrationError("--rectify's calibration gives depth and points their "
                                   "geometry: leave out --calib and --focal/--baseline")
        if needed and not self.path and not given and not self.camera:
            raise CalibrationError(
                "--rectify auto gives no geometry: --depth and --points need --focal and "
                "--baseline (or --calib FILE)" if self.shifting else
                "--depth and --points need --calib FILE, --focal/--baseline or --rectify CALIB")
        if self.path and not self.path.is_dir():
            self.file(self.path)  # a bad file stops the command before any pair runs

    def file(self, path: Path) -> Calibration:
        if path not in self.read:
            self.read[path] = read_calibration(path)
        return self.read[path]

    def for_pair(self, key: str, width: int, height: int) -> Calibration | None:
        """The calibration of the pair named `key` (its frame name) of that size; None
        when the command was given none."""
        if self.camera:
            return self.camera.calibration(width, height)
        calibration = self.given_for_pair(key, width, height)
        if calibration is not None and self.shifting and self.shifting.offset_px:
            return replace(calibration,
                           doffs_px=calibration.doffs_px - self.shifting.offset_px)
        return calibration

    def given_for_pair(self, key: str, width: int, height: int) -> Calibration | None:
        """The calibration --calib or --focal/--baseline give the pair named `key`."""
        if self.path is None:
            return explicit_or_none(width=width, height=height, **self.explicit)
        if self.path.is_dir():
            frame = Path(key).name.split("_")[0]
            calibration = self.file(self.path / f"{frame}.txt")
        else:
            calibration = self.file(self.path)
        calibration.check_size(width, height)
        return calibration


def write_geometry(disparity_px, left_rgb, calibration: Calibration, depth_path, points_path,
                   max_depth_m, confidence=None) -> list[str]:
    """Depth and/or point cloud of one pair (with `confidence` (H, W), the cloud's vertices
    carry theirs); returns the paths written."""
    written = []
    if depth_path:
        write_depth(depth_path, disparity_to_depth(disparity_px, calibration))
        written.append(str(depth_path))
    if points_path:
        points, colours = point_cloud(disparity_px, left_rgb, calibration, max_depth_m)
        vertex_confidence = None
        if confidence is not None:
            rows, columns, _ = cloud_pixels(disparity_px, calibration, max_depth_m)
            vertex_confidence = confidence[rows, columns]
        write_bytes(points_path, ply_bytes(points, colours, vertex_confidence))
        written.append(str(points_path))
    return written


def depth_labels(calibration: Calibration | None, depth_wanted=True):
    """A legend's px -> metres (the depth a calibration gives a disparity), where depth is
    written and a calibration is known; else None."""
    if calibration is None or not depth_wanted:
        return None
    return lambda disparity_px: float(disparity_to_depth(
        np.array([[disparity_px]], np.float32), calibration)[0, 0])


def write_rectified_views(folder: Path, name: str, left: np.ndarray, right: np.ndarray
                          ) -> list[str]:
    """folder/name_left.png and name_right.png, 8-bit RGB, of a rectified pair (H, W, 3)
    float32 0..255 (`name` may hold subfolders, as a batch's keys do); returns the paths
    written.  Missing folders are made, as `--frames` and `batch -o` make theirs."""
    written = []
    for view, image in (("left", left), ("right", right)):
        path = folder / f"{name}_{view}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_rgb_png(path, view_pixels(image))
        written.append(str(path))
    return written


def write_saved_rectification(path, camera: Camera) -> list[str]:
    """The rectification --rectify auto estimated (`camera`'s), written to `path` as the
    file --rectify FILE reads back; the paths written (none before an estimate)."""
    rectifier = camera.rectifier
    if not path or rectifier is None or getattr(rectifier, "rectification", None) is None:
        return []
    write_bytes(path, saved_text(rectifier.rectification).encode("utf-8"))
    return [str(path)]


def rectification_summary(camera: Camera) -> str | None:
    """--rectify auto's summary line (camera's estimate), or None where it made none."""
    rectification = getattr(camera.rectifier, "rectification", None)
    report = rectification.report if rectification is not None else None
    return report.summary() if report is not None else None
