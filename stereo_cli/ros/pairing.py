"""Left and right images paired by their header stamps: exactly (message_filters'
ExactTime), or each with its nearest partner within a slop (as its ApproximateTime pairs two
topics); and the stamp read from a message's bytes without decoding its image."""
from __future__ import annotations

import numpy as np

from stereo_cli.errors import InputError

NANOSECONDS = 1_000_000_000


def header_stamp_ns(raw: bytes, ros2: bool) -> int:
    """The header stamp (ns) of a serialised Image or CompressedImage, whose first field is
    its std_msgs/Header.  ROS 1: seq uint32, then secs and nsecs uint32 little-endian.  ROS 2
    (CDR): a 4-byte encapsulation header (its second byte 1 for little-endian), then sec int32
    and nanosec uint32."""
    if len(raw) < 12:
        raise InputError(f"an image message of {len(raw)} bytes has no header")
    if ros2:
        order = "<" if raw[1] & 1 else ">"
        seconds, nanoseconds = np.frombuffer(raw[4:12], np.dtype(f"{order}i4")).tolist()
        nanoseconds &= 0xFFFFFFFF  # nanosec is unsigned
    else:
        seconds, nanoseconds = np.frombuffer(raw[4:12], np.dtype("<u4")).tolist()
    return int(seconds) * NANOSECONDS + int(nanoseconds)


def nearest_indices(stamps: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """For each of `targets`, the index into sorted `stamps` of the nearest one (the earlier
    on a tie)."""
    after = np.clip(np.searchsorted(stamps, targets), 0, len(stamps) - 1)
    before = np.clip(after - 1, 0, len(stamps) - 1)
    take_before = np.abs(targets - stamps[before]) <= np.abs(stamps[after] - targets)
    return np.where(take_before, before, after)


def paired_indices(left_stamps_ns, right_stamps_ns, slop_ns: int = 0) -> list[tuple[int, int]]:
    """(left index, right index) of each pair, in the left stamps' order: a left and a right
    image pair when each is the other's nearest in stamp and they lie at most `slop_ns`
    apart (0: equal stamps).  No image is paired twice."""
    left = np.asarray(left_stamps_ns, np.int64)
    right = np.asarray(right_stamps_ns, np.int64)
    if not left.size or not right.size:
        return []
    left_order, right_order = np.argsort(left, kind="stable"), np.argsort(right, kind="stable")
    left_sorted, right_sorted = left[left_order], right[right_order]
    partner_of_left = nearest_indices(right_sorted, left_sorted)
    partner_of_right = nearest_indices(left_sorted, right_sorted)
    mutual = partner_of_right[partner_of_left] == np.arange(left_sorted.size)
    close = np.abs(right_sorted[partner_of_left] - left_sorted) <= slop_ns
    return [(int(left_order[i]), int(right_order[partner_of_left[i]]))
            for i in np.nonzero(mutual & close)[0]]


def seconds_to_ns(seconds: float) -> int:
    """Seconds (a --slop, --start or --end) as integer nanoseconds."""
    return int(round(seconds * NANOSECONDS))
