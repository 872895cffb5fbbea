"""`sensor_msgs/CameraInfo` to the geometry the pair command uses: a raw rig rectified with
its K, D, R and P (the same RawRig that `--rectify` makes of ROS camera_info YAML files, so the
two agree exactly), or the calibration of already rectified images from their P matrices; and
the CameraInfo of a rectified view we write."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_cli.cameras.calibration import Calibration, CalibrationError
from stereo_cli.cameras.rectify import rectified_calibration
from stereo_cli.cameras.rig import RawRig, Rectification

SOURCE = "ROS CameraInfo"
# The distortion models whose coefficients are OpenCV's (k1 k2 p1 p2 [k3 ...]).
OPENCV_MODELS = ("plumb_bob", "rational_polynomial", "")


def field(message, name: str):
    """A message's field by its ROS 2 name (`k`), or its ROS 1 name (`K`)."""
    return getattr(message, name) if hasattr(message, name) else getattr(message, name.upper())


@dataclass(frozen=True)
class CameraInfo:
    """One camera's CameraInfo as arrays: image size, distortion model and D, K (3x3),
    R (3x3, raw -> rectified) and P (3x4, the rectified projection)."""
    width: int
    height: int
    distortion_model: str
    distortion: np.ndarray
    intrinsics: np.ndarray
    rotation: np.ndarray
    projection: np.ndarray

    @property
    def is_raw(self) -> bool:
        """Whether its images need undistorting or rotating: D not all 0, or R not I."""
        return bool(np.any(self.distortion != 0)) or \
            not np.allclose(self.rotation, np.eye(3), rtol=0, atol=1e-12)

    def check_size(self, width: int, height: int, topic: str) -> None:
        """CalibrationError when its images are of another size than (width, height)."""
        if (self.width, self.height) != (width, height):
            raise CalibrationError(f"{topic}: its CameraInfo is for {self.width}x{self.height} "
                                   f"images, they are {width}x{height}")


def camera_info_of(message) -> CameraInfo:
    """A CameraInfo message (ROS 1 or ROS 2 field names) as arrays (float64, as the YAML
    reader makes them)."""
    return CameraInfo(
        int(message.width), int(message.height), str(message.distortion_model),
        np.asarray(field(message, "d"), np.float64).reshape(-1),
        np.asarray(field(message, "k"), np.float64).reshape(3, 3),
        np.asarray(field(message, "r"), np.float64).reshape(3, 3),
        np.asarray(field(message, "p"), np.float64).reshape(3, 4))


def rig_of(left: CameraInfo, right: CameraInfo) -> RawRig:
    """The raw rig of two cameras' CameraInfo: their K and D, and the rectification their R
    and P chose (as cameras.rig.read_ros_pair reads left.yaml and right.yaml)."""
    for info in (left, right):
        if info.distortion_model not in OPENCV_MODELS:
            raise CalibrationError(f"distortion model {info.distortion_model!r} is not one "
                                   "this tool undistorts (plumb_bob, rational_polynomial)")
    if (left.width, left.height) != (right.width, right.height):
        raise CalibrationError("the left and right CameraInfo differ in image size")
    size = (left.width, left.height)
    return RawRig(left.intrinsics, left.distortion, right.intrinsics, right.distortion,
                  rectification=Rectification(left.rotation, right.rotation, left.projection,
                                              right.projection, size),
                  image_size=size, source=SOURCE)


def rectified_calibration_of(left: CameraInfo, right: CameraInfo) -> Calibration:
    """The calibration of rectified images from their cameras' P matrices: f = P[0,0],
    B = -P_right[0,3] / P_right[0,0] (with P_left[0,3] = 0), doffs = cx_right - cx_left."""
    size = (left.width, left.height)
    return rectified_calibration(Rectification(np.eye(3), np.eye(3), left.projection,
                                               right.projection, size), SOURCE)


def left_projection(calibration: Calibration) -> np.ndarray:
    """The rectified left camera's P (3x4): f, f, cx, cy, no translation."""
    return np.array([[calibration.focal_px, 0, calibration.cx_px, 0],
                     [0, calibration.focal_px, calibration.cy_px, 0], [0, 0, 1, 0]],
                    np.float64)


def rectified_camera_info_fields(calibration: Calibration, width: int, height: int) -> dict:
    """The fields (by their ROS 2 names) of the CameraInfo of a rectified left view: no
    distortion, R = I, K and P of the rectified camera."""
    projection = left_projection(calibration)
    return {"width": width, "height": height, "distortion_model": "plumb_bob",
            "d": np.zeros(5), "k": projection[:, :3].reshape(-1), "r": np.eye(3).reshape(-1),
            "p": projection.reshape(-1), "binning_x": 0, "binning_y": 0}
