"""The messages a bag run writes per pair, as stereo_image_proc and depth_image_proc write
theirs: `stereo_msgs/DisparityImage`, an organised `sensor_msgs/PointCloud2` (x y z rgb,
NaN where a pixel has no point), 32FC1 depth and confidence images, and the rectified left
view with its CameraInfo.  The arrays are made by pure functions; `MessageMaker` fills them
into the output's own message classes (ROS 1 and ROS 2 name some fields differently)."""
from __future__ import annotations

import numpy as np

from stereo_cli.cameras.calibration import Calibration, cloud_depth
from stereo_cli.ros.camera_info import rectified_camera_info_fields
from stereo_cli.io.files import view_pixels
from stereo_cli.ros.images import float_image_fields, rgb_image_fields
from stereo_cli.ros.pairing import NANOSECONDS

MIN_DISPARITY_PX = 0.0  # every method searches from 0
# The cloud's point: x y z and rgb (0x00RRGGBB as a float32's bits), 16 bytes.
POINT = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


def ros_disparity(disparity_px: np.ndarray, calibration: Calibration | None) -> np.ndarray:
    """A disparity map as a DisparityImage holds it: d + doffs (so that Z = f T / d), and
    invalid pixels (not finite, or below 0) at MIN_DISPARITY_PX - 1, as stereo_image_proc
    marks them."""
    doffs = calibration.doffs_px if calibration else 0.0
    shifted = np.asarray(disparity_px, np.float32) + np.float32(doffs)
    return np.where(valid_disparities(disparity_px), shifted,
                    np.float32(MIN_DISPARITY_PX - 1)).astype(np.float32)


def valid_disparities(disparity_px: np.ndarray) -> np.ndarray:
    """(H, W) bool: the disparities a DisparityImage holds as valid (finite, 0 or more)."""
    disparity_px = np.asarray(disparity_px)
    return np.isfinite(disparity_px) & (np.nan_to_num(disparity_px, nan=-1) >= 0)


def valid_window(disparity_px: np.ndarray) -> tuple[int, int, int, int]:
    """(x_offset, y_offset, width, height) of the box holding every valid disparity (finite,
    0 or more); all 0 where none is."""
    valid = valid_disparities(disparity_px)
    rows, columns = np.nonzero(valid.any(axis=1))[0], np.nonzero(valid.any(axis=0))[0]
    if not rows.size:
        return 0, 0, 0, 0
    return (int(columns[0]), int(rows[0]), int(columns[-1] - columns[0] + 1),
            int(rows[-1] - rows[0] + 1))


def packed_rgb(view: np.ndarray) -> np.ndarray:
    """(H, W) uint32 0x00RRGGBB of a view (H, W, 3) RGB (float32 0..255, or uint8), as PCL
    packs rgb."""
    rgb = view_pixels(view).astype(np.uint32)
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]


def organised_cloud(disparity_px: np.ndarray, left_rgb: np.ndarray, calibration: Calibration,
                    max_depth_m: float | None = None) -> np.ndarray:
    """(H, W) POINT records: the point of each pixel that the PLY cloud holds (computed as
    cameras.calibration.point_cloud computes it, for every pixel at once), x y z NaN at the
    others; rgb everywhere."""
    height, width = disparity_px.shape
    z = cloud_depth(disparity_px, calibration, max_depth_m)
    rows, columns = np.arange(height)[:, None], np.arange(width)[None, :]
    cloud = np.empty((height, width), POINT)
    cloud["x"] = (columns - calibration.cx_px) * z / calibration.focal_px
    cloud["y"] = (rows - calibration.cy_px) * z / calibration.focal_px
    cloud["z"] = z
    cloud["rgb"] = packed_rgb(left_rgb)
    return cloud


def fields_of(names, values: dict) -> dict:
    """`values` (by ROS 2 field names) keyed by a message's field `names` (ROS 1 names some
    K, D, T), with ROS 1's header counter `seq` at 0."""
    given = {name.lower(): value for name, value in values.items()}
    return {name: 0 if name == "seq" else given[name.lower()] for name in names}


class MessageMaker:
    """Our messages in a bag's own message classes (`typestore`: a rosbags type store, whose
    `fielddefs` name each type's fields), stamped and framed as the left image."""

    def __init__(self, typestore):
        self.typestore = typestore

    def make(self, msgtype: str, **values):
        names = [name for name, _ in self.typestore.fielddefs[msgtype][1]]
        return self.typestore.types[msgtype](**fields_of(names, values))

    def header(self, stamp_ns: int, frame_id: str):
        time = self.make("builtin_interfaces/msg/Time", sec=stamp_ns // NANOSECONDS,
                         nanosec=stamp_ns % NANOSECONDS)
        return self.make("std_msgs/msg/Header", stamp=time, frame_id=frame_id)

    def image(self, header, fields: dict):
        return self.make("sensor_msgs/msg/Image", header=header, **fields)

    def disparity(self, header, disparity_px: np.ndarray, calibration: Calibration | None,
                  max_disparity_px: float, delta_d_px: float):
        """The DisparityImage: 32FC1 (ros_disparity), f and T (0 without a calibration),
        the range searched, its step and the valid window."""
        x, y, width, height = valid_window(disparity_px)
        window = self.make("sensor_msgs/msg/RegionOfInterest", x_offset=x, y_offset=y,
                           height=height, width=width, do_rectify=False)
        return self.make(
            "stereo_msgs/msg/DisparityImage", header=header,
            image=self.image(header, float_image_fields(ros_disparity(disparity_px,
                                                                       calibration))),
            f=calibration.focal_px if calibration else 0.0,
            t=calibration.baseline_m if calibration else 0.0, valid_window=window,
            min_disparity=MIN_DISPARITY_PX, max_disparity=max_disparity_px,
            delta_d=delta_d_px)

    def cloud(self, header, cloud: np.ndarray):
        """The PointCloud2 of organised_cloud's records: fields x y z rgb, all float32."""
        point_fields = [self.make("sensor_msgs/msg/PointField", name=name, offset=4 * index,
                                  datatype=FLOAT32, count=1)
                        for index, name in enumerate(("x", "y", "z", "rgb"))]
        height, width = cloud.shape
        return self.make("sensor_msgs/msg/PointCloud2", header=header, height=height,
                         width=width, fields=point_fields, is_bigendian=False,
                         point_step=POINT.itemsize, row_step=POINT.itemsize * width,
                         data=np.ascontiguousarray(cloud).view(np.uint8).reshape(-1),
                         is_dense=False)

    def float_image(self, header, values: np.ndarray):
        return self.image(header, float_image_fields(values))

    def rgb_image(self, header, view: np.ndarray):
        return self.image(header, rgb_image_fields(view))

    def camera_info(self, header, calibration: Calibration, width: int, height: int):
        roi = self.make("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0,
                        width=0, do_rectify=False)
        return self.make("sensor_msgs/msg/CameraInfo", header=header, roi=roi,
                         **rectified_camera_info_fields(calibration, width, height))
