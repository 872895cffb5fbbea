"""A method's disparity with every signal a confidence model may read, and with its
confidence (stereo_cli.confidence): what `--confidence` runs and export/confidence_fit.py
fits on."""
from __future__ import annotations

import numpy as np

from stereo_cli.confidence.features import IMAGE_SIGNALS, image_features


def predict_with_confidence(method, left: np.ndarray, right: np.ndarray,
                            max_disp: float | None = None, lr_check: bool = False,
                            max_memory_bytes: int | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
    """(the method's disparity (H, W) float32 px, as `predict` gives it; its confidence
    (H, W) float32 in [0, 1], higher = more reliable)."""
    model = method.confidence_model(lr_check)
    disparity, signals = all_signals(method, left, right, max_disp, lr_check, max_memory_bytes,
                                     model.features)
    return disparity, model(signals)


def all_signals(method, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None,
                wanted=IMAGE_SIGNALS) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(the method's disparity, the signals a confidence model may read: the method's own
    (`estimate`) and the images' among `wanted` (confidence.features.image_features: all of
    them unless a model's features say which)), as the command computes them and
    export/confidence_fit.py fits on them."""
    disparity, signals = method.estimate(left, right, max_disp, lr_check, max_memory_bytes)
    return disparity, {**signals, **image_features(left, right, disparity, wanted)}
