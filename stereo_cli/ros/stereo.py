"""A bag's stereo pairs, rectified, with their stamps and CameraInfo (`BagStereo`): the two
image topics found or named, their CameraInfo found beside them, the images paired by header
stamp, decoded, and rectified as `--rectify` rectifies a raw pair."""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_cli.cameras import Camera, camera_for
from stereo_cli.cameras.calibration import Calibration
from stereo_cli.cameras.rectify import Rectifier
from stereo_cli.errors import InputError
from stereo_cli.ros.bags import BagError, bag_kind, decoded, open_reader, read_messages
from stereo_cli.ros.camera_info import (CameraInfo, camera_info_of, rectified_calibration_of,
                                        rig_of)
from stereo_cli.ros.images import compressed_view, image_view
from stereo_cli.ros.pairing import header_stamp_ns, paired_indices, seconds_to_ns
from stereo_cli.ros.topics import (CAMERA_INFO_TYPE, COMPRESSED_TYPE, IMAGE_TYPES,
                                   camera_info_topic, is_raw_name, is_rectified_name,
                                   stereo_topic_pairs)


@dataclass(frozen=True)
class BagPair:
    """One pair of a bag: the rectified views (H, W, 3) float32 RGB 0..255, the left image's
    header stamp and bag time (ns) and frame, and the pair's calibration (None without one)."""
    left: np.ndarray
    right: np.ndarray
    stamp_ns: int
    time_ns: int
    frame_id: str
    calibration: Calibration | None


@dataclass(frozen=True)
class TopicChoice:
    """What a run reads: the left and right image topics, and where their CameraInfo is
    (None: no CameraInfo)."""
    left: str
    right: str
    left_info: str | None
    right_info: str | None


def chosen_topics(topics: dict[str, str], left: str | None, right: str | None) -> tuple:
    """(left, right) image topics: those named (each must be an image topic of the bag), else
    the bag's one pair whose names differ only in left/right; InputError listing the
    candidates otherwise.  `topics`: topic -> message type."""
    images = sorted(topic for topic, msgtype in topics.items() if msgtype in IMAGE_TYPES)
    listed = ", ".join(images) or "none"
    for name, given in (("--left", left), ("--right", right)):
        if given is not None and given not in images:
            raise InputError(f"{name} {given}: the bag has no such image topic (its image "
                             f"topics: {listed})")
    if left and right:
        return left, right
    pairs = [(a, b) for a, b in stereo_topic_pairs(images)
             if (left is None or a == left) and (right is None or b == right)]
    if len(pairs) == 1:
        return pairs[0]
    if not pairs:
        raise InputError(f"no pair of image topics named alike but for left/right; give --left "
                         f"and --right (its image topics: {listed})")
    raise InputError("several stereo pairs of image topics: give --left and --right ("
                     + "; ".join(f"{a} + {b}" for a, b in pairs) + ")")


class BagStereo:
    """The rectified pairs of a bag's two image topics, in bag order (iterate it).

    `left` / `right` name the image topics (default: the pair named alike), `left_info` /
    `right_info` their CameraInfo topics (default: beside each, as image_transport finds
    it); `slop_s` pairs stamps up to that far apart (0: equal stamps); `rectify_path`
    rectifies by a calibration file instead of the CameraInfo; `start_s` / `end_s` (seconds
    from the bag's start) and `every` choose the pairs.  Close it (or use `with`)."""

    def __init__(self, path, left: str | None = None, right: str | None = None,
                 left_info: str | None = None, right_info: str | None = None,
                 slop_s: float = 0.0, rectify_path=None, rectify_alpha: float = 0.0,
                 start_s: float = 0.0, end_s: float | None = None, every: int = 1):
        self.path = Path(path)
        self.ros2 = bag_kind(self.path) == "ros2"
        self.reader = open_reader(self.path)
        try:
            self.topics = {topic: info.msgtype for topic, info in self.reader.topics.items()}
            self.choice = self.choose(left, right, left_info, right_info)
            self.left_info, self.right_info = (self.camera_info(self.choice.left_info),
                                               self.camera_info(self.choice.right_info))
            self.rectify_path = rectify_path
            self.camera = self.camera_for(rectify_path, rectify_alpha)
            paired, self.counts = self.pair_stamps(slop_s)
            self.paired_count = len(paired)  # before --start, --end and --every
            self.pairs = self.window(paired, start_s, end_s)[::every]
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
            self.reader = None

    def choose(self, left, right, left_info, right_info) -> TopicChoice:
        left, right = chosen_topics(self.topics, left, right)
        infos = []
        for name, topic, given in (("--left-info", left, left_info),
                                   ("--right-info", right, right_info)):
            info = given or camera_info_topic(topic, self.topics[topic] == COMPRESSED_TYPE)
            if self.topics.get(info) == CAMERA_INFO_TYPE:
                infos.append(info)
            elif given:
                raise InputError(f"{name} {given}: the bag has no such CameraInfo topic")
            else:
                infos.append(None)
        return TopicChoice(left, right, *infos)

    def connections(self, *topics: str) -> list:
        return [c for c in self.reader.connections if c.topic in topics]

    def camera_info(self, topic: str | None) -> CameraInfo | None:
        """The first CameraInfo on `topic` (a calibration seldom changes within a bag)."""
        if topic is None:
            return None
        for connection, _, raw in read_messages(self.reader, self.path,
                                                self.connections(topic)):
            return camera_info_of(decoded(self.reader, self.path, raw, connection.msgtype))
        raise BagError(f"{topic}: the bag holds no message on it")

    def compressed(self, topic: str) -> bool:
        return self.topics[topic] == COMPRESSED_TYPE

    def camera_for(self, rectify_path, rectify_alpha: float) -> Camera:
        """The Camera that makes each pair rectified: --rectify's, else the CameraInfo's
        (K D R P) where they are raw and the topic is not image_rect*, else none."""
        choice, infos = self.choice, (self.left_info, self.right_info)
        if rectify_path:
            return camera_for(None, rectify_path, rectify_alpha)
        if (infos[0] is None) != (infos[1] is None):
            have, lacks = (choice.left, choice.right) if infos[0] else \
                (choice.right, choice.left)
            raise InputError(f"{have} has a CameraInfo but {lacks} has none: give "
                             "--left-info and --right-info")
        rectified_name = is_rectified_name(choice.left, self.compressed(choice.left))
        if infos[0] is None:
            if is_raw_name(choice.left, self.compressed(choice.left)) and not rectified_name:
                raise InputError(f"{choice.left} and {choice.right} are raw images without a "
                                 "CameraInfo: give --left-info/--right-info or --rectify "
                                 "CALIB, or use rectified (image_rect) topics")
            return Camera()
        if not rectified_name and (infos[0].is_raw or infos[1].is_raw):
            return Camera(None, Rectifier(rig_of(*infos)))
        return Camera()

    def calibration(self, width: int, height: int) -> Calibration | None:
        """The rectified pair's calibration (None without CameraInfo or --rectify)."""
        if self.camera.rectifier:
            return self.camera.calibration(width, height)
        if self.left_info is None:
            return None
        return rectified_calibration_of(self.left_info, self.right_info)

    def pair_stamps(self, slop_s: float) -> tuple[list, dict]:
        """([(left index, right index, left bag time ns, left stamp ns)] of the paired
        images (indices in each topic's bag order), {topic: images on it}); each image's bag
        time is kept in `times` ({topic: [ns, in bag order]})."""
        stamps = {self.choice.left: [], self.choice.right: []}
        for connection, time_ns, raw in read_messages(
                self.reader, self.path, self.connections(*stamps)):
            stamps[connection.topic].append((header_stamp_ns(raw, self.ros2), time_ns))
        left, right = stamps[self.choice.left], stamps[self.choice.right]
        self.times = {topic: [time for _, time in found] for topic, found in stamps.items()}
        pairs = paired_indices([s for s, _ in left], [s for s, _ in right],
                               seconds_to_ns(slop_s))
        if not pairs:
            slop = f"within --slop {slop_s:g} s" if slop_s else "with equal stamps (try --slop)"
            raise InputError(f"{self.path}: no left and right image {slop} ({len(left)} left, "
                             f"{len(right)} right images)")
        found = [(i, j, left[i][1], left[i][0]) for i, j in pairs]
        return sorted(found, key=lambda pair: pair[2]), {t: len(s) for t, s in stamps.items()}

    def window(self, pairs: list, start_s: float, end_s: float | None) -> list:
        """The pairs whose left image the bag holds from `start_s` to before `end_s`."""
        begin = self.reader.start_time + seconds_to_ns(start_s)
        end = self.reader.start_time + seconds_to_ns(end_s) if end_s is not None else None
        kept = [p for p in pairs if p[2] >= begin and (end is None or p[2] < end)]
        if not kept:
            raise InputError(f"{self.path}: no pair from {start_s:g} s to "
                             f"{'the end' if end_s is None else f'{end_s:g} s'}")
        return kept

    @property
    def rectified_by(self) -> str | None:
        """What rectifies the pairs: '--rectify', 'their CameraInfo', or None (none)."""
        if not self.camera.rectifier:
            return None
        return "--rectify" if self.rectify_path else "their CameraInfo"

    @property
    def unpaired(self) -> int:
        """The images of the two topics left without a partner."""
        return sum(self.counts.values()) - 2 * self.paired_count

    def view(self, connection, raw: bytes):
        """(the view (H, W, 3) float32 RGB of an image message, its header's frame_id)."""
        message = decoded(self.reader, self.path, raw, connection.msgtype)
        if connection.msgtype == COMPRESSED_TYPE:
            return compressed_view(message.format, message.data), message.header.frame_id
        return (image_view(message.encoding, int(message.height), int(message.width),
                           int(message.step), message.data, bool(message.is_bigendian)),
                message.header.frame_id)

    def __iter__(self):
        left_topic, right_topic = self.choice.left, self.choice.right
        wanted = {(left_topic, i): k for k, (i, _, _, _) in enumerate(self.pairs)}
        wanted |= {(right_topic, j): k for k, (_, j, _, _) in enumerate(self.pairs)}
        # read from the first chosen image on, each topic's count of images starting there
        start_ns = min(min(self.times[left_topic][i], self.times[right_topic][j])
                       for i, j, _, _ in self.pairs)
        seen = {topic: bisect.bisect_left(self.times[topic], start_ns)
                for topic in (left_topic, right_topic)}
        halves: dict[int, dict] = {}
        remaining = len(self.pairs)
        for connection, _, raw in read_messages(self.reader, self.path,
                                                self.connections(left_topic, right_topic),
                                                start_ns):
            index = seen[connection.topic]
            seen[connection.topic] += 1
            pair = wanted.get((connection.topic, index))
            if pair is None:
                continue
            halves.setdefault(pair, {})[connection.topic] = connection, raw
            if len(halves[pair]) == 2:
                yield self.rectified(self.pairs[pair], halves.pop(pair))
                remaining -= 1
                if not remaining:
                    return

    def rectified(self, pair: tuple, messages: dict) -> BagPair:
        """A pair's two messages ({topic: (connection, raw bytes)}) decoded, checked and
        rectified."""
        (left, frame_id), (right, _) = (self.view(*messages[topic])
                                        for topic in (self.choice.left, self.choice.right))
        if left.shape != right.shape:
            raise InputError(f"{self.choice.left} and {self.choice.right} differ in size: "
                             f"{left.shape[1]}x{left.shape[0]} and "
                             f"{right.shape[1]}x{right.shape[0]}")
        if not self.camera.rectifier:
            for info, topic in ((self.left_info, self.choice.left),
                                (self.right_info, self.choice.right)):
                if info is not None:
                    info.check_size(left.shape[1], left.shape[0], topic)
        views = self.camera.views(left, right, name=f"{self.path.name} at {pair[3]}")
        return BagPair(*views, stamp_ns=pair[3], time_ns=pair[2], frame_id=frame_id,
                       calibration=self.calibration(views[0].shape[1], views[0].shape[0]))

    def copy_into(self, writer) -> tuple[int, int]:
        """Every message of the bag, from the first pair's bag time to the last's, into
        `writer` (a bags.BagWriter) under its own topic and definition, converted where the
        generations differ; returns (how many were copied, how many of a ROS 1 type that
        ROS 2 does not know were left out)."""
        first, last = self.pairs[0][2], self.pairs[-1][2]
        copied = unknown = 0
        for connection, time_ns, raw in read_messages(self.reader, self.path,
                                                      self.reader.connections, first, last + 1):
            msgtype, store = connection.msgtype, self.reader.typestore
            if writer.ros1 == (not self.ros2):  # one generation: the bytes as they are
                data = raw
            elif writer.ros1:
                data = store.cdr_to_ros1(raw, msgtype)
            elif msgtype in writer.typestore.types:  # ROS 1 bytes into ROS 2's layout
                store = writer.typestore
                data = store.ros1_to_cdr(raw, msgtype)
            else:
                unknown += 1
                continue
            writer.write_raw(connection.topic, msgtype, time_ns, data,
                             *definition(store, msgtype, writer.ros1))
            copied += 1
        return copied, unknown


def definition(store, msgtype: str, ros1: bool) -> tuple[str, str]:
    """(message definition, digest: ROS 1's md5 or ROS 2's RIHS01) of `msgtype` in `store`."""
    if ros1:
        return store.generate_msgdef(msgtype, ros_version=1)
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


def read_pairs(path, **options):
    """Each rectified pair of a bag (BagPair), in bag order: BagStereo's `options`."""
    with BagStereo(path, **options) as bag:
        yield from bag

