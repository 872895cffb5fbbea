"""The ways a pair becomes a disparity map (`--method`), behind one interface.

    iresnet      the paper's network alone (stereo_cli.session)
    sgbm         OpenCV's SGBM alone, holes filled as the KITTI devkit fills them
    sgbm-fused   SGBM where its left-right check keeps a match, the network in its holes
                 (stereo_cli.methods.fusion), SGBM's range taken from the network's estimate
    sgbm-refined an initial estimate refined by the paper's DRS-net (its own trained graph,
                 whose metadata names the initial estimate it was trained on: SGBM's, or
                 sgbm-fused's), with SGBM's left-right mask as an input

Each method object has `predict(left, right, max_disp, lr_check, max_memory_bytes)`,
`run_scale(height, width, ...)` and `describe()`, as session.StereoModel has; and for
`--confidence`, `estimate(...)` (the same disparity with the signals the method knows about
each pixel) and `confidence_model(lr_check)` (stereo_cli.confidence).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from stereo_cli.confidence import masked_disparity
from stereo_cli.confidence.features import (IMAGE_SIGNALS, gross_difference, image_features,
                                            network_features, sgbm_features)
from stereo_cli.confidence.model import ConfidenceModel, models_from_json
from stereo_cli.consistency import left_right_checked
from stereo_cli.errors import InputError, ModelError, check_one_size
from stereo_cli.methods.classical import (SETTING, ClassicalMatches, SgbmSetting, block_size_for,
                                          classical_estimate, classical_matches, disparity_range,
                                          fitting_range)
from stereo_cli.methods.edges import snapped_to_image_edges
from stereo_cli.methods.fusion import fused_disparity
from stereo_cli.session import (DEFAULT_ITERATIONS, DEFAULT_PRECISION, StereoModel,
                                bundled_models_dir, checked_estimate)

METHODS = ("iresnet", "sgbm", "sgbm-fused", "sgbm-refined")
# Chosen by the rule in docs/methods.md over bench/accuracy.py's real pairs.
DEFAULT_METHOD = "sgbm-fused"
# The refinements each method's graph runs unless --iters says otherwise: the refiner was
# trained with one pass, and one scores better than two on the proxies (docs/experiments.md).
DEFAULT_ITERATIONS_OF = {"iresnet": DEFAULT_ITERATIONS, "sgbm-fused": DEFAULT_ITERATIONS,
                         "sgbm-refined": 1}
# The passes of the edge step (stereo_cli.methods.edges) sgbm-fused runs over its fused map:
# chosen by the rule in docs/methods.md ("How an edge step is to be chosen").
EDGE_PASSES = 1
# The shipped refiner was trained on sgbm-fused's map without the edge step, with SGBM in
# this setting (refiner_initialiser); a new SETTING reaches sgbm-refined only with a refiner
# retrained on it (docs/methods.md).
REFINER_EDGE_PASSES = 0
REFINER_SGBM_SETTING = SgbmSetting(5, "3-way", 8, 32, 10, 100)
# SGBM runs no graph: its confidence model, fitted by export/confidence_fit.py, is a file.
SGBM_CONFIDENCE_FILE = "confidence-sgbm.json"
# The methods that run a graph, and the method whose graph it is.
NETWORK_METHODS = {"iresnet": "iresnet", "sgbm-fused": "iresnet",
                   "sgbm-refined": "sgbm-refined"}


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


class FusedMethod:
    """`--method sgbm-fused`: the network first, SGBM over the range its estimate gives,
    then stereo_cli.methods.fusion, then `edge_passes` passes of stereo_cli.methods.edges;
    SGBM in `sgbm_setting`."""

    def __init__(self, network: StereoModel, edge_passes: int = EDGE_PASSES,
                 sgbm_setting: SgbmSetting = SETTING):
        self.network = network
        self.edge_passes = edge_passes
        self.sgbm_setting = sgbm_setting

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
    return FusedMethod(network, REFINER_EDGE_PASSES, REFINER_SGBM_SETTING)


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


def method_for(method: str, graph: StereoModel | None, network: StereoModel | None = None):
    """The object that runs `method`; `graph` is the loaded graph the method runs (None for
    sgbm): the network's, or for sgbm-refined the refiner's, with `network` where the
    refiner starts from sgbm-fused."""
    if method == "iresnet":
        return graph
    if method == "sgbm":
        return ClassicalMethod()
    if method == "sgbm-fused":
        return FusedMethod(graph)
    if method == "sgbm-refined":
        return RefinedMethod(graph, network)
    raise InputError(f"unknown method {method!r}: one of {', '.join(METHODS)}")


def initial_network(graph: StereoModel, threads: int | None = None, runtime: str = "auto",
                    pairs: int | None = None) -> StereoModel | None:
    """The shipped network a refiner's graph needs for its initial estimate (the graph it
    was trained with: i2, fp32), or None."""
    if graph.metadata.get("stereo_disp.initialiser") != "sgbm-fused":
        return None
    return StereoModel(None, DEFAULT_ITERATIONS, threads, "fp32", runtime, pairs)


@lru_cache(maxsize=4)
def cached_method(options: "ModelOptions"):
    """The method `options` load, loaded once per configuration (the Python API's cache:
    sessions are expensive to create)."""
    return options.load()


@dataclass(frozen=True)
class ModelOptions:
    """How a command runs its pairs: which method, which graph, in which engine, how each
    pair is fitted to it, and whether it gives its confidence (the --method, --model,
    --iters, --precision, --runtime, --threads, --max-disp, --lr-check, --max-memory,
    --confidence and --min-confidence options).  Plain data, so that it travels to worker
    processes."""
    model_path: str | None = None
    iterations: int | None = None  # None: the method's default (DEFAULT_ITERATIONS_OF)
    threads: int | None = None
    precision: str = DEFAULT_PRECISION
    runtime: str = "auto"
    max_disp: float | None = None
    lr_check: bool = False
    max_memory_bytes: int | None = None
    method: str = DEFAULT_METHOD
    confidence: bool = False  # give each disparity its confidence map (--confidence)
    min_confidence: float | None = None  # invalidate the pixels below it (--min-confidence)

    @property
    def wants_confidence(self) -> bool:
        """Whether pairs are run with their confidence (asked for, or to mask by)."""
        return self.confidence or self.min_confidence is not None

    def load(self, pairs: int | None = None):
        """The method, its graph loaded once for a run of `pairs` pairs; ModelError when
        confidence is wanted and it cannot give it (check_confidence)."""
        if self.method not in METHODS:
            raise InputError(f"unknown method {self.method!r}: one of {', '.join(METHODS)}")
        if self.method not in NETWORK_METHODS:
            if self.model_path:
                raise ModelError(f"--method {self.method} runs no graph: leave out --model")
            method = method_for(self.method, None)
        else:
            iterations = self.iterations or DEFAULT_ITERATIONS_OF[self.method]
            graph = StereoModel(self.model_path, iterations, self.threads, self.precision,
                                self.runtime, pairs, method=NETWORK_METHODS[self.method])
            method = method_for(self.method, graph, initial_network(graph, self.threads,
                                                                    self.runtime, pairs))
        self.check_confidence(method)
        return method

    def for_loading(self) -> "ModelOptions":
        """These options without those that only say how each pair runs (what `load`
        depends on, and so the key of `cached_method`)."""
        return replace(self, max_disp=None, lr_check=False, max_memory_bytes=None,
                       confidence=False, min_confidence=None)

    def predict(self, model, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return model.predict(left, right, self.max_disp, self.lr_check, self.max_memory_bytes)

    def check_confidence(self, model) -> None:
        """ModelError now, before any pair runs, when confidence is wanted and the loaded
        method cannot give it (a graph without signals or without a fitted model)."""
        if self.wants_confidence:
            model.confidence_model(self.lr_check)

    def estimate(self, model, left: np.ndarray, right: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """(the disparity (H, W) float32 px, NaN below --min-confidence; its confidence
        (H, W) float32 in [0, 1], or None when none is wanted)."""
        if not self.wants_confidence:
            return self.predict(model, left, right), None
        disparity, confidence = predict_with_confidence(
            model, left, right, self.max_disp, self.lr_check, self.max_memory_bytes)
        return masked_disparity(disparity, confidence, self.min_confidence), confidence

    def run_scale(self, model, height: int, width: int) -> float:
        return model.run_scale(height, width, self.max_disp, self.max_memory_bytes)
