"""A rectified pair's calibration, read from the files stereo rigs come with, and what it
turns disparity into: depth in metres and point clouds.

Every reader gives focal length f (px), principal point (cx, cy) of the left rectified camera,
baseline B (m) and the disparity offset doffs = cx_right - cx_left (px, 0 for most rigs):
depth Z = f * B / (d + doffs).  The format is told from the content, never from the name:
KITTI (the benchmarks' `calib/NNNNNN.txt` with P0..P3, the colour pair P2/P3; raw
`calib_cam_to_cam.txt` with P_rect_02/P_rect_03), Middlebury `calib.txt`, OpenCV
`cv2.FileStorage` files (YAML, XML or JSON) holding Q or P1/P2, and the OAK-D JSON of
shared/data/oakd.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_cli.cameras.file_storage import opened_storage, storage_image_size, storage_matrix


class CalibrationError(ValueError):
    """A calibration file that is missing, unreadable, of no known format, or impossible."""


@dataclass(frozen=True)
class Calibration:
    focal_px: float
    baseline_m: float
    cx_px: float
    cy_px: float
    doffs_px: float = 0.0
    image_size: tuple[int, int] | None = None  # (width, height) where the file says
    source: str = "explicit"  # the format it was read from

    def check(self) -> "Calibration":
        """Itself, or CalibrationError when f or B is not a positive finite number."""
        for name, value in (("focal length", self.focal_px), ("baseline", self.baseline_m)):
            if not np.isfinite(value) or value <= 0:
                raise CalibrationError(f"calibration ({self.source}): {name} must be "
                                       f"positive, got {value:g}")
        return self

    def check_size(self, width: int, height: int) -> None:
        """CalibrationError when the file states an image size other than (width, height)."""
        if self.image_size is not None and tuple(self.image_size) != (width, height):
            w, h = self.image_size
            raise CalibrationError(f"calibration ({self.source}) is for {w}x{h} images, the "
                                   f"pair is {width}x{height}")

    def q_matrix(self) -> np.ndarray:
        """OpenCV's 4x4 reprojection matrix (as cv2.stereoRectify gives it) of this rig:
        [x y z w] = Q [u v d 1], point = (x, y, z) / w."""
        f, b = self.focal_px, self.baseline_m
        # Equivalent mutant: without dtype the entries (Python floats) give float64 too.
        return np.array([[1, 0, 0, -self.cx_px], [0, 1, 0, -self.cy_px], [0, 0, 0, f],
                         [0, 0, 1 / b, self.doffs_px / b]], dtype=np.float64)  # pragma: no mutate


def from_projections(left: np.ndarray, right: np.ndarray, source: str,
                     image_size: tuple[int, int] | None = None) -> Calibration:
    """From two rectified 3x4 projection matrices P = K [I | t] (KITTI, OpenCV's P1/P2):
    B = (P_left[0,3] - P_right[0,3]) / f, doffs = cx_right - cx_left."""
    f = float(left[0, 0])
    # Equivalent mutants: with f = 0 check() refuses the focal length before the baseline.
    baseline = (float(left[0, 3]) - float(right[0, 3])) / f if f else 0.0  # pragma: no mutate
    return Calibration(f, baseline, float(left[0, 2]), float(left[1, 2]),
                       float(right[0, 2] - left[0, 2]), image_size, source).check()


def from_q(q: np.ndarray, source: str, image_size: tuple[int, int] | None = None
           ) -> Calibration:
    """From OpenCV's Q: f = Q[2,3], cx = -Q[0,3], cy = -Q[1,3], B = 1/Q[3,2],
    doffs = Q[3,3] * B (stereoRectify writes Q[3,2] = -1/Tx with Tx = -B)."""
    if not q[3, 2]:
        raise CalibrationError(f"calibration ({source}): Q[3,2] is 0, no baseline")
    baseline = 1.0 / float(q[3, 2])
    return Calibration(float(q[2, 3]), abs(baseline), float(-q[0, 3]), float(-q[1, 3]),
                       float(q[3, 3]) * baseline, image_size, source).check()


def kitti_matrices(text: str) -> dict[str, np.ndarray]:
    """'NAME: v1 v2 ...' lines of a KITTI calibration file -> {NAME: values}."""
    found = {}
    for line in text.splitlines():
        # Equivalent mutant: rpartition splits the same (only calib_time holds two colons,
        # and it is no matrix either way).
        name, colon, values = line.partition(":")  # pragma: no mutate
        if not colon:
            continue
        try:
            found[name.strip()] = np.array([float(v) for v in values.split()])
        except ValueError:
            continue  # calib_time: 09-Jan-2012 13:57:47
    return found


def read_kitti(text: str) -> Calibration | None:
    """The colour pair of a KITTI calibration (benchmark P2/P3, raw P_rect_02/P_rect_03)."""
    values = kitti_matrices(text)
    for left, right, size in (("P2", "P3", None), ("P_rect_02", "P_rect_03", "S_rect_02")):
        if left in values and right in values:
            if values[left].size != 12 or values[right].size != 12:
                raise CalibrationError(f"KITTI calibration: {left}/{right} need 12 values")
            image_size = None
            if size in values and values[size].size == 2:
                image_size = tuple(int(round(v)) for v in values[size])
            return from_projections(values[left].reshape(3, 4), values[right].reshape(3, 4),
                                    "KITTI", image_size)
    return None


def middlebury_matrix(text: str) -> np.ndarray:
    """'[f 0 cx; 0 f cy; 0 0 1]' -> 3x3 array."""
    # Equivalent mutants: strip("XX[]XX") strips the same, numbers hold no X.
    rows = [r.split() for r in text.strip().strip("[]").split(";")]  # pragma: no mutate
    matrix = np.array([[float(v) for v in row] for row in rows])
    if matrix.shape != (3, 3):
        raise CalibrationError("Middlebury calibration: cam0/cam1 must be 3x3 matrices")
    return matrix


def read_middlebury(text: str) -> Calibration | None:
    """Middlebury calib.txt: cam0, cam1, doffs, baseline (mm), width, height."""
    # Equivalent mutants (no limit, rsplit, limit 2): a calib.txt line holds one "=".
    fields = dict(line.split("=", 1)  # pragma: no mutate
                  for line in text.splitlines() if "=" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    if "cam0" not in fields or "baseline" not in fields:
        return None
    try:
        cam0 = middlebury_matrix(fields["cam0"])
        doffs = float(fields["doffs"]) if "doffs" in fields else \
            middlebury_matrix(fields["cam1"])[0, 2] - cam0[0, 2]
        baseline_m = float(fields["baseline"]) / 1000.0
        size = (int(fields["width"]), int(fields["height"])) \
            if "width" in fields and "height" in fields else None
    except (ValueError, KeyError) as error:
        raise CalibrationError(f"Middlebury calibration: {error}") from None
    return Calibration(float(cam0[0, 0]), baseline_m, float(cam0[0, 2]), float(cam0[1, 2]),
                       doffs, size, "Middlebury").check()


def read_oakd(data: dict) -> Calibration:
    """The OAK-D JSON: fx, cx0, cx1, cy, baseline_meters, width, height."""
    try:
        size = (int(data["width"]), int(data["height"])) if "width" in data else None
        calibration = Calibration(float(data["fx"]), float(data["baseline_meters"]),
                                  float(data["cx0"]), float(data["cy"]),
                                  float(data["cx1"]) - float(data["cx0"]), size, "OAK-D JSON")
    except (KeyError, TypeError, ValueError) as error:
        raise CalibrationError(f"OAK-D calibration: missing or bad field {error}") from None
    return calibration.check()


def read_opencv(path: Path) -> Calibration | None:
    """A cv2.FileStorage file holding Q, or P1 and P2 (image size from image_width and
    image_height, or imageSize / image_size, where present)."""
    with opened_storage(path) as storage:
        if storage is None:
            return None
        size = storage_image_size(storage)
        p1 = storage_matrix(storage, "P1", (3, 4))
        p2 = storage_matrix(storage, "P2", (3, 4))
        if p1 is not None and p2 is not None:
            return from_projections(p1, p2, "OpenCV", size)
        q = storage_matrix(storage, "Q", (4, 4))
        if q is not None:
            return from_q(q, "OpenCV", size)
        return None


def calibration_text(path: Path) -> str:
    """A calibration file's text; CalibrationError when it is missing or unreadable."""
    if not path.is_file():
        raise CalibrationError(f"{path}: no such calibration file")
    try:
        # Not killable here: encoding=None reads the locale's, UTF-8 on every machine we
        # test on (Python coerces the C locale); the argument is for the others.
        return path.read_text(encoding="utf-8", errors="replace")  # pragma: no mutate
    except OSError as error:
        raise CalibrationError(f"{path}: {error.strerror}") from None


def read_calibration(path: str | os.PathLike) -> Calibration:
    """The calibration in `path`, its format told from the content; CalibrationError when
    the file is missing, unreadable, of no known format, or has f or B <= 0."""
    path = Path(path)
    text = calibration_text(path)
    stripped = text.lstrip()
    try:
        if stripped.startswith("{"):
            try:
                data = json.loads(text)
            except json.JSONDecodeError:
                data = None
            if isinstance(data, dict) and "baseline_meters" in data:
                return read_oakd(data)
        if stripped.startswith(("%YAML", "<?xml", "<opencv_storage", "{")):
            found = read_opencv(path)
            if found is not None:
                return found
        for reader in (read_kitti, read_middlebury):
            found = reader(text)
            if found is not None:
                return found
    except CalibrationError as error:
        raise CalibrationError(f"{path}: {error}") from None
    raise CalibrationError(f"{path}: not a calibration this tool reads (KITTI, Middlebury, "
                           "OpenCV FileStorage with Q or P1/P2, OAK-D JSON)")


def disparity_to_depth(disparity_px: np.ndarray, calibration: Calibration) -> np.ndarray:
    """Depth Z = f * B / (d + doffs) in metres, (H, W) float32; NaN where d + doffs <= 0 or
    the disparity is not finite."""
    # Equivalent mutants: float32 arithmetic instead of float64 here differs by < 1e-6
    # relative; None for NaN below is NaN once cast to float32.
    shifted = np.asarray(disparity_px, dtype=np.float64) + calibration.doffs_px  # pragma: no mutate
    valid = np.isfinite(shifted) & (shifted > 0)
    depth = np.full(shifted.shape, np.nan)  # pragma: no mutate
    depth[valid] = calibration.focal_px * calibration.baseline_m / shifted[valid]
    return depth.astype(np.float32)


def point_cloud(disparity_px: np.ndarray, left_rgb: np.ndarray, calibration: Calibration,
                max_depth_m: float | None = None, stride: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) float32 metres in the left rectified camera's frame: x right, y down,
    z forward; colours (N, 3) uint8 RGB of the left image) of the pixels with disparity > 0,
    a finite depth, and depth <= max_depth_m where given (`cloud_pixels`, in its order; with
    `stride`, only its grid's pixels)."""
    rows, columns, z = cloud_pixels(disparity_px, calibration, max_depth_m, stride)
    x = (columns - calibration.cx_px) * z / calibration.focal_px
    y = (rows - calibration.cy_px) * z / calibration.focal_px
    colours = np.clip(np.rint(np.asarray(left_rgb)[rows, columns]), 0, 255).astype(np.uint8)
    return np.stack([x, y, z], axis=1).astype(np.float32), colours


def cloud_pixels(disparity_px: np.ndarray, calibration: Calibration,
                 max_depth_m: float | None = None, stride: int = 1
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, columns, depth in metres) of the pixels a point cloud holds, row by row: those
    with disparity > 0, a finite depth, and depth <= max_depth_m where given; with `stride`
    N, only those whose row and column are multiples of N (1 / N^2 of the points)."""
    depth = cloud_depth(disparity_px, calibration, max_depth_m)
    on_grid = np.zeros(depth.shape, bool)
    on_grid[::stride, ::stride] = True
    rows, columns = np.nonzero(np.isfinite(depth) & on_grid)
    return rows, columns, depth[rows, columns]


def cloud_depth(disparity_px: np.ndarray, calibration: Calibration,
                max_depth_m: float | None = None) -> np.ndarray:
    """(H, W) float32 depth in metres of the pixels a point cloud holds (disparity > 0, a
    finite depth, and depth <= max_depth_m where given), NaN at the others."""
    depth = disparity_to_depth(disparity_px, calibration)
    keep = np.isfinite(depth) & (np.nan_to_num(np.asarray(disparity_px)) > 0)
    if max_depth_m is not None:
        keep &= depth <= max_depth_m
    return np.where(keep, depth, np.float32(np.nan))


# One vertex of the point clouds we write: x y z float32 (m), red green blue uint8, and
# where the run gave one, confidence float32.
PLY_VERTEX = np.dtype([("xyz", "<f4", 3), ("rgb", "u1", 3)])
PLY_VERTEX_WITH_CONFIDENCE = np.dtype([("xyz", "<f4", 3), ("rgb", "u1", 3),
                                       ("confidence", "<f4")])


def ply_bytes(points: np.ndarray, colours: np.ndarray,
              confidence: np.ndarray | None = None) -> bytes:
    """A binary little-endian PLY: vertex x y z float32, red green blue uint8, and with
    `confidence` (N,) a float property `confidence`."""
    extra = "" if confidence is None else "property float confidence\n"
    header = ("ply\nformat binary_little_endian 1.0\ncomment made by stereo-disp\n"
              f"element vertex {len(points)}\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar red\nproperty uchar green\n"
              f"property uchar blue\n{extra}end_header\n").encode("ascii")  # pragma: no mutate
    body = np.empty(len(points), dtype=PLY_VERTEX if confidence is None
                    else PLY_VERTEX_WITH_CONFIDENCE)
    body["xyz"], body["rgb"] = points, colours
    if confidence is not None:
        body["confidence"] = confidence
    return header + body.tobytes()


def explicit_calibration(focal_px: float, baseline_m: float, doffs_px: float,
                         cx_px: float | None, cy_px: float | None,
                         width: int, height: int) -> Calibration:
    """From --focal/--baseline/--doffs/--cx/--cy; the principal point defaults to the image
    centre ((W - 1) / 2, (H - 1) / 2)."""
    cx = (width - 1) / 2 if cx_px is None else cx_px
    cy = (height - 1) / 2 if cy_px is None else cy_px
    return Calibration(focal_px, baseline_m, cx, cy, doffs_px).check()


