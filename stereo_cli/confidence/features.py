"""The per-pixel signals a confidence model reads, from a disparity map, the pair, and what
the method computed on the way.  Every function is pure: (H, W) arrays in, (H, W) float32 out,
transformed so that a logistic model can weigh them (logarithms of errors and ranges)."""
from __future__ import annotations

import cv2
import numpy as np

from stereo_cli.consistency import disagreement

WINDOW_PX = 5  # the side of the square windows local signals are pooled over
DENSITY_WINDOW_PX = 15  # the window of the share of SGBM's kept matches around a pixel
HOLE_DISTANCE_CAP_PX = 16.0
LR_DIFFERENCE_CAP_PX = 64.0  # a match outside the other view counts as this far off
# How far the network's estimate may differ from sgbm-fused's map before it says anything:
# on real cameras the network is not sub-pixel precise (it agrees with SGBM's confident
# matches within 1 px on about 60 % of the OAK-D pixels), so smaller differences are its
# own error, not SGBM's.  Chosen among 0 to 4 px by export/confidence_fit.py's rule (the
# docs/experiments.md, "Confidence").
NETWORK_MARGIN_PX = 2.0


def grey(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) or (H, W) 0..255 -> (H, W) float32 mean of the channels."""
    image = np.asarray(image, np.float32)
    if image.ndim == 2:
        return image
    return cv2.transform(image, np.full((1, 3), 1 / 3, np.float32))  # far faster than .mean


def box_mean(values: np.ndarray, window_px: int = WINDOW_PX) -> np.ndarray:
    """(H, W) mean over the window_px x window_px square around each pixel (edges
    replicated)."""
    return cv2.blur(np.asarray(values, np.float32), (window_px, window_px),
                    borderType=cv2.BORDER_REPLICATE)


def texture(left_grey: np.ndarray) -> np.ndarray:
    """log(1 + the mean |horizontal grey gradient| over the window): matching needs
    horizontal texture."""
    gradient = np.abs(np.diff(left_grey, axis=1, append=left_grey[:, -1:]))
    return np.log1p(box_mean(gradient))


def match_maps(disparity_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x - d, y): the right-image coordinates (H, W) float32 each that a left-view
    disparity matches every left pixel to, as cv2.remap takes them."""
    height, width = disparity_px.shape
    columns = np.arange(width, dtype=np.float32)[None, :] - np.asarray(disparity_px, np.float32)
    rows = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, axis=1)
    return np.ascontiguousarray(columns), rows


def photometric_error(left_grey: np.ndarray, right_grey: np.ndarray, disparity_px: np.ndarray,
                      maps: tuple[np.ndarray, np.ndarray] | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(log(1 + the mean |left - right(x - d)| over the window) - `texture`, 1.0 where
    x - d falls outside the right image else 0.0): how well the estimate rebuilds the left
    view, relative to the local contrast (a normalised matching cost: the same grey-level
    error means less where the image varies more).  `maps`: match_maps(disparity_px), where
    the caller has them."""
    columns, rows = maps or match_maps(disparity_px)
    # bilinear, the nearest edge column outside (as consistency.sample_at_match samples)
    sampled = cv2.remap(np.asarray(right_grey, np.float32), columns, rows, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
    outside = (columns < 0) | (columns > disparity_px.shape[1] - 1)
    error = box_mean(cv2.absdiff(np.asarray(left_grey, np.float32), sampled))
    return np.log1p(error) - texture(left_grey), outside.astype(np.float32)


# The census transform's eight neighbours (dy, dx), one bit each, and the bits set per byte.
CENSUS_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
BITS_SET = np.array([bin(value).count("1") for value in range(256)], np.uint8)


def census(image_grey: np.ndarray) -> np.ndarray:
    """(H, W) uint8 census transform: bit k is set where the k-th of the 3x3 neighbours
    (CENSUS_NEIGHBOURS; edges replicated) is darker than the pixel."""
    height, width = image_grey.shape
    image = np.asarray(image_grey, np.float32)
    padded = cv2.copyMakeBorder(image, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    code = np.zeros((height, width), np.uint8)
    for bit, (dy, dx) in enumerate(CENSUS_NEIGHBOURS):
        darker = cv2.compare(padded[1 + dy:1 + dy + height, 1 + dx:1 + dx + width], image,
                             cv2.CMP_LT)  # 255 where darker: OpenCV's, far faster than numpy's
        code = cv2.bitwise_or(code, cv2.bitwise_and(darker, 1 << bit))
    return code


def census_cost(left_grey: np.ndarray, right_grey: np.ndarray, disparity_px: np.ndarray,
                maps: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The mean, over the window, of the Hamming distance (0..8) between the left pixel's
    census and the census of the right pixel the disparity (rounded) matches it to (the
    nearest edge column outside): a matching cost that gains and gamma between the views do
    not change.  `maps` as photometric_error's."""
    columns, rows = maps or match_maps(disparity_px)
    matched = cv2.remap(census(right_grey), columns, rows, cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_REPLICATE)
    differing = cv2.LUT(cv2.bitwise_xor(census(left_grey), matched), BITS_SET)
    return box_mean(differing.astype(np.float32))


def local_range(disparity_px: np.ndarray) -> np.ndarray:
    """log(1 + max - min of the disparity over the window): depth edges are where estimates
    err."""
    kernel = np.ones((WINDOW_PX, WINDOW_PX), np.uint8)
    disparity = np.asarray(disparity_px, np.float32)
    spread = cv2.dilate(disparity, kernel) - cv2.erode(disparity, kernel)
    return np.log1p(spread)


def median_deviation(disparity_px: np.ndarray) -> np.ndarray:
    """log(1 + |d - the median of d over the window|): an isolated value among its
    neighbours (a stray match)."""
    disparity = np.asarray(disparity_px, np.float32)
    return np.log1p(np.abs(disparity - cv2.medianBlur(disparity, WINDOW_PX)))


def kept_density(kept: np.ndarray) -> np.ndarray:
    """The share of SGBM's kept matches in the DENSITY_WINDOW_PX square around each pixel:
    a match among holes is less sure than one among matches."""
    return box_mean(np.asarray(kept, np.float32), DENSITY_WINDOW_PX)


def hole_distance(kept: np.ndarray) -> np.ndarray:
    """Distance (px, Euclidean) from each pixel to the nearest pixel SGBM did not keep, capped
    at HOLE_DISTANCE_CAP_PX and divided by it: 0 in a hole, 1 far inside a kept region."""
    kept_u8 = np.asarray(kept, bool).astype(np.uint8)
    if kept_u8.all():
        return np.ones(kept_u8.shape, np.float32)
    distance = cv2.distanceTransform(kept_u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return (np.minimum(distance, HOLE_DISTANCE_CAP_PX) / HOLE_DISTANCE_CAP_PX).astype(np.float32)


def gross_difference(a_px: np.ndarray, b_px: np.ndarray,
                     margin_px: float = NETWORK_MARGIN_PX) -> np.ndarray:
    """log(1 + max(0, |a - b| - margin_px)): two estimates' disagreement beyond what one of
    them is precise to (the network's, by NETWORK_MARGIN_PX, where it is compared with SGBM:
    within that its difference says nothing of SGBM's error on a real camera)."""
    difference = np.abs(np.asarray(a_px, np.float32) - np.asarray(b_px, np.float32))
    return np.log1p(np.maximum(difference - np.float32(margin_px), 0))


def lr_difference(left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """log(1 + |d_left(x) - d_right(x - d_left(x))|), capped at LR_DIFFERENCE_CAP_PX (the cap
    also where the match falls outside the right view)."""
    difference = np.minimum(disagreement(left_px, right_px), LR_DIFFERENCE_CAP_PX)
    return np.log1p(difference).astype(np.float32)


# Which way each signal may move the confidence: +1, the larger the surer; -1, the larger the
# less sure.  The fit keeps to these (export/confidence_fit.py), so that a signal whose
# relation to the error differs between our synthetic scenes and a real camera cannot turn
# it around.
DIRECTIONS = {"photometric": -1, "census": -1, "outside": -1, "local_range": -1,
              "median_deviation": -1, "kept_density": +1,
              "kept": +1, "hole_distance": +1, "network_difference": -1, "lr_difference": -1,
              "refinement_change_px": -1, "feature_error": -1, "correlation": +1}


IMAGE_SIGNALS = ("photometric", "census", "outside", "local_range", "median_deviation")


def image_features(left: np.ndarray, right: np.ndarray, disparity_px: np.ndarray,
                   wanted=IMAGE_SIGNALS) -> dict[str, np.ndarray]:
    """The signals every method has, those of IMAGE_SIGNALS in `wanted` (a model's features:
    the others are not computed): the photometric error (relative to the texture), the
    census matching cost, whether the match falls outside, the local range of the disparity
    and its deviation from the local median.  Texture alone is not one: it says that a
    pixel could be matched, not that it was (a patch of noise that matches nothing is all
    texture)."""
    wanted = set(wanted) & set(IMAGE_SIGNALS)
    features = {}
    if wanted & {"photometric", "census", "outside"}:
        left_grey, right_grey = grey(left), grey(right)
        maps = match_maps(disparity_px)
        if wanted & {"photometric", "outside"}:
            features["photometric"], features["outside"] = photometric_error(
                left_grey, right_grey, disparity_px, maps)
        if "census" in wanted:
            features["census"] = census_cost(left_grey, right_grey, disparity_px, maps)
    if "local_range" in wanted:
        features["local_range"] = local_range(disparity_px)
    if "median_deviation" in wanted:
        features["median_deviation"] = median_deviation(disparity_px)
    return {name: features[name] for name in IMAGE_SIGNALS if name in wanted}


def sgbm_features(kept: np.ndarray) -> dict[str, np.ndarray]:
    """SGBM's own checks: kept (its left-right check, uniqueness and speckle filter passed),
    the distance to its holes and the share of kept matches around."""
    return {"kept": np.asarray(kept, np.float32), "hole_distance": hole_distance(kept),
            "kept_density": kept_density(kept)}


def network_features(signals: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A graph's `signals` output (K, H, W) by name: its refinement change and feature error
    on a log scale, its correlation as it is."""
    features = {}
    for name, channel in zip(names, np.asarray(signals, np.float32)):
        # the two others are >= 0 by their making (absolute values)
        features[name] = channel if name == "correlation" else np.log1p(channel)
    return features
