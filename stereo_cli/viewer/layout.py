"""What a recording holds, where: the entity paths (fixed, so that a user's own script can
log beside them; docs/viewer.md), the timelines, and each pair's arrays as the viewer takes
them.  Pure numpy: nothing here needs rerun-sdk."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from stereo_cli.cameras.calibration import Calibration, disparity_to_depth, point_cloud
from stereo_cli.colormap import Colouring

# The left rectified camera's frame, as our point clouds hold it: x right, y down, z forward
# (Rerun's "RDF").  Static.
WORLD = "world"
# A pinhole (K and the image size) where the run has a calibration: the viewer draws its
# frustum, and back-projects the depth image under it.
CAMERA = "world/camera"
LEFT_VIEW = "world/camera/left"      # the rectified left view, RGB
DEPTH = "world/camera/depth"         # depth in metres (0: none), with a calibration
POINTS = "world/points"              # the coloured point cloud, metres, with a calibration
DISPARITY = "images/disparity"       # the disparity in the colour image's colours
CONFIDENCE = "images/confidence"     # the confidence, grey 0..255 = 0..1, with --confidence
SECONDS = "run/seconds"              # the pair's time in the method, a scalar
LOG = "run/log"                      # one text line per pair: its name, method and time

FRAME_TIMELINE = "frame"  # a sequence: the pair's index (a frame's in a video)
STAMP_TIMELINE = "stamp"  # a bag's header stamps, where the run has them

# The cloud keeps every Nth row and column by default: a sixteenth of the points, about the
# size of the PNGs the recording mirrors (docs/viewer.md, "Cost").
DEFAULT_CLOUD_STRIDE = 4


@dataclass(frozen=True)
class PairView:
    """What one pair or frame shows in the viewer: its name, rectified left view (H, W, 3)
    float 0..255, disparity (H, W) px, the colour image of it (H, W, 3) uint8, its
    calibration and confidence (None without them), and the method and its time."""
    name: str
    left_rgb: np.ndarray
    disparity_px: np.ndarray
    colour_rgb: np.ndarray
    method: str
    seconds: float
    calibration: Calibration | None = None
    confidence: np.ndarray | None = None


def pinhole_matrix(calibration: Calibration) -> np.ndarray:
    """The rectified left camera's K (3, 3): focal length and principal point in pixels."""
    return np.array([[calibration.focal_px, 0.0, calibration.cx_px],
                     [0.0, calibration.focal_px, calibration.cy_px],
                     [0.0, 0.0, 1.0]])


def viewer_depth(disparity_px: np.ndarray, calibration: Calibration) -> np.ndarray:
    """Depth (H, W) float32 metres as the viewer's depth image takes it: 0 where there is
    none (disparity_to_depth's NaN)."""
    return np.nan_to_num(disparity_to_depth(disparity_px, calibration), nan=0.0)


def viewer_cloud(view: PairView, max_depth_m: float | None, stride: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) float32 metres, colours (N, 3) uint8): the pair's point cloud as the
    PLY holds it, on every `stride`th row and column."""
    return point_cloud(view.disparity_px, view.left_rgb, view.calibration, max_depth_m, stride)


def confidence_grey(confidence: np.ndarray) -> np.ndarray:
    """Confidence 0..1 (H, W) as a grey image (H, W) uint8 0..255; NaN as 0."""
    return np.rint(np.clip(np.nan_to_num(confidence), 0, 1) * 255).astype(np.uint8)


def log_line(view: PairView) -> str:
    """The pair's text line: name, method, seconds."""
    return f"{view.name}: {view.method}, {view.seconds:.3f} s"


def disparity_colours(colouring: Colouring, disparity_px: np.ndarray,
                      drawn: np.ndarray | None = None) -> np.ndarray:
    """The colour image's colours (H, W, 3) uint8, without its legend bar: `drawn` (the
    colour image the run already drew of this disparity) where it has no legend, else drawn
    anew."""
    if drawn is not None and not colouring.legend:
        return drawn
    return replace(colouring, legend=False).image(disparity_px)
