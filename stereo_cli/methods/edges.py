"""Depth edges moved onto the left image's edges (issue 33).

Block matching fattens a foreground surface into its background by about the block's radius:
the window that straddles the edge matches the stronger texture.  Every component we have
errs there alike, so choosing among them does not help; the image itself says where the
surface ends.  Near each jump of the disparity map (a band `BAND_RADIUS_PX` wide around it),
each pixel is given to the side of the jump, nearer (foreground) or farther (background),
whose colours it resembles: each side is modelled by the mean and variance of each channel
over the pixels of that side outside the band within `SIDE_RADIUS_PX`, and a pixel moves to
the other side only when that side's Gaussian score is better by `SWITCH_MARGIN`.  A moved
pixel takes the mean disparity of its new side's pixels there.  Box filters only, so its
time grows with the pixels alone.  Maps are (H, W) float32 px.
"""
from __future__ import annotations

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


def moment_planes(image: np.ndarray, disparity_px: np.ndarray) -> list[np.ndarray]:
    """What a side's model sums over its window, per pixel: 1, the disparity, each channel of
    image (H, W, C) and each channel squared, as (H, W, 4) float32 groups (zero-padded; one
    box filter over four channels is about twice as fast as four over one)."""
    planes = [np.ones(disparity_px.shape, np.float32), disparity_px] + \
        [image[..., c] for c in range(image.shape[2])] + \
        [image[..., c] ** 2 for c in range(image.shape[2])]
    planes += [np.zeros(disparity_px.shape, np.float32)] * (-len(planes) % 4)
    return [np.dstack(planes[k:k + 4]) for k in range(0, len(planes), 4)]


def window_sums_at(groups: list[np.ndarray], weights: np.ndarray, radius_px: int,
                   at: np.ndarray) -> np.ndarray:
    """(N, 4 x groups) float32: each plane of `groups` times weights (H, W), summed over the
    (2r+1)^2 window (zero outside the image), at the pixels `at` (flat indices)."""
    size = 2 * radius_px + 1
    weighted = np.empty_like(groups[0])
    sums = []
    for group in groups:
        np.multiply(group, weights[..., None], out=weighted)
        summed = cv2.boxFilter(weighted, -1, (size, size), normalize=False,
                               borderType=cv2.BORDER_CONSTANT)
        sums.append(summed.reshape(-1, 4)[at])
    return np.concatenate(sums, axis=1)


def edge_band(disparity_px: np.ndarray, radius_px: int = BAND_RADIUS_PX,
              jump_px: float = JUMP_PX) -> np.ndarray:
    """(H, W) bool: the pixels within radius_px (a square window) of a disparity jump of
    more than jump_px (the window's max - min)."""
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    return cv2.dilate(disparity_px, kernel) - cv2.erode(disparity_px, kernel) > jump_px


def foreground_side(disparity_px: np.ndarray, radius_px: int = SIDE_RADIUS_PX) -> np.ndarray:
    """(H, W) bool: the pixels at or above the middle of the disparities within radius_px
    (the nearer side of the jump they lie by)."""
    kernel = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    middle = 0.5 * (cv2.dilate(disparity_px, kernel) + cv2.erode(disparity_px, kernel))
    return disparity_px >= middle


def side_model(image: np.ndarray, groups: list[np.ndarray], weights: np.ndarray,
               at: tuple[np.ndarray, np.ndarray], radius_px: int = SIDE_RADIUS_PX,
               variance_floor: float = COLOUR_VARIANCE_FLOOR
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One side's model at the pixels `at` (flat indices), from the pixels of that
    side (weights 0/1, (H, W)) within radius_px, groups being moment_planes(image, the
    disparity): (how many there are, how unlike them each pixel's colour is, their mean
    disparity), each (N,) float32.  The score: over the channels of image (H, W, C), the mean
    of (value - side mean)^2 / variance + log variance, the variance at least variance_floor
    (a Gaussian's negative log-likelihood up to constants; flat regions do not make a side
    certain)."""
    sums = window_sums_at(groups, weights, radius_px, at)
    channels = image.shape[2]
    count = sums[:, 0]
    count_safe = np.maximum(count, 1e-3)
    score = np.zeros(count.shape, np.float32)
    for c in range(channels):
        mean = sums[:, 2 + c] / count_safe
        variance = np.maximum(sums[:, 2 + channels + c] / count_safe - mean * mean, 0.0) \
            + variance_floor
        score += (image[..., c].reshape(-1)[at] - mean) ** 2 / variance + np.log(variance)
    return count, score / channels, sums[:, 1] / count_safe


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
    at = np.flatnonzero(band)
    foreground = foreground_side(disparity)
    modelling = (~band & finite).astype(np.float32)
    groups = moment_planes(image, disparity)
    near_count, near_score, near_disparity = side_model(image, groups,
                                                        modelling * foreground, at)
    far_count, far_score, far_disparity = side_model(image, groups,
                                                     modelling * ~foreground, at)
    decidable = (near_count >= MIN_SIDE_PIXELS) & (far_count >= MIN_SIDE_PIXELS)
    is_near = foreground.reshape(-1)[at]
    to_far = decidable & is_near & (far_score + SWITCH_MARGIN < near_score)
    to_near = decidable & ~is_near & (near_score + SWITCH_MARGIN < far_score)
    values = given.reshape(-1)[at]
    values[to_far], values[to_near] = far_disparity[to_far], near_disparity[to_near]
    out = given.copy()
    out.reshape(-1)[at] = values
    return out
