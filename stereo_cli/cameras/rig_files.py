"""What `stereo-disp calibrate` writes: the rig as an OpenCV FileStorage file (YAML, XML or
JSON by its suffix; K1 D1 K2 D2 R T E F as cv2.stereoCalibrate gives them, which `--rectify`
reads), as ROS camera_info `left.yaml` + `right.yaml`, and a rectified preview pair with
horizontal lines, the picture people judge a calibration by.  Each is made as text or pixels
here; the command writes them (atomically)."""
from __future__ import annotations

import cv2
import numpy as np

from stereo_cli.cameras.rectify import Rectifier, rectification_of
from stereo_cli.cameras.rig import RawRig
from stereo_cli.errors import InputError

STORAGE_FORMATS = {".yml": cv2.FILE_STORAGE_FORMAT_YAML, ".yaml": cv2.FILE_STORAGE_FORMAT_YAML,
                   ".xml": cv2.FILE_STORAGE_FORMAT_XML, ".json": cv2.FILE_STORAGE_FORMAT_JSON}
PREVIEW_LINE_EVERY_PX = 32
PREVIEW_LINE_RGB = (0, 255, 0)


def check_storage_suffix(suffix: str) -> None:
    if suffix.lower() not in STORAGE_FORMATS:
        raise InputError(f"a calibration is written as .yml, .yaml, .xml or .json, not "
                         f"{suffix or 'a name without suffix'}")


def storage_text(rig: RawRig, report, suffix: str = ".yml") -> str:
    """A calibrated rig and its report (rig_calibration) as cv2.FileStorage text
    in the format of `suffix`: K1 D1 K2 D2 R T E F, image_width, image_height, rms,
    per_view_errors ((views, 2) px: left, right) and the views used."""
    check_storage_suffix(suffix)
    storage = cv2.FileStorage("calibration" + suffix.lower(),
                              cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY
                              | STORAGE_FORMATS[suffix.lower()])
    storage.write("image_width", int(report.image_size[0]))
    storage.write("image_height", int(report.image_size[1]))
    for name, value in (("K1", rig.left_intrinsics), ("D1", rig.left_distortion.reshape(1, -1)),
                        ("K2", rig.right_intrinsics),
                        ("D2", rig.right_distortion.reshape(1, -1)), ("R", rig.rotation),
                        ("T", rig.translation.reshape(3, 1)), ("E", report.essential),
                        ("F", report.fundamental)):
        storage.write(name, np.asarray(value, np.float64))
    storage.write("rms", float(report.rms_px))
    storage.write("per_view_errors", np.asarray(report.view_errors_px, np.float64))
    storage.write("views", ",".join(report.views_used))
    return storage.releaseAndGetString()


def ros_matrix(name: str, matrix: np.ndarray) -> str:
    rows, cols = np.atleast_2d(matrix).shape
    values = ", ".join(f"{v:.10g}" for v in np.ravel(matrix))
    return f"{name}:\n  rows: {rows}\n  cols: {cols}\n  data: [{values}]\n"


def ros_camera_info_text(camera: str, intrinsics: np.ndarray, distortion: np.ndarray,
                         rotation: np.ndarray, projection: np.ndarray,
                         size: tuple[int, int]) -> str:
    """One camera's ROS camera_info YAML, as ROS's camera_calibration saves it."""
    model = "plumb_bob" if np.size(distortion) <= 5 else "rational_polynomial"
    return (f"image_width: {size[0]}\nimage_height: {size[1]}\ncamera_name: {camera}\n"
            + ros_matrix("camera_matrix", intrinsics)
            + f"distortion_model: {model}\n"
            + ros_matrix("distortion_coefficients", np.reshape(distortion, (1, -1)))
            + ros_matrix("rectification_matrix", rotation)
            + ros_matrix("projection_matrix", projection))


def ros_texts(rig: RawRig, size: tuple[int, int]) -> dict[str, str]:
    """{'left.yaml': ..., 'right.yaml': ...}: the rig as two ROS camera_info files, with the
    rectification `--rectify` makes from the OpenCV file (alpha 0: only valid pixels)."""
    rectification = rectification_of(rig, size, alpha=0.0)
    return {"left.yaml": ros_camera_info_text("left", rig.left_intrinsics, rig.left_distortion,
                                              rectification.left_rotation,
                                              rectification.left_projection, size),
            "right.yaml": ros_camera_info_text("right", rig.right_intrinsics,
                                               rig.right_distortion,
                                               rectification.right_rotation,
                                               rectification.right_projection, size)}


def preview_image(rig: RawRig, left: np.ndarray, right: np.ndarray,
                  every_px: int = PREVIEW_LINE_EVERY_PX) -> np.ndarray:
    """(H', 2 W', 3) uint8 RGB: one raw pair rectified as `--rectify` does (alpha 0), side by
    side, with a horizontal line every `every_px` rows: a match lies on the same line."""
    rgb = [np.repeat(v[:, :, None], 3, axis=2) if v.ndim == 2 else v[:, :, :3]
           for v in (np.asarray(left, np.float32), np.asarray(right, np.float32))]
    rectified = Rectifier(rig, 0.0).rectify(*rgb)
    frame = np.clip(np.rint(np.hstack(rectified)), 0, 255).astype(np.uint8)
    frame[::every_px] = PREVIEW_LINE_RGB
    return frame
