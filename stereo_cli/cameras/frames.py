"""One frame holding both views, as ZED and most USB stereo cameras (and 3D photos) give them:
side by side (left half | right half) or top and bottom (left view above)."""
from __future__ import annotations

import numpy as np

from stereo_cli.errors import InputError

FRAME_LAYOUTS = ("sbs", "top-bottom")


def split_frame(frame: np.ndarray, layout: str, name: str = "frame"
                ) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) views of `frame` (H, W[, C]): its halves side by side ('sbs') or top
    and bottom ('top-bottom'); InputError when the halves would differ in size."""
    height, width = frame.shape[:2]
    if layout == "sbs":
        if width % 2:
            raise InputError(f"{name}: a side-by-side frame has an even width, this one is "
                             f"{width} px")
        halves = frame[:, : width // 2], frame[:, width // 2:]
    elif layout == "top-bottom":
        if height % 2:
            raise InputError(f"{name}: a top-bottom frame has an even height, this one is "
                             f"{height} px")
        halves = frame[: height // 2], frame[height // 2:]
    else:
        raise ValueError(f"unknown frame layout {layout!r}")
    return np.ascontiguousarray(halves[0]), np.ascontiguousarray(halves[1])
