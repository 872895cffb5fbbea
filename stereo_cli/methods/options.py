"""The model options group: which method, which graph, in which engine, how each pair is
fitted to it, and whether it gives its confidence; built once by the click layer (or
`stereo_cli.predict`) and loaded into the method object once per run."""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from stereo_cli.confidence import masked_disparity
from stereo_cli.errors import InputError, ModelError
from stereo_cli.methods import (DEFAULT_ITERATIONS_OF, DEFAULT_METHOD, METHODS, NETWORK_METHODS,
                                method_for)
from stereo_cli.methods.quality import DEFAULT_QUALITY, QUALITY_METHOD, quality_setting
from stereo_cli.methods.sgbm_refined import initial_network
from stereo_cli.methods.signals import predict_with_confidence
from stereo_cli.network.session import DEFAULT_PRECISION, StereoModel


@lru_cache(maxsize=4)
def cached_method(options: "ModelOptions"):
    """The method `options` load, loaded once per configuration (the Python API's cache:
    sessions are expensive to create)."""
    return options.load()


@dataclass(frozen=True)
class ModelOptions:
    """How a command runs its pairs: which method, which graph, in which engine, how each
    pair is fitted to it, and whether it gives its confidence (the --method, --quality,
    --model, --iters, --precision, --runtime, --threads, --max-disp, --lr-check, --max-memory,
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
    quality: str = DEFAULT_QUALITY  # sgbm-fused's setting (stereo_cli.methods.quality)

    @property
    def wants_confidence(self) -> bool:
        """Whether pairs are run with their confidence (asked for, or to mask by)."""
        return self.confidence or self.min_confidence is not None

    def load(self, pairs: int | None = None):
        """The method, its graph loaded once for a run of `pairs` pairs; ModelError when
        confidence is wanted and it cannot give it (check_confidence)."""
        if self.method not in METHODS:
            raise InputError(f"unknown method {self.method!r}: one of {', '.join(METHODS)}")
        setting = quality_setting(self.quality, self.method)
        if self.method not in NETWORK_METHODS:
            if self.model_path:
                raise ModelError(f"--method {self.method} runs no graph: leave out --model")
            method = method_for(self.method, None)
        else:
            fused = self.method == QUALITY_METHOD
            iterations = self.iterations or (setting.iterations if fused else
                                             DEFAULT_ITERATIONS_OF[self.method])
            graph = StereoModel(self.model_path, iterations, self.threads, self.precision,
                                self.runtime, pairs, method=NETWORK_METHODS[self.method],
                                resolution=setting.network_resolution if fused else 1.0)
            method = method_for(self.method, graph, initial_network(graph, self.threads,
                                                                    self.runtime, pairs),
                                setting)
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
