"""Disparity error metrics, as the KITTI devkits and Middlebury SDK compute them."""
from __future__ import annotations

import numpy as np


def endpoint_metrics(prediction_px: np.ndarray, truth_px: np.ndarray) -> dict[str, float]:
    """Scene Flow style: EPE and >1/>3/>5 px (%) over pixels with finite GT (NaN = none)."""
    prediction_px = np.asarray(prediction_px, np.float64)
    truth_px = np.asarray(truth_px, np.float64)
    valid = np.isfinite(truth_px)
    error = np.abs(np.nan_to_num(prediction_px, nan=0.0)[valid] - truth_px[valid])
    if error.size == 0:
        return {"epe": float("nan"), "bad1": float("nan"), "bad3": float("nan"),
                "bad5": float("nan")}
    return {"epe": float(error.mean()), "bad1": float((error > 1).mean() * 100),
            "bad3": float((error > 3).mean() * 100), "bad5": float((error > 5).mean() * 100)}
