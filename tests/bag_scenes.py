"""Bags written for the tests by rosbags itself (ROS 1, ROS 2 sqlite3 and mcap), holding stereo
image topics and their CameraInfo as drivers record them."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT

START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 100_000_000  # 10 Hz


@dataclass(frozen=True)
class CameraModel:
    """One camera's CameraInfo: K (3x3), D, R (3x3) and P (3x4)."""
    intrinsics: np.ndarray
    distortion: np.ndarray
    rotation: np.ndarray
    projection: np.ndarray
    size: tuple[int, int]


def rectified_cameras(size, focal=500.0, baseline=0.1):
    """A rectified pair's CameraInfo (no distortion, R = I)."""
    width, height = size
    k = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
    left_p = np.hstack([k, np.zeros((3, 1))])
    right_p = left_p.copy()
    right_p[0, 3] = -focal * baseline
    return (CameraModel(k, np.zeros(5), np.eye(3), left_p, size),
            CameraModel(k, np.zeros(5), np.eye(3), right_p, size))


def raw_cameras(size):
    """A raw rig's CameraInfo: distortion, and a small rotation into the rectified frame."""
    left, right = rectified_cameras(size)
    rotation, _ = cv2.Rodrigues(np.array([0.002, -0.003, 0.001]))
    return (CameraModel(left.intrinsics, np.array([-0.05, 0.01, 0.0, 0.0, 0.0]), rotation,
                        left.projection, size),
            CameraModel(right.intrinsics, np.array([-0.04, 0.008, 0.0, 0.0, 0.0]),
                        rotation.T, right.projection, size))


def sample_views(count: int, size=None):
    """The sample pair, panned by 3 px per frame, BGR uint8."""
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    if size:
        left, right = cv2.resize(left, size), cv2.resize(right, size)
    return [(np.roll(left, 3 * i, axis=1), np.roll(right, 3 * i, axis=1)) for i in range(count)]


@dataclass
class BagScene:
    """What write_bag records: the views (BGR uint8), under `namespace`/left|right/`image`;
    `encoding` (or 'jpeg' / 'png' for CompressedImage), the cameras (None: no CameraInfo),
    the right stamps' lag and any extra left images with no partner."""
    views: list
    namespace: str = "/stereo"
    image: str = "image_rect"
    encoding: str = "bgr8"
    cameras: tuple | None = None
    right_lag_ns: int = 0
    unpartnered_left: int = 0
    frame_id: str = "stereo_left_optical"
    stamps: list = field(default_factory=list)

    def topic(self, side: str) -> str:
        base = f"{self.namespace}/{side}/{self.image}"
        return f"{base}/compressed" if self.encoding in ("jpeg", "png") else base


def typestore_for(path: Path):
    return get_typestore(Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE)


def open_writer(path: Path, storage: str = "sqlite3"):
    if path.suffix == ".bag":
        writer = Writer1(path)
    else:
        writer = Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP
                         if storage == "mcap" else StoragePlugin.SQLITE3)
    writer.open()
    return writer


def message_maker(store):
    from stereo_cli.ros.messages import MessageMaker

    return MessageMaker(store)


def image_message(maker, header, encoding: str, bgr: np.ndarray):
    """An Image (or CompressedImage for 'jpeg' / 'png') of a BGR uint8 view in `encoding`."""
    if encoding in ("jpeg", "png"):
        ok, data = cv2.imencode(f".{'jpg' if encoding == 'jpeg' else 'png'}", bgr)
        return maker.make("sensor_msgs/msg/CompressedImage", header=header, format=encoding,
                          data=data.reshape(-1))
    pixels = encoded_pixels(bgr, encoding)
    height, width = pixels.shape[:2]
    return maker.make("sensor_msgs/msg/Image", header=header, height=height, width=width,
                      encoding=encoding, is_bigendian=0,
                      step=pixels.strides[0], data=np.ascontiguousarray(pixels).view(
                          np.uint8).reshape(-1))


def encoded_pixels(bgr: np.ndarray, encoding: str) -> np.ndarray:
    if encoding in ("bgr8", "8UC3"):
        return bgr
    if encoding == "rgb8":
        return bgr[:, :, ::-1].copy()
    if encoding in ("mono8", "8UC1"):
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    if encoding == "mono16":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257
    if encoding == "32FC1":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)
    if encoding.startswith("bayer_"):
        return mosaic(bgr[:, :, ::-1], encoding[6:10])
    raise ValueError(encoding)


def mosaic(rgb: np.ndarray, pattern: str) -> np.ndarray:
    """The Bayer mosaic of an RGB image, `pattern` its top-left 2x2 tile ('rggb', ...)."""
    channel = {"r": 0, "g": 1, "b": 2}
    out = np.zeros(rgb.shape[:2], np.uint8)
    for index, colour in enumerate(pattern):
        row, column = divmod(index, 2)
        out[row::2, column::2] = rgb[row::2, column::2, channel[colour]]
    return out


def camera_info_message(maker, header, camera: CameraModel):
    width, height = camera.size
    roi = maker.make("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0,
                     width=0, do_rectify=False)
    return maker.make("sensor_msgs/msg/CameraInfo", header=header, height=height, width=width,
                      distortion_model="plumb_bob", d=camera.distortion,
                      k=camera.intrinsics.reshape(-1), r=camera.rotation.reshape(-1),
                      p=camera.projection.reshape(-1), binning_x=0, binning_y=0, roi=roi)


def write_bag(path: Path, scene: BagScene, storage: str = "sqlite3") -> Path:
    """The scene recorded into a new bag at `path` (ROS 1 for .bag)."""
    store = typestore_for(path)
    maker = message_maker(store)
    writer = open_writer(path, storage)
    serialise = store.serialize_ros1 if path.suffix == ".bag" else store.serialize_cdr
    connections = {}

    def write(topic, time_ns, message):
        if topic not in connections:
            connections[topic] = writer.add_connection(topic, message.__msgtype__,
                                                       typestore=store)
        writer.write(connections[topic], time_ns, serialise(message, message.__msgtype__))

    for index, (left, right) in enumerate(scene.views):
        stamp = START_NS + index * PERIOD_NS
        scene.stamps.append(stamp)
        for side, view, lag in (("left", left, 0), ("right", right, scene.right_lag_ns)):
            header = maker.header(stamp + lag, scene.frame_id.replace("left", side))
            write(scene.topic(side), stamp + lag, image_message(maker, header, scene.encoding,
                                                               view))
            if scene.cameras:
                camera = scene.cameras[0 if side == "left" else 1]
                write(f"{scene.namespace}/{side}/camera_info", stamp + lag,
                      camera_info_message(maker, header, camera))
    for extra in range(scene.unpartnered_left):
        stamp = START_NS + (len(scene.views) + extra) * PERIOD_NS + PERIOD_NS // 2
        header = maker.header(stamp, scene.frame_id)
        write(scene.topic("left"), stamp, image_message(maker, header, scene.encoding,
                                                        scene.views[0][0]))
    writer.close()
    return path
