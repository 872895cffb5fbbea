"""The ONNX model: find it, load it once in a CPU runtime (stereo_cli.network.runtimes), run it on a
pair.  A graph serves one method (its metadata says which): `iresnet` (inputs left, right) or
`sgbm-refined` (left, right and SGBM's estimate: initial, kept)."""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from stereo_cli.confidence.features import lr_difference, network_features
from stereo_cli.confidence.model import METADATA_KEY, models_from_json, variant
from stereo_cli.consistency import consistent_disparity, left_right_checked, right_view_disparity
from stereo_cli.errors import InputError, ModelError, check_one_size
from stereo_cli.network.memory import memory_budget, scale_to_fit
from stereo_cli.network.runtimes import load_graph

DEFAULT_ITERATIONS = 2
# The metadata every graph of export/onnx_export.py carries.
OUR_METADATA = {"stereo_disp.format", "stereo_disp.preset", "stereo_disp.iterations",
                "stereo_disp.max_disparity_px"}
DEFAULT_PRESET = "eighth"  # the preset of the graphs shipped in models/
SHIPPED_REFINER = "fused-refiner-eighth"  # the preset of the sgbm-refined graphs shipped
# The graph inputs of each method whose graph it is (a refiner without the mask input has no
# `kept`), and the shipped graphs' names before -iN.
GRAPH_INPUTS = {"iresnet": (["left", "right"],),
                "sgbm-refined": (["left", "right", "initial", "kept"],
                                 ["left", "right", "initial"])}
SHIPPED_GRAPHS = {"iresnet": f"iresnet-{DEFAULT_PRESET}", "sgbm-refined": SHIPPED_REFINER}
PRECISIONS = ("fp32", "int8")
# int8 becomes the default only when bench/accuracy.py shows it within 0.05 px EPE of fp32.
DEFAULT_PRECISION = "fp32"


def bundled_models_dir() -> Path:
    """The folder of shipped graphs: stereo_cli/models in an installed wheel, else the
    repository's models/ (a source checkout or an editable install)."""
    package = Path(__file__).resolve().parents[1]  # stereo_cli/
    installed = package / "models"
    return installed if installed.is_dir() else package.parent / "models"


def bundled_model_path(iterations: int = DEFAULT_ITERATIONS,
                       precision: str = DEFAULT_PRECISION, method: str = "iresnet") -> Path:
    """Path of the shipped graph of `method` with `iterations` refinements at `precision`."""
    suffix = "" if precision == "fp32" else f"-{precision}"
    name = f"{SHIPPED_GRAPHS[method]}-i{iterations}{suffix}.onnx"
    path = bundled_models_dir() / name
    if not path.is_file():
        what = "" if method == "iresnet" else f"{method} "
        raise ModelError(f"no shipped {what}model for {iterations} iterations ({precision}) "
                         f"at {path}")
    return path


class StereoModel:
    """A stereo-disp graph loaded once in onnxruntime or OpenVINO; create once, call many
    times.  `runtime` 'auto' takes OpenVINO where it is installed, unless `pairs` says that
    too few pairs will be run to repay its compilation (stereo_cli.network.runtimes)."""

    def __init__(self, path: str | os.PathLike | None = None,
                 iterations: int = DEFAULT_ITERATIONS, threads: int | None = None,
                 precision: str = DEFAULT_PRECISION, runtime: str = "auto",
                 pairs: int | None = None, method: str = "iresnet", resolution: float = 1.0):
        if not 0 < resolution <= 1:
            raise InputError(f"the network's resolution is {resolution}: a fraction in (0, 1]")
        self.resolution = resolution  # of each pair's size the network runs at, at most
        self.path = Path(path) if path else bundled_model_path(iterations, precision, method)
        if not self.path.is_file():
            raise ModelError(f"{self.path}: no such model file")
        self.graph = load_graph(self.path, runtime, threads, pairs)
        self.metadata = self.graph.metadata
        serves = self.metadata.get("stereo_disp.method", "iresnet")  # older graphs: iresnet
        if not OUR_METADATA <= set(self.metadata) or \
                self.graph.input_names not in GRAPH_INPUTS.get(serves, ()):
            raise ModelError(f"{self.path}: an ONNX graph, but not a stereo-disp model")
        if serves != method:
            raise ModelError(f"{self.path}: a graph for --method {serves}, not {method}")
        # the channels of the graph's `signals` output (export/onnx_export.py); () without one
        self.signal_names = tuple(
            n for n in self.metadata.get("stereo_disp.signals", "").split(",") if n
        ) if "signals" in self.graph.output_names else ()
        self.confidence_models = None  # read from the metadata on first use

    @property
    def runtime(self) -> str:
        """'onnxruntime' or 'openvino': the engine that runs the graph."""
        return self.graph.name

    @property
    def iterations(self) -> int:
        return int(self.metadata.get("stereo_disp.iterations", 0))

    @property
    def max_disparity_px(self) -> float:
        """The largest disparity the network's correlation can see, in input pixels."""
        return float(self.metadata.get("stereo_disp.max_disparity_px", 160))

    @property
    def min_size(self) -> int:
        return int(self.metadata.get("stereo_disp.min_size", 16))

    def describe(self) -> str:
        """Short name for logs: 'iresnet-eighth-i2.onnx (eighth, i2)'."""
        at = f", at {self.resolution:g}x" if self.resolution < 1 else ""
        return (f"{self.path.name} ({self.metadata.get('stereo_disp.preset', '?')}, "
                f"i{self.iterations}, {self.precision}, {self.runtime}{at})")

    @property
    def precision(self) -> str:
        return self.metadata.get("stereo_disp.precision", "fp32")

    def check_pair(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise InputError unless left and right are one size the model accepts."""
        check_one_size(left, right)
        height, width = left.shape[:2]
        if min(height, width) < self.min_size:
            raise InputError(f"image is {width}x{height}; the model needs at least "
                             f"{self.min_size}x{self.min_size}")

    def confidence_model(self, lr_check: bool = False, method: str | None = None):
        """The ConfidenceModel fitted for this graph under `method` (default: the method the
        graph serves alone), with the left-right difference among its signals when
        lr_check; ModelError for a graph without one."""
        key = variant(method or self.metadata.get("stereo_disp.method", "iresnet"), lr_check)
        if not self.signal_names or METADATA_KEY not in self.metadata:
            raise ModelError(f"{self.path}: this graph gives no confidence (it has no signals "
                             "output or no fitted model): export it with this version's "
                             "export.onnx_export and export.confidence_fit")
        if self.confidence_models is None:
            self.confidence_models = models_from_json(self.metadata[METADATA_KEY],
                                                      str(self.path))
        if key not in self.confidence_models:
            raise ModelError(f"{self.path}: no confidence model fitted for {key}")
        return self.confidence_models[key]

    def run_with_signals(self, left: np.ndarray, right: np.ndarray, *maps: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """As `run`, also returning the graph's signals (K, H, W) float32 (signal_names)."""
        if not self.signal_names:
            raise ModelError(f"{self.path}: this graph has no signals output (confidence): "
                             "export it with this version's export.onnx_export")
        disparity, signals = self.graph.outputs(("disparity", "signals"),
                                                *self.graph_inputs(left, right, maps))
        if signals.shape != (1, len(self.signal_names), *left.shape[:2]):
            raise ModelError(f"{self.path}: its signals are {signals.shape}, not "
                             f"{len(self.signal_names)} maps of the pair's size")
        return self.checked_output(disparity, left), signals[0]

    def run(self, left: np.ndarray, right: np.ndarray, *maps: np.ndarray) -> np.ndarray:
        """left, right: (H, W, 3) float32 RGB 0..255 (a refiner's graph also takes `maps`,
        (H, W) float32 each: initial px, kept 0/1) -> (H, W) float32 disparity px."""
        return self.checked_output(self.graph(*self.graph_inputs(left, right, maps)), left)

    def graph_inputs(self, left: np.ndarray, right: np.ndarray, maps) -> list[np.ndarray]:
        """The graph's inputs for a pair the model accepts (check_pair): (1, 3, H, W) views
        and (1, 1, H, W) maps, contiguous float32."""
        self.check_pair(left, right)
        return [to_nchw(left), to_nchw(right),
                *(np.ascontiguousarray(m[None, None], np.float32) for m in maps)]

    def checked_output(self, output: np.ndarray, left: np.ndarray) -> np.ndarray:
        """The (H, W) map of the graph's (1, 1, H, W) disparity output for `left`."""
        if output.shape != (1, 1, *left.shape[:2]):  # a foreign graph dressed as ours
            raise ModelError(f"{self.path}: gives {output.shape} for a pair of "
                             f"{left.shape[1]}x{left.shape[0]}, not one disparity map of its "
                             "size: not a stereo-disp model")
        return output[0, 0]

    def run_scale(self, height: int, width: int, max_disp: float | None = None,
                  max_memory_bytes: int | None = None) -> float:
        """The scale a (height, width) pair runs at: below 1 when max_disp is beyond the
        network's range (so that it fits), when the pair's estimated peak memory is beyond the
        budget (`stereo_cli.network.memory`: --max-memory, else 4 GiB or 3/4 of what is free),
        or when the network was loaded to run at a lower `resolution` (--quality fast)."""
        scale = self.resolution
        if max_disp and max_disp * scale > self.max_disparity_px:
            scale = self.max_disparity_px / float(max_disp)
        budget = memory_budget(max_memory_bytes)
        fits = scale_to_fit(height, width, budget)
        if fits < 1 and min(height, width) * fits < self.min_size:
            raise InputError(f"a {width}x{height} pair needs more than {budget / 2 ** 30:.1f} "
                             "GB even downscaled; give --max-memory GB")
        return min(scale, fits)

    def predict(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                lr_check: bool = False, max_memory_bytes: int | None = None) -> np.ndarray:
        """Disparity (H, W) float32 px of a pair, run at `run_scale` (the pair downscaled,
        the result scaled back).  With lr_check, the right view is matched too (twice the
        time) and the left disparities it does not confirm are refilled from the background
        (`stereo_cli.consistency`)."""
        scale = self.run_scale(*left.shape[:2], max_disp, max_memory_bytes)

        def match(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return self.predict_at_scale(a, b, scale)
        return left_right_checked(match, left, right) if lr_check else match(left, right)

    def estimate(self, left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 lr_check: bool = False, max_memory_bytes: int | None = None
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(`predict`'s disparity, the graph's signals by name (stereo_cli.confidence), with
        the left-right difference when lr_check)."""
        scale = self.run_scale(*left.shape[:2], max_disp, max_memory_bytes)
        disparity, signals = self.signals_at_scale(left, right, scale)
        return checked_estimate(disparity, network_features(signals, self.signal_names),
                                lambda a, b: self.predict_at_scale(a, b, scale), left, right,
                                lr_check)

    def signals_at_scale(self, left: np.ndarray, right: np.ndarray, scale: float
                         ) -> tuple[np.ndarray, np.ndarray]:
        """As predict_at_scale, with the signals (K, H, W) at the input's size too (those in
        px in the input's pixels)."""
        if scale == 1:
            return self.run_with_signals(left, right)
        disparity, signals = self.run_with_signals(*self.resized_pair(left, right, scale))
        return (back_to_size(disparity, left.shape[:2], in_px=True),
                np.stack([back_to_size(m, left.shape[:2], name.endswith("_px"))
                          for m, name in zip(signals, self.signal_names)]))

    def predict_at_scale(self, left: np.ndarray, right: np.ndarray,
                         scale: float) -> np.ndarray:
        """Run the pair resized by `scale` (area-averaged down, bilinear up) and return the
        disparity at the input's size, in the input's pixels."""
        if scale == 1:
            return self.run(left, right)
        disparity = self.run(*self.resized_pair(left, right, scale))
        return back_to_size(disparity, left.shape[:2], in_px=True)

    def resized_pair(self, left: np.ndarray, right: np.ndarray, scale: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The pair resized by `scale` (area-averaged down, bilinear up); InputError before
        resizing (so that errors name the input's size) or when it gets too small."""
        self.check_pair(left, right)
        height, width = left.shape[:2]
        resized = (max(1, int(round(width * scale))), max(1, int(round(height * scale))))
        if min(resized) < self.min_size:
            raise InputError(f"scale {scale} makes the {width}x{height} pair smaller than "
                             f"{self.min_size}x{self.min_size}")
        interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        return (cv2.resize(left, resized, interpolation=interpolation),
                cv2.resize(right, resized, interpolation=interpolation))


def back_to_size(small: np.ndarray, size: tuple[int, int], in_px: bool) -> np.ndarray:
    """A map of a resized run (h, w) back at size (H, W), bilinear; values in px multiplied
    by W / w (the input's pixels)."""
    height, width = size
    # interpolation=None means OpenCV's default, INTER_LINEAR: an equivalent mutant
    back = cv2.resize(small, (width, height),
                      interpolation=cv2.INTER_LINEAR)  # pragma: no mutate
    return back * np.float32(width / small.shape[1]) if in_px else back


def checked_estimate(disparity_px: np.ndarray, features: dict[str, np.ndarray], match,
                     left: np.ndarray, right: np.ndarray, lr_check: bool
                     ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A method's (disparity, features) of the left view; with lr_check, `match` also runs
    on the mirrored views, the disparity becomes what `left_right_checked` makes of the two
    (the same map as without features) and the left-right difference joins the features."""
    if not lr_check:
        return disparity_px, features
    right_px = right_view_disparity(match, left, right)
    return consistent_disparity(disparity_px, right_px), {
        **features, "lr_difference": lr_difference(disparity_px, right_px)}


def to_nchw(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) -> (1, 3, H, W) contiguous float32."""
    return np.ascontiguousarray(image.transpose(2, 0, 1)[None], dtype=np.float32)

