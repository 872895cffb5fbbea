"""ConfidenceModel: the logistic model that turns a method's per-pixel signals into the
probability that the pixel's disparity is within `target_px` of the truth.  Fitted by
export/confidence_fit.py on our synthetic validation scenes; stored as JSON (a graph's
metadata `stereo_disp.confidence`, or models/confidence-sgbm.json)."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from stereo_cli.errors import ModelError

METADATA_KEY = "stereo_disp.confidence"


@dataclass(frozen=True)
class ConfidenceModel:
    """confidence = 1 / (1 + exp(-(bias + sum_i weights[i] * features[i]))), per pixel."""
    features: tuple[str, ...]
    weights: tuple[float, ...]
    bias: float
    target_px: float  # what the probability is of: |error| <= target_px
    fitted_on: str = ""

    def __call__(self, features: dict[str, np.ndarray]) -> np.ndarray:
        """(H, W) float32 in [0, 1] from the named (H, W) signals (NaN or inf in a signal
        counts as the least reliable: confidence 0 there)."""
        missing = [name for name in self.features if name not in features]
        if missing:
            raise ModelError(f"the confidence model needs signals this run lacks: "
                             f"{', '.join(missing)}")
        logit = np.full(np.shape(features[self.features[0]]), self.bias, np.float32)
        for name, weight in zip(self.features, self.weights):  # OpenCV's: a pass each
            logit = cv2.scaleAdd(np.ascontiguousarray(features[name], np.float32), weight, logit)
        unknown = ~np.isfinite(logit)
        logit[unknown] = 0
        # float32 throughout: e^-x overflows to inf past x = 88, where 1 / (1 + inf) = 0
        confidence = 1 / (1 + cv2.exp(-logit))
        confidence[unknown] = 0
        return confidence

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def sigmoid(logit: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-logit)), without overflow for large |logit|."""
    logit = np.asarray(logit, np.float64)
    return np.exp(-np.logaddexp(0.0, -logit))


def model_from(entry: dict) -> ConfidenceModel:
    """A ConfidenceModel from its JSON object; ModelError when it is not one."""
    try:
        model = ConfidenceModel(tuple(entry["features"]), tuple(float(w) for w in entry["weights"]),
                                float(entry["bias"]), float(entry["target_px"]),
                                str(entry.get("fitted_on", "")))
    except (KeyError, TypeError, ValueError) as error:
        raise ModelError(f"a confidence model that cannot be read ({error})") from None
    if len(model.features) != len(model.weights):
        raise ModelError("a confidence model whose features and weights differ in number")
    return model


def models_from_json(text: str, where: str) -> dict[str, ConfidenceModel]:
    """{variant ('sgbm-fused', 'sgbm-fused+lr', ...): model} from a JSON object of them."""
    try:
        entries = json.loads(text)
    except ValueError:
        raise ModelError(f"{where}: its confidence models are not JSON") from None
    if not isinstance(entries, dict):
        raise ModelError(f"{where}: its confidence models are not a JSON object")
    return {variant: model_from(entry) for variant, entry in entries.items()}


def variant(method: str, lr_check: bool) -> str:
    """The key a method's model is stored under: 'sgbm-fused', or 'sgbm-fused+lr' for the
    model fitted with the left-right difference among its signals."""
    return f"{method}+lr" if lr_check else method
