"""The KITTI devkit's disparity colours and error images."""
from __future__ import annotations

import numpy as np

from stereo_cli.metrics import D1_ERROR_PX, D1_RELATIVE

# (R, G, B, weight) rows of the devkit's disp_to_color; weights sum to 1000.
DISPARITY_COLOURS = np.array([
    (0, 0, 0, 114), (0, 0, 1, 185), (1, 0, 0, 114), (1, 0, 1, 174),
    (0, 1, 0, 114), (0, 1, 1, 185), (1, 1, 0, 114), (1, 1, 1, 0)], dtype=np.float64)

# Error-image bins of n = min(err / 3, 20 err / |gt|): lower bound and RGB colour.
ERROR_BINS = np.array([0, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1, 2, 4, 8, 16])
ERROR_COLOURS = np.array([
    (49, 54, 149), (69, 117, 180), (116, 173, 209), (171, 217, 233), (224, 243, 248),
    (254, 224, 144), (253, 174, 97), (244, 109, 67), (215, 48, 39), (165, 0, 38)], np.uint8)


def disparity_to_colour(disparity_px: np.ndarray, max_disp: float | None = None) -> np.ndarray:
    """(H, W) px (NaN/inf/negative = invalid) -> (H, W, 3) uint8 RGB, the devkit colormap.

    max_disp defaults to the map's own largest valid value; invalid pixels are black.
    """
    d = np.asarray(disparity_px, dtype=np.float64)
    valid = np.isfinite(d) & (d >= 0)
    if max_disp is None:
        max_disp = float(d[valid].max()) if valid.any() else 1.0
    v = np.clip(np.where(valid, d, 0.0) / max(max_disp, 1e-12), 0.0, 1.0)
    weights = DISPARITY_COLOURS[:-1, 3] / DISPARITY_COLOURS[:, 3].sum()
    starts = np.concatenate([[0.0], np.cumsum(weights)[:-1]])
    index = np.clip(np.searchsorted(starts, v, side="right") - 1, 0, len(weights) - 1)
    fraction = np.clip((v - starts[index]) / weights[index], 0.0, 1.0)[..., None]
    colour = ((1 - fraction) * DISPARITY_COLOURS[index, :3]
              + fraction * DISPARITY_COLOURS[index + 1, :3])
    rgb = np.floor(255 * colour + 1e-9).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def error_image(estimate_px: np.ndarray, truth_all_px: np.ndarray,
                truth_noc_px: np.ndarray | None = None) -> np.ndarray:
    """Devkit-style (KITTI 2015) error image, (H, W, 3) uint8 RGB.

    Colour by n = min(err/3, 20 err/|gt|); pixels with GT only in the all-pixels map (the
    occluded ones) are darkened to half; pixels without GT are black; each GT pixel away
    from the border paints a 3x3 block, in the devkit's order.  NaN = no GT / no estimate.
    """
    truth = np.asarray(truth_all_px, np.float64)
    estimate = np.asarray(estimate_px, np.float64)
    has_truth = np.isfinite(truth)
    error = np.abs(np.nan_to_num(estimate, nan=0.0) - np.nan_to_num(truth, nan=0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.minimum(error / D1_ERROR_PX, error / (D1_RELATIVE * np.abs(truth)))
    n = np.nan_to_num(n, nan=0.0, posinf=np.inf)
    colours = ERROR_COLOURS[np.searchsorted(ERROR_BINS, n, side="right") - 1].astype(np.float64)
    if truth_noc_px is not None:
        occluded = has_truth & ~np.isfinite(np.asarray(truth_noc_px, np.float64))
        colours[occluded] *= 0.5
    colours = colours.astype(np.uint8)
    height, width = truth.shape
    image = np.zeros((height, width, 3), np.uint8)
    # The devkit's loop: centres v = 1..H-2, u = 1..W-2 in row-major order, each with GT
    # painting its 3x3 block, a later block over an earlier one.  So a pixel shows the last
    # centre (row-major) around it; offsets of the centre in ascending row-major order,
    # later ones overwriting, give exactly that.
    centre = np.zeros_like(has_truth)
    centre[1:-1, 1:-1] = has_truth[1:-1, 1:-1]
    rows, cols = np.nonzero(centre)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):  # the centre at (row + dy, col + dx) of the painted pixel
            image[rows - dy, cols - dx] = colours[rows, cols]
    return image
