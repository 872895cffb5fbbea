"""Confidence: a per-pixel reliability in [0, 1] beside every disparity map (`--confidence`).

Each method names the signals it knows about a pixel (`features`: SGBM's left-right check and
how far a pixel lies from its holes, the network's feature-constancy signals from its graph's
`signals` output, the left-right difference where `--lr-check` runs, and what the images say
about the estimate), and a logistic model fitted on our synthetic validation scenes
(`export/confidence_fit.py`) turns them into the probability that the pixel's disparity is
within its target error.  The fitted models travel with the graphs (metadata
`stereo_disp.confidence`) and, for SGBM, which runs no graph, in models/confidence-sgbm.json.

    features.py        the per-pixel signals, pure numpy
    model.py           ConfidenceModel: the fitted logistic model, read and applied
    sparsification.py  the sparsification curve and its area (how confidence is judged)
"""
from __future__ import annotations

import numpy as np


def masked_disparity(disparity_px: np.ndarray, confidence: np.ndarray,
                     min_confidence: float | None) -> np.ndarray:
    """(H, W) float32: the disparity with NaN (invalid: 0 in a KITTI PNG, inf in a PFM)
    where the confidence is below min_confidence; the map itself when that is None."""
    if min_confidence is None:
        return disparity_px
    below = np.asarray(confidence) < min_confidence
    return np.where(below, np.float32(np.nan), disparity_px).astype(np.float32)
