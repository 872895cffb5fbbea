"""`--method sgbm-fused` (the default): the network first, SGBM over the range its estimate
gives, SGBM kept where its left-right check holds and the network in its holes
(stereo_cli.methods.fusion), then the edge step (stereo_cli.methods.edges) and the surface
step (stereo_cli.methods.surfaces)."""
from __future__ import annotations

import numpy as np

from stereo_cli.confidence.features import gross_difference, sgbm_features
from stereo_cli.confidence.model import ConfidenceModel
from stereo_cli.consistency import left_right_checked
from stereo_cli.methods.classical import (SETTING, ClassicalMatches, SgbmSetting,
                                          classical_matches, disparity_range, fitting_range)
from stereo_cli.methods.edges import snapped_to_image_edges
from stereo_cli.methods.fusion import fused_disparity
from stereo_cli.methods.surfaces import CELL_PX, surfaces_fitted
from stereo_cli.network.session import StereoModel, checked_estimate

# The passes of the edge step (stereo_cli.methods.edges) sgbm-fused runs over its fused map:
# chosen by the rule in docs/methods.md ("How an edge step is to be chosen").
EDGE_PASSES = 1
# The surface step's grid (stereo_cli.methods.surfaces; None: no surface step): chosen by
# the rule in docs/methods.md ("How a surface step is to be chosen").
SURFACE_CELL_PX = CELL_PX
# The shipped refiner was trained on sgbm-fused's map without the edge step, with SGBM in
# this setting (refiner_initialiser); a new SETTING reaches sgbm-refined only with a refiner
# retrained on it (docs/methods.md).
REFINER_EDGE_PASSES = 0
REFINER_SGBM_SETTING = SgbmSetting(5, "3-way", 8, 32, 10, 100)


class FusedMethod:
    """`--method sgbm-fused`: the network first, SGBM over the range its estimate gives,
    then stereo_cli.methods.fusion, then `edge_passes` passes of stereo_cli.methods.edges,
    then stereo_cli.methods.surfaces over cells of `surface_cell_px` (None: no surface
    step); SGBM in `sgbm_setting`."""

    def __init__(self, network: StereoModel, edge_passes: int = EDGE_PASSES,
                 sgbm_setting: SgbmSetting = SETTING,
                 surface_cell_px: int | None = SURFACE_CELL_PX):
        self.network = network
        self.edge_passes = edge_passes
        self.sgbm_setting = sgbm_setting
        self.surface_cell_px = surface_cell_px

    @property
    def runtime(self) -> str:
        return self.network.runtime

    def describe(self) -> str:
        return f"sgbm-fused: OpenCV SGBM + {self.network.describe()}"

    def run_scale(self, height: int, width: int, max_disp: float | None = None,
                  max_memory_bytes: int | None = None) -> float:
        return self.network.run_scale(height, width, max_disp, max_memory_bytes)

    def check_pair(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise InputError unless the network takes the pair (SGBM takes any it takes)."""
        self.network.check_pair(left, right)

    def fused(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
              max_memory_bytes: int | None = None) -> tuple[np.ndarray, ClassicalMatches]:
        """(the fused map (H, W) float32 px, SGBM's matches it was made from)."""
        network_px = self.network.predict(left, right, max_disp, False, max_memory_bytes)
        return self.fused_with(left, right, network_px, max_disp)

    def fused_with(self, left: np.ndarray, right: np.ndarray, network_px: np.ndarray,
                   max_disp: float | None = None) -> tuple[np.ndarray, ClassicalMatches]:
        """As `fused`, given the network's estimate."""
        num_disparities = fitting_range(disparity_range(network_px, max_disp), left.shape[1])
        classical = classical_matches(left, right, num_disparities, self.sgbm_setting)
        fused = fused_disparity(classical, network_px)
        for _ in range(self.edge_passes):
            fused = snapped_to_image_edges(left, fused)
        if self.surface_cell_px:
            fused = surfaces_fitted(left, fused, classical.kept, self.surface_cell_px)
        return fused, classical

    def estimate(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 lr_check: bool = False, max_memory_bytes: int | None = None
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(`predict`'s disparity; the signals: SGBM's checks, the network's graph's, how far
        the network's estimate is from the fused map, and the left-right difference when
        lr_check)."""
        self.check_pair(left, right)
        network_px, signals = self.network.estimate(left, right, max_disp, False,
                                                    max_memory_bytes)
        fused, classical = self.fused_with(left, right, network_px, max_disp)
        features = {**signals, **sgbm_features(classical.kept),
                    "network_difference": gross_difference(network_px, fused)}
        return checked_estimate(fused, features,
                                lambda a, b: self.fused(a, b, max_disp, max_memory_bytes)[0],
                                left, right, lr_check)

    def confidence_model(self, lr_check: bool = False) -> ConfidenceModel:
        return self.network.confidence_model(lr_check, "sgbm-fused")

    def predict(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None) -> np.ndarray:
        """(H, W) float32 px; with lr_check the whole method also runs on the mirrored
        views and what the two disagree on is refilled (stereo_cli.consistency)."""
        def match(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return self.fused(a, b, max_disp, max_memory_bytes)[0]
        self.check_pair(left, right)
        return left_right_checked(match, left, right) if lr_check else match(left, right)


def refiner_initialiser(network: StereoModel) -> FusedMethod:
    """sgbm-fused over `network` as the shipped refiner was trained on its map (without the
    edge step, SGBM in its setting): what the command, its training and export.adapt start a
    refiner from."""
    return FusedMethod(network, REFINER_EDGE_PASSES, REFINER_SGBM_SETTING,
                       surface_cell_px=None)
