"""`--method sgbm`: OpenCV's SGBM alone (stereo_cli.methods.classical), its holes filled as
the KITTI devkit fills them, with its confidence model read from a file."""
from __future__ import annotations

import numpy as np

from stereo_cli.confidence.features import sgbm_features
from stereo_cli.confidence.model import ConfidenceModel, models_from_json
from stereo_cli.errors import ModelError, check_one_size
from stereo_cli.methods.classical import (SETTING, ClassicalMatches, SgbmSetting, block_size_for,
                                          classical_estimate)
from stereo_cli.network.session import bundled_models_dir

# SGBM runs no graph: its confidence model, fitted by export/confidence_fit.py, is a file.
SGBM_CONFIDENCE_FILE = "confidence-sgbm.json"


class ClassicalMethod:
    """`--method sgbm`: SGBM over the scene's range (estimated by SGBM on the pair shrunk
    4x, within max_disp), its holes filled from the background."""

    runtime = "opencv"

    def __init__(self, sgbm_setting: SgbmSetting = SETTING):
        self.sgbm_setting = sgbm_setting
        self.confidence_models = None  # models/confidence-sgbm.json, read on first use
        self.searched: int | None = None  # the disparities the last pair searched

    def describe(self) -> str:
        """'OpenCV SGBM (3-way)' (its mode), with the range the last pair searched once one
        ran."""
        if self.searched is None:
            return f"OpenCV SGBM ({self.sgbm_setting.mode})"
        return f"OpenCV SGBM ({self.sgbm_setting.mode}, searched 0-{self.searched - 1} px)"

    def matches(self, left: np.ndarray, right: np.ndarray, max_disp: float | None
                ) -> ClassicalMatches:
        """SGBM over the pair's range (classical_estimate), the range kept for describe()."""
        classical = classical_estimate(left, right, max_disp, self.sgbm_setting)
        self.searched = classical.num_disparities
        return classical

    def run_scale(self, height: int, width: int, max_disp: float | None = None,
                  max_memory_bytes: int | None = None) -> float:
        return 1.0

    def check_pair(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise InputError unless left and right are one size SGBM can take."""
        check_one_size(left, right)
        block_size_for(*left.shape[:2], self.sgbm_setting)

    def predict(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None) -> np.ndarray:
        """(H, W) float32 px.  lr_check changes nothing: SGBM checks both views itself."""
        return self.matches(left, right, max_disp).filled()

    def estimate(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 lr_check: bool = False, max_memory_bytes: int | None = None
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(`predict`'s disparity, SGBM's checks as signals)."""
        classical = self.matches(left, right, max_disp)
        return classical.filled(), sgbm_features(classical.kept)

    def confidence_model(self, lr_check: bool = False) -> ConfidenceModel:
        """The model of models/confidence-sgbm.json (lr_check adds nothing to SGBM's own)."""
        path = bundled_models_dir() / SGBM_CONFIDENCE_FILE
        if self.confidence_models is None:
            try:
                text = path.read_text()
            except OSError:
                raise ModelError(f"{path}: SGBM's confidence model is missing") from None
            self.confidence_models = models_from_json(text, str(path))
        if "sgbm" not in self.confidence_models:
            raise ModelError(f"{path}: holds no confidence model for sgbm")
        return self.confidence_models["sgbm"]
