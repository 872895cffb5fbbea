"""The ways a pair becomes a disparity map (`--method`), behind one interface (`Method`).

    iresnet      the paper's network alone (stereo_cli.network.session.StereoModel)
    sgbm         OpenCV's SGBM alone, holes filled as the KITTI devkit fills them (sgbm.py)
    sgbm-fused   SGBM where its left-right check keeps a match, the network in its holes
                 (sgbm_fused.py, fusion.py, edges.py), SGBM's range taken from the network's
                 estimate
    sgbm-refined an initial estimate refined by the paper's DRS-net (sgbm_refined.py: its own
                 trained graph, whose metadata names the initial estimate it was trained on:
                 SGBM's, or sgbm-fused's), with SGBM's left-right mask as an input

The rooms: classical.py (SGBM's matches and range), fusion.py, edges.py and surfaces.py (the
steps of sgbm-fused), quality.py (sgbm-fused's named settings, --quality), one module per
method, signals.py (a method's disparity with its signals and confidence), options.py (the
model options group, `ModelOptions`, which loads a method through this registry).
This front door holds the interface and the registry.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from stereo_cli.confidence.model import ConfidenceModel
from stereo_cli.errors import InputError
from stereo_cli.methods.quality import DEFAULT_QUALITY, QUALITIES, QualitySetting
from stereo_cli.methods.sgbm import ClassicalMethod
from stereo_cli.methods.sgbm_fused import (EDGE_PASSES, REFINER_SGBM_SETTING, FusedMethod,
                                           refiner_initialiser)
from stereo_cli.methods.sgbm_refined import RefinedMethod
from stereo_cli.methods.signals import all_signals, predict_with_confidence
from stereo_cli.network.session import DEFAULT_ITERATIONS, StereoModel

METHODS = ("iresnet", "sgbm", "sgbm-fused", "sgbm-refined")
# Chosen by the rule in docs/methods.md over bench/accuracy.py's real pairs.
DEFAULT_METHOD = "sgbm-fused"
# The refinements each method's graph runs unless --iters says otherwise: the refiner was
# trained with one pass, and one scores better than two on the proxies (docs/experiments.md).
DEFAULT_ITERATIONS_OF = {"iresnet": DEFAULT_ITERATIONS, "sgbm-fused": DEFAULT_ITERATIONS,
                         "sgbm-refined": 1}
# The methods that run a graph, and the method whose graph it is.
NETWORK_METHODS = {"iresnet": "iresnet", "sgbm-fused": "iresnet",
                   "sgbm-refined": "sgbm-refined"}


@runtime_checkable
class Method(Protocol):
    """What every method offers (StereoModel, ClassicalMethod, FusedMethod, RefinedMethod).
    left, right: (H, W, 3) float32 RGB 0..255, rectified; disparities (H, W) float32 px."""

    runtime: str  # the engine that runs it: 'onnxruntime', 'openvino' or 'opencv'

    def describe(self) -> str:
        """One line: the method and its engine, for the command's summary."""

    def check_pair(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise InputError unless the method takes this pair."""

    def run_scale(self, height: int, width: int, max_disp: float | None = None,
                  max_memory_bytes: int | None = None) -> float:
        """The scale (<= 1) a pair of this size runs at."""

    def predict(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None) -> np.ndarray:
        """The disparity of the pair."""

    def estimate(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 lr_check: bool = False, max_memory_bytes: int | None = None
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(`predict`'s disparity, the signals the method knows about each pixel)."""

    def confidence_model(self, lr_check: bool = False) -> ConfidenceModel:
        """The fitted model that turns `estimate`'s signals into a confidence."""


def method_for(method: str, graph: StereoModel | None, network: StereoModel | None = None,
               setting: QualitySetting = QUALITIES[DEFAULT_QUALITY]):
    """The object that runs `method`; `graph` is the loaded graph the method runs (None for
    sgbm): the network's, or for sgbm-refined the refiner's, with `network` where the
    refiner starts from sgbm-fused; sgbm-fused's steps as `setting` says (--quality: its
    network's iterations and resolution are the loaded graph's)."""
    if method == "iresnet":
        return graph
    if method == "sgbm":
        return ClassicalMethod()
    if method == "sgbm-fused":
        return FusedMethod(graph, setting.edge_passes, surface_cell_px=setting.surface_cell_px)
    if method == "sgbm-refined":
        return RefinedMethod(graph, network)
    raise InputError(f"unknown method {method!r}: one of {', '.join(METHODS)}")


__all__ = ["METHODS", "DEFAULT_METHOD", "DEFAULT_ITERATIONS_OF", "NETWORK_METHODS", "EDGE_PASSES",
           "REFINER_SGBM_SETTING", "Method", "ClassicalMethod", "FusedMethod", "RefinedMethod",
           "method_for", "refiner_initialiser",
           "predict_with_confidence", "all_signals"]
