"""Depth edges moved onto the left image's edges (issue 33).

Block matching fattens a foreground surface into its background by about the block's radius:
the window that straddles the edge matches the stronger texture.  Every component we have
errs there alike, so choosing among them does not help; the image itself says where the
surface ends.  Near each jump of the disparity map (a band `BAND_RADIUS_PX` wide around it),
each pixel is given to the side of the jump, nearer (foreground) or farther (background),
whose colours it resembles: each side is modelled by the mean and variance of each channel
over the pixels of that side outside the band within `SIDE_RADIUS_PX`, and a pixel moves to
the other side only when that side's Gaussian score is better by `SWITCH_MARGIN`.  A moved
pixel takes the mean disparity of its new side's pixels there.  Box filters and element-wise
arithmetic only, so its time grows with the pixels alone.  Maps are (H, W) float32 px.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

# Chosen on the synthetic world without per-view differences and on the OAK-D pairs
# (docs/experiments.md, "Depth edges onto image edges"); never on an evaluation pair.
BAND_RADIUS_PX = 3  # how far from a jump a pixel may be fattened
JUMP_PX = 3.0  # a jump: max - min disparity within the band's window above this
SIDE_RADIUS_PX = 12  # the window that models each side's colours
SWITCH_MARGIN = 2.0  # in the score's units (squared deviations over variance, per channel)
COLOUR_VARIANCE_FLOOR = 25.0  # grey levels^2: flat regions do not make a side certain
MIN_SIDE_PIXELS = 4  # a side with fewer modelling pixels in the window takes no pixel


def window_sum(values: np.ndarray, radius_px: int) -> np.ndarray:
    """(H, W) float32: the sum of `values` over the (2r+1)^2 window at each pixel, zero
    outside the image."""
    size = 2 * radius_px + 1
    return cv2.boxFilter(values, -1, (size, size), normalize=False,
                         borderType=cv2.BORDER_CONSTANT)


def edge_band(disparity_px: np.ndarray, radius_px: int = BAND_RADIUS_PX,
              jump_px: float = JUMP_PX) -> np.ndarray:
    """(H, W) bool: the pixels within radius_px (a square window) of a disparity jump of
    more than jump_px (the window's max - min)."""
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    return cv2.dilate(disparity_px, kernel) - cv2.erode(disparity_px, kernel) > jump_px


def foreground_side(disparity_px: np.ndarray,
                    radius_px: int = SIDE_RADIUS_PX + BAND_RADIUS_PX) -> np.ndarray:
    """(H, W) bool: the pixels at or above the middle of the disparities within radius_px
    (the nearer side of the jump they lie by).  The default radius reaches from any pixel
    that models a side for a band pixel to the jump that pixel lies by, so that a modelling
    pixel's side is taken from that jump, not from a flat window (whose pixels all count as
    near)."""
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    middle = 0.5 * (cv2.dilate(disparity_px, kernel) + cv2.erode(disparity_px, kernel))
    return disparity_px >= middle


def side_model(channels: list[np.ndarray], disparity_px: np.ndarray, weights: np.ndarray,
               radius_px: int = SIDE_RADIUS_PX, variance_floor: float = COLOUR_VARIANCE_FLOOR
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One side's model at each pixel, from the pixels of that side (weights 0/1, (H, W))
    within radius_px: (how many there are, how unlike them the pixel's colour is, their mean
    disparity), each (H, W) float32.  channels: the image's (H, W) float32 planes.  The
    score: over the channels, the mean of (value - side mean)^2 / variance + log variance,
    the variance at least variance_floor (a Gaussian's negative log-likelihood up to
    constants; flat regions do not make a side certain)."""
    count = window_sum(weights, radius_px)
    inverse = 1.0 / np.maximum(count, 1e-3)
    score = np.zeros(count.shape, np.float32)
    weighted = np.empty_like(score)  # the buffers each channel reuses (in place: the step
    # runs on whole images, and a copy per operation would double its memory)
    for value in channels:
        np.multiply(weights, value, out=weighted)
        mean = window_sum(weighted, radius_px)
        mean *= inverse
        weighted *= value
        variance = window_sum(weighted, radius_px)
        variance *= inverse
        np.multiply(mean, mean, out=weighted)
        variance -= weighted
        np.maximum(variance, 0.0, out=variance)
        variance += variance_floor
        np.subtract(value, mean, out=mean)  # the deviation from the side's mean
        mean *= mean
        mean /= variance
        score += mean
        score += cv2.log(variance)
    score /= len(channels)
    np.multiply(weights, disparity_px, out=weighted)
    mean_disparity = window_sum(weighted, radius_px)
    mean_disparity *= inverse
    return count, score, mean_disparity


def snapped_to_image_edges(left: np.ndarray, disparity_px: np.ndarray) -> np.ndarray:
    """(H, W) float32: disparity_px with the pixels near its jumps given to the side whose
    colours they resemble in `left` ((H, W, 3) or (H, W), 0..255); see the module's note.
    NaN pixels stay NaN and model neither side."""
    given = np.asarray(disparity_px, np.float32)
    finite = np.isfinite(given)
    disparity = np.where(finite, given, 0).astype(np.float32)
    image = np.asarray(left, np.float32)
    image = image[..., None] if image.ndim == 2 else image
    band = edge_band(disparity) & finite
    foreground = foreground_side(disparity)
    modelling = (~band & finite).astype(np.float32)
    channels = [np.ascontiguousarray(image[..., c]) for c in range(image.shape[2])]
    with ThreadPoolExecutor(2) as pool:  # the two sides at once (numpy and OpenCV let go
        # of the GIL): about half the time on two cores
        near, far = (pool.submit(side_model, channels, disparity, modelling * side)
                     for side in (foreground, ~foreground))
        (near_count, near_score, near_disparity), (far_count, far_score, far_disparity) = \
            near.result(), far.result()
    decidable = band & (near_count >= MIN_SIDE_PIXELS) & (far_count >= MIN_SIDE_PIXELS)
    to_far = decidable & foreground & (far_score + SWITCH_MARGIN < near_score)
    to_near = decidable & ~foreground & (near_score + SWITCH_MARGIN < far_score)
    out = given.copy()
    out[to_far], out[to_near] = far_disparity[to_far], near_disparity[to_near]
    return out
