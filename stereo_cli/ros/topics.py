"""Which topics of a bag are the stereo pair, where their CameraInfo is, where the results go,
and whether a topic holds raw or rectified images: by the names ROS's drivers and
image_transport give them."""
from __future__ import annotations

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
# image_transport's transports: a topic's compressed stream is <topic>/<transport>
TRANSPORTS = ("compressed", "compressedDepth", "theora", "ffmpeg")


def stereo_topic_pairs(image_topics) -> list[tuple[str, str]]:
    """Every (left, right) of `image_topics` whose names differ only where one says `left`
    and the other `right` (/stereo/left/image_raw and /stereo/right/image_raw), sorted."""
    topics = set(image_topics)
    pairs = set()
    for topic in topics:
        start = topic.find("left")
        while start >= 0:
            partner = topic[:start] + "right" + topic[start + len("left"):]
            if partner in topics:
                pairs.add((topic, partner))
            start = topic.find("left", start + 1)
    return sorted(pairs)


def base_topic(topic: str, compressed: bool) -> str:
    """The image topic a transport's topic carries: /ns/image_raw for /ns/image_raw/compressed
    (a CompressedImage's), else the topic itself."""
    head, _, last = topic.rpartition("/")
    return head if compressed and last in TRANSPORTS and head else topic


def camera_info_topic(topic: str, compressed: bool = False) -> str:
    """The CameraInfo beside an image topic, as image_transport finds it: /ns/camera_info for
    /ns/image_raw and for /ns/image_raw/compressed."""
    head = base_topic(topic, compressed).rpartition("/")[0]
    return f"{head}/camera_info"


def is_rectified_name(topic: str, compressed: bool = False) -> bool:
    """Whether the topic's name says its images are rectified (image_rect, image_rect_color,
    as image_proc names them)."""
    return base_topic(topic, compressed).rpartition("/")[2].startswith("image_rect")


def is_raw_name(topic: str, compressed: bool = False) -> bool:
    """Whether the topic's name says its images are raw (image_raw, image_color_raw)."""
    return "raw" in base_topic(topic, compressed).rpartition("/")[2]


def output_namespace(left_topic: str, right_topic: str) -> str:
    """The namespace the results go under: the two topics' common leading names ('/stereo' of
    /stereo/left/image_raw and /stereo/right/image_raw), '' where they share none."""
    common = []
    for left, right in zip(left_topic.strip("/").split("/"), right_topic.strip("/").split("/")):
        if left != right:
            break
        common.append(left)
    return "".join(f"/{name}" for name in common)
