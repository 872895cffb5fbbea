"""A run's results written into a bag, pair by pair, under the namespace of its input topics
(`/stereo` for /stereo/left/image_raw): the topics stereo_image_proc publishes, and depth and
confidence images beside them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_cli.cameras.calibration import disparity_to_depth
from stereo_cli.ros.bags import BagWriter
from stereo_cli.io.files import view_pixels
from stereo_cli.ros.messages import MessageMaker, organised_cloud
from stereo_cli.ros.stereo import BagPair

# topic (under the namespace) -> what it holds; docs/ros.md describes each
TOPICS = {
    "disparity": "stereo_msgs/DisparityImage",
    "points2": "sensor_msgs/PointCloud2 (with a calibration)",
    "left/image_rect_color": "sensor_msgs/Image, the rectified left view (rgb8)",
    "left/camera_info": "sensor_msgs/CameraInfo of the rectified left view",
    "depth/image": "sensor_msgs/Image 32FC1, metres (--depth)",
    "depth/camera_info": "sensor_msgs/CameraInfo of the depth image (--depth)",
    "confidence/image": "sensor_msgs/Image 32FC1, 0..1 (--confidence)",
}


@dataclass(frozen=True)
class ResultTopics:
    """What each pair writes: under `namespace`, the disparity (in steps of `delta_d_px`),
    the point cloud (no farther than `max_depth_m`), and the depth and confidence where
    asked for."""
    namespace: str
    delta_d_px: float
    max_depth_m: float | None = None
    depth: bool = False
    confidence: bool = False

    def topic(self, name: str) -> str:
        return f"{self.namespace}/{name}"


def write_results(writer: BagWriter, topics: ResultTopics, pair: BagPair,
                  disparity_px: np.ndarray, max_disparity_px: float,
                  confidence: np.ndarray | None = None) -> int:
    """One pair's messages (its disparity searched up to `max_disparity_px`), stamped and
    framed as its left image and written at its bag time; returns how many were written."""
    maker = MessageMaker(writer.typestore)
    header = maker.header(pair.stamp_ns, pair.frame_id)
    calibration = pair.calibration
    height, width = disparity_px.shape
    left_pixels = view_pixels(pair.left)  # rounded once, for the view and the cloud
    messages = [("disparity", maker.disparity(header, disparity_px, calibration,
                                              max_disparity_px, topics.delta_d_px)),
                ("left/image_rect_color", maker.rgb_image(header, left_pixels))]
    if calibration is not None:
        info = maker.camera_info(header, calibration, width, height)
        messages += [("left/camera_info", info),
                     ("points2", maker.cloud(header, organised_cloud(
                         disparity_px, left_pixels, calibration, topics.max_depth_m)))]
        if topics.depth:
            messages += [("depth/image", maker.float_image(
                header, disparity_to_depth(disparity_px, calibration))),
                ("depth/camera_info", info)]
    if topics.confidence and confidence is not None:
        messages.append(("confidence/image", maker.float_image(header, confidence)))
    for name, message in messages:
        writer.write(topics.topic(name), pair.time_ns, message)
    return len(messages)
