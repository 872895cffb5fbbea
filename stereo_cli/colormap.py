"""Colour images of disparity maps (`--colormap`, `--color-range`, `--legend`;
`stereo_cli.colorize`), and the KITTI devkit's disparity colours and error images.

turbo (the default) and magma are perceptual maps (OpenCV's tables), gray a plain ramp, kitti
the devkit's disp_to_color.  The scale runs from 0 to the 99th percentile of the valid
disparities unless a range is given, so that a few false near matches do not set it; invalid
pixels are black.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stereo_cli.errors import InputError
from stereo_cli.metrics import D1_ERROR_PX, D1_RELATIVE

COLORMAPS = ("turbo", "kitti", "magma", "gray")
DEFAULT_COLORMAP = "turbo"
OPENCV_COLORMAPS = {"turbo": cv2.COLORMAP_TURBO, "magma": cv2.COLORMAP_MAGMA}
ROBUST_PERCENTILE = 99.0  # the default scale's top: this percentile of the valid disparities
LEGEND_HEIGHT_PX = 44  # the colour bar and its tick labels, under the image
LEGEND_BAR_PX = 14
LEGEND_TICKS = 6  # about this many ticks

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


def valid_disparities(disparity_px: np.ndarray) -> np.ndarray:
    """The finite, non-negative values of a map (what a colour image shows)."""
    d = np.asarray(disparity_px, np.float64)
    return d[np.isfinite(d) & (d >= 0)]


def check_color_range(color_range) -> tuple[float, float]:
    """(MIN, MAX) px as floats; InputError for MIN >= MAX or a negative value."""
    low, high = (float(v) for v in color_range)
    if not (np.isfinite(low) and np.isfinite(high)) or low < 0 or high < 0:
        raise InputError(f"--color-range {low:g} {high:g}: disparities are 0 or more")
    if low >= high:
        raise InputError(f"--color-range {low:g} {high:g}: MIN must be below MAX")
    return low, high


def robust_range(disparity_px: np.ndarray) -> tuple[float, float]:
    """(0, the ROBUST_PERCENTILE-th percentile of the valid disparities), (0, 1) when that is
    0 or there are none."""
    valid = valid_disparities(disparity_px)
    top = float(np.percentile(valid, ROBUST_PERCENTILE)) if valid.size else 0.0
    return 0.0, top if top > 0 else 1.0


def colorize(disparity_px: np.ndarray, colormap: str = DEFAULT_COLORMAP,
             color_range: tuple[float, float] | None = None) -> np.ndarray:
    """(H, W) px (NaN/inf/negative = invalid) -> (H, W, 3) uint8 RGB in `colormap` (one of
    COLORMAPS), MIN..MAX of `color_range` (default robust_range) mapped to the map's ends and
    clipped there; invalid pixels black."""
    if colormap not in COLORMAPS:
        raise InputError(f"unknown colormap {colormap!r}: one of {', '.join(COLORMAPS)}")
    low, high = check_color_range(color_range) if color_range is not None \
        else robust_range(disparity_px)
    d = np.asarray(disparity_px, np.float64)
    valid = np.isfinite(d) & (d >= 0)
    if colormap == "kitti":
        rgb = disparity_to_colour(np.where(valid, np.maximum(d - low, 0.0), np.nan), high - low)
    else:
        levels = np.rint(255 * np.clip((np.where(valid, d, low) - low) / (high - low), 0, 1))
        levels = levels.astype(np.uint8)
        if colormap == "gray":
            rgb = np.repeat(levels[:, :, None], 3, axis=2)
        else:
            rgb = cv2.applyColorMap(levels, OPENCV_COLORMAPS[colormap])[:, :, ::-1].copy()
    rgb[~valid] = 0
    return rgb


def nice_ticks(low: float, high: float, count: int = LEGEND_TICKS) -> list[float]:
    """Round values (1, 2 or 5 x 10^k apart, about `count` of them) from low to high."""
    raw = (high - low) / max(count - 1, 1)
    power = 10 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw - 1e-12)
    first = math.ceil(low / step - 1e-9) * step
    ticks = []
    value = first
    while value <= high + 1e-9 * step:
        ticks.append(round(value, 10))
        value += step
    return ticks


def tick_label(value: float) -> str:
    return f"{value:.10g}" if abs(value - round(value)) > 1e-9 else str(int(round(value)))


def tick_x(value: float, low: float, high: float, width: int) -> int:
    """The column (0..width-1) of the bar that shows `value`."""
    return int(round((value - low) / (high - low) * (width - 1)))


def legend_bar(width: int, colormap: str, color_range: tuple[float, float],
               depth_of=None, unit: str = "px") -> np.ndarray:
    """(LEGEND_HEIGHT_PX, width, 3) uint8 RGB: the colour bar of the range, with disparity
    ticks labelled in `unit`; with `depth_of` (px -> m, e.g. a calibration's depth), the
    ticks are labelled with the depth at them too."""
    low, high = color_range
    ramp = np.linspace(low, high, width)[None, :].repeat(LEGEND_BAR_PX, axis=0)
    legend = np.full((LEGEND_HEIGHT_PX, width, 3), 255, np.uint8)
    legend[:LEGEND_BAR_PX] = colorize(ramp, colormap, (low, high))
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.35
    for value in nice_ticks(low, high):
        x = tick_x(value, low, high, width)
        legend[LEGEND_BAR_PX:LEGEND_BAR_PX + 4, x] = 0
        labels = [f"{tick_label(value)} {unit}".rstrip()]
        if depth_of is not None:
            depth = float(depth_of(value))
            labels.append(f"{depth:.3g} m" if np.isfinite(depth) and depth > 0 else "far")
        for line, label in enumerate(labels):
            (text_width, _), _ = cv2.getTextSize(label, font, scale, 1)
            left = int(np.clip(x - text_width // 2, 0, max(width - text_width, 0)))
            cv2.putText(legend, label, (left, LEGEND_BAR_PX + 16 + 13 * line), font, scale,
                        (0, 0, 0), 1, cv2.LINE_AA)
    return legend


@dataclass(frozen=True)
class Colouring:
    """How a command colours its disparity maps (--colormap, --color-range, --legend): one
    range for every file when `color_range` is given, else each map's robust_range."""
    colormap: str = DEFAULT_COLORMAP
    color_range: tuple[float, float] | None = None
    legend: bool = False

    def image(self, disparity_px: np.ndarray, depth_of=None) -> np.ndarray:
        """The colour image (H, W, 3) uint8 RGB, with its legend under it when asked (depth
        labels with `depth_of`, px -> m)."""
        scale = self.color_range or robust_range(disparity_px)
        rgb = colorize(disparity_px, self.colormap, scale)
        if not self.legend:
            return rgb
        return np.vstack([rgb, legend_bar(rgb.shape[1], self.colormap, scale, depth_of)])
