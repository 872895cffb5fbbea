"""`--method sgbm-refined`: an initial estimate (SGBM's, or sgbm-fused's map) refined by the
paper's DRS-net in its own trained graph, with SGBM's left-right mask as an input."""
from __future__ import annotations

import numpy as np

from stereo_cli.confidence.features import network_features, sgbm_features
from stereo_cli.confidence.model import ConfidenceModel
from stereo_cli.consistency import left_right_checked
from stereo_cli.errors import ModelError
from stereo_cli.methods.classical import classical_estimate
from stereo_cli.methods.sgbm_fused import REFINER_SGBM_SETTING, refiner_initialiser
from stereo_cli.network.session import (DEFAULT_ITERATIONS, StereoModel, checked_estimate)


class RefinedMethod:
    """`--method sgbm-refined`: the initial estimate the refiner's graph was trained on
    (SGBM over its coarse pass's range, holes filled, as `sgbm`; or `sgbm-fused`'s map, which
    needs `network`), then the refiner's graph on the pair, that estimate and SGBM's
    left-right mask."""

    def __init__(self, refiner: StereoModel, network: StereoModel | None = None):
        self.refiner = refiner
        if refiner.metadata.get("stereo_disp.method") != "sgbm-refined":
            raise ModelError(f"{refiner.path}: not a graph for --method sgbm-refined")
        self.initialiser = refiner.metadata.get("stereo_disp.initialiser", "sgbm")
        if self.initialiser not in ("sgbm", "sgbm-fused"):
            raise ModelError(f"{refiner.path}: refines an initial estimate this version does "
                             f"not make ({self.initialiser})")
        if self.initialiser == "sgbm-fused" and network is None:
            raise ModelError(f"{refiner.path}: refines sgbm-fused's map, which needs the "
                             "network's graph")
        self.fused = refiner_initialiser(network) if self.initialiser == "sgbm-fused" else None

    @property
    def runtime(self) -> str:
        return self.refiner.runtime

    def describe(self) -> str:
        start = self.fused.describe() if self.fused else "OpenCV SGBM"
        return f"sgbm-refined: {self.refiner.describe()} over {start}"

    def run_scale(self, height: int, width: int, max_disp: float | None = None,
                  max_memory_bytes: int | None = None) -> float:
        return 1.0

    def check_pair(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise InputError unless the refiner's graph takes the pair."""
        self.refiner.check_pair(left, right)

    def predict(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None) -> np.ndarray:
        """(H, W) float32 px; lr_check as for sgbm-fused."""
        def match(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return self.refiner.run(*self.refiner_inputs(a, b, max_disp, max_memory_bytes))
        self.check_pair(left, right)
        return left_right_checked(match, left, right) if lr_check else match(left, right)

    def refiner_inputs(self, left: np.ndarray, right: np.ndarray, max_disp: float | None,
                       max_memory_bytes: int | None) -> tuple[np.ndarray, ...]:
        """(left, right, the initial estimate, SGBM's kept mask as 0/1 float32): what the
        refiner's graph takes."""
        if self.fused:
            initial, classical = self.fused.fused(left, right, max_disp, max_memory_bytes)
        else:
            classical = classical_estimate(left, right, max_disp, REFINER_SGBM_SETTING)
            initial = classical.filled()
        return left, right, initial, classical.kept.astype(np.float32)

    def estimate(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 lr_check: bool = False, max_memory_bytes: int | None = None
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(`predict`'s disparity, the refiner's graph's signals and SGBM's checks, and the
        left-right difference when lr_check)."""
        self.check_pair(left, right)
        inputs = self.refiner_inputs(left, right, max_disp, max_memory_bytes)
        refined, signals = self.refiner.run_with_signals(*inputs)
        features = {**network_features(signals, self.refiner.signal_names),
                    **sgbm_features(inputs[3] > 0)}
        # the mirrored views as `predict` runs them (lr_check=False: one view each)
        return checked_estimate(refined, features,
                                lambda a, b: self.predict(a, b, max_disp, False,
                                                          max_memory_bytes),
                                left, right, lr_check)

    def confidence_model(self, lr_check: bool = False) -> ConfidenceModel:
        return self.refiner.confidence_model(lr_check)


def initial_network(graph: StereoModel, threads: int | None = None, runtime: str = "auto",
                    pairs: int | None = None) -> StereoModel | None:
    """The shipped network a refiner's graph needs for its initial estimate (the graph it
    was trained with: i2, fp32), or None."""
    if graph.metadata.get("stereo_disp.initialiser") != "sgbm-fused":
        return None
    return StereoModel(None, DEFAULT_ITERATIONS, threads, "fp32", runtime, pairs)
