"""Disparity error metrics, exactly as the KITTI devkits and the Middlebury SDK compute them.

All maps are (H, W) float px with NaN where there is no value (no GT, or no estimate).
"""
from __future__ import annotations

import math

import numpy as np

# The 2015 devkit's D1 outlier: error > 3 px and > 5 % of the true disparity (both strict).
D1_ERROR_PX = 3.0
D1_RELATIVE = 0.05
# The 2012 devkit's Out-Noc / Out-All thresholds, px (error strictly above each).
KITTI_2012_THRESHOLDS = (2, 3, 4, 5)
MIDDLEBURY_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)


def nearest_valid(values: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """For every element, the value of the nearest finite element at or before it and at or
    after it along `axis` (NaN where there is none): forward and backward fill, vectorised,
    in the values' own float type."""
    moved = np.moveaxis(values, axis, -1)
    length = moved.shape[-1]
    lines = moved.reshape(math.prod(moved.shape[:-1]), length)  # a copy unless axis is last
    valid = np.isfinite(lines)
    positions = np.arange(length, dtype=np.int32)
    before = np.where(valid, positions, np.int32(-1))
    np.maximum.accumulate(before, axis=1, out=before)
    after = np.minimum.accumulate(np.where(valid, positions, np.int32(length))[:, ::-1],
                                  axis=1)[:, ::-1]
    # each line padded with NaN at both ends, so that index -1 and `length` read NaN
    padded = np.full((len(lines), length + 2), np.nan, lines.dtype)
    padded[:, 1:-1] = lines
    starts = (np.arange(len(lines), dtype=np.int64) * (length + 2) + 1)[:, None]
    flat = padded.ravel()

    def take(index: np.ndarray) -> np.ndarray:
        return np.moveaxis(flat[index + starts].reshape(moved.shape), -1, axis)
    return take(before), take(after)


def interpolate_background(disparity_px: np.ndarray, dtype=np.float64) -> np.ndarray:
    """The devkit's hole filling of an estimate before scoring.

    Per row: an inner run of holes takes the smaller of its two bounding values; holes before
    the first / after the last valid pixel take that pixel's value.  Per column: rows above the
    first / below the last valid row likewise.  A row with no valid pixel between valid rows
    stays NaN.  (H, W) in, (H, W) out in `dtype` (float64, as the devkit; float32 gives the
    same values for a float32 map, faster).
    """
    d = np.array(disparity_px, dtype=dtype)
    before, after = nearest_valid(d, axis=1)
    inner = np.fmin(before, after, out=before)  # fmin: a missing side gives the other's
    np.copyto(d, inner, where=~np.isfinite(d))
    if np.isfinite(d).all():  # every row had a valid pixel: the column pass changes nothing
        return d
    above, below = nearest_valid(d, axis=0)
    outer = np.where(np.isnan(above), below, np.where(np.isnan(below), above, np.nan))
    return np.where(np.isfinite(d), d, outer)


def filled_estimate(estimate_px: np.ndarray) -> np.ndarray:
    """Background-interpolated estimate; pixels it cannot fill score as -1, as in the devkit."""
    return np.nan_to_num(interpolate_background(estimate_px), nan=-1.0)


def absolute_error(estimate_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    """|estimate - truth| over pixels with GT (1-D); estimate holes must be filled first."""
    truth = np.asarray(truth_px, np.float64)
    valid = np.isfinite(truth)
    return np.abs(np.asarray(estimate_px, np.float64)[valid] - truth[valid])


def endpoint_metrics(prediction_px: np.ndarray, truth_px: np.ndarray,
                     thresholds: tuple[float, ...] = (1, 3, 5)) -> dict[str, float]:
    """Scene Flow style: EPE and >t px (%) for each threshold, over pixels with finite GT;
    estimate holes (NaN) count as 0 px."""
    error = absolute_error(np.nan_to_num(prediction_px, nan=0.0), truth_px)
    if error.size == 0:
        return {"epe": float("nan"), **{f"bad{t:g}": float("nan") for t in thresholds}}
    return {"epe": float(error.mean()),
            **{f"bad{t:g}": float((error > t).mean() * 100) for t in thresholds}}


def d1_outliers(estimate_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    """(H, W) bool: KITTI 2015 outlier, |err| > 3 px and |err| / |gt| > 5 % (GT pixels only)."""
    truth = np.asarray(truth_px, np.float64)
    valid = np.isfinite(truth)
    error = np.abs(np.asarray(estimate_px, np.float64) - np.where(valid, truth, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        outlier = (error > D1_ERROR_PX) & (error / np.abs(truth) > D1_RELATIVE)
    return valid & outlier


def kitti2015_counts(estimate_px: np.ndarray, truth_px: np.ndarray,
                     object_map: np.ndarray | None) -> dict[str, int]:
    """Per-image counts for D1: outliers and GT pixels in bg / fg / all, for the
    interpolated estimate and for the estimated pixels only (plus the density count)."""
    truth = np.asarray(truth_px, np.float64)
    has_truth = np.isfinite(truth)
    estimated = np.isfinite(np.asarray(estimate_px, np.float64)) & has_truth
    outlier = d1_outliers(filled_estimate(estimate_px), truth)
    foreground = (np.asarray(object_map) > 0) if object_map is not None \
        else np.zeros_like(has_truth)
    counts = {}
    for region, mask in (("bg", ~foreground), ("fg", foreground), ("all", np.ones_like(has_truth))):
        counts[f"outliers_{region}"] = int((outlier & mask).sum())
        counts[f"pixels_{region}"] = int((has_truth & mask).sum())
        counts[f"outliers_est_{region}"] = int((outlier & estimated & mask).sum())
        counts[f"pixels_est_{region}"] = int((estimated & mask).sum())
    return counts


def kitti2015_summary(per_image_counts: list[dict[str, int]]) -> dict[str, float]:
    """D1-bg/fg/all (%) with counts summed over all images before dividing, as the devkit
    does; `_est` figures count only estimated pixels; density (%) of estimated GT pixels."""
    total = {k: sum(c[k] for c in per_image_counts) for k in per_image_counts[0]}

    def share(num: str, den: str) -> float:
        return 100.0 * total[num] / total[den] if total[den] else float("nan")

    result = {}
    for region in ("bg", "fg", "all"):
        result[f"D1-{region}"] = share(f"outliers_{region}", f"pixels_{region}")
        result[f"D1-{region}_est"] = share(f"outliers_est_{region}", f"pixels_est_{region}")
    result["density"] = share("pixels_est_all", "pixels_all")
    return result


def kitti2012_image(estimate_px: np.ndarray, truth_px: np.ndarray) -> dict[str, float]:
    """One image: Out (%) at 2-5 px and Avg (EPE) of the background-interpolated estimate."""
    error = absolute_error(filled_estimate(estimate_px), truth_px)
    if error.size == 0:
        return {**{f"out{t}": float("nan") for t in KITTI_2012_THRESHOLDS}, "avg": float("nan")}
    return {**{f"out{t}": float((error > t).mean() * 100) for t in KITTI_2012_THRESHOLDS},
            "avg": float(error.mean())}


def kitti2012_summary(per_image: list[dict[str, float]]) -> dict[str, float]:
    """Per-image figures averaged over images (the 2012 devkit's aggregation)."""
    return {k: float(np.nanmean([m[k] for m in per_image])) for k in per_image[0]}


def middlebury_metrics(estimate_px: np.ndarray, truth_px: np.ndarray) -> dict[str, float]:
    """bad 0.5/1/2/4 (%), avgerr, rms and the A50/A90/A95/A99 error quantiles over valid GT."""
    error = absolute_error(filled_estimate(estimate_px), truth_px)
    if error.size == 0:
        return {}
    result = {f"bad{t:g}": float((error > t).mean() * 100) for t in MIDDLEBURY_THRESHOLDS}
    result["avgerr"] = float(error.mean())
    result["rms"] = float(np.sqrt((error ** 2).mean()))
    for q in (50, 90, 95, 99):
        result[f"A{q}"] = float(np.quantile(error, q / 100))
    return result
