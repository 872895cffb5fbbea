"""The engines that run a stereo-disp ONNX graph on the CPU: onnxruntime, or OpenVINO.

Both take the same graph file and give the same disparities (to ~1e-3 px); they differ in
speed.  OpenVINO (an optional extra: `pip install "stereo-disp[openvino]"`) compiles the
graph for each input size with oneDNN's kernels and runs it faster (bench/speed.py; the
README's table).  It is told to keep float32 arithmetic: left to itself on a CPU with AMX it
would pick bfloat16, which moves the disparities by tenths of a pixel (docs/experiments.md,
"Why the inference code looks as it does").
"""
from __future__ import annotations

import importlib.util
import os
from collections import OrderedDict
from pathlib import Path

import numpy as np

from stereo_cli.errors import ModelError, one_line
from stereo_cli.network.graph_versions import refusal
from stereo_cli.network.openvino_cache import (CompiledModelCache, cache_folder, cache_key,
                                       compiled_with_cache, graph_digest, graph_files)

RUNTIMES = ("auto", "onnxruntime", "openvino")
# Compiled OpenVINO models kept per input shape (a folder of one camera needs one; KITTI's
# testing sets have a handful of sizes).
OPENVINO_SHAPES_KEPT = 6
# OpenVINO's first pair of a size costs more than onnxruntime's (it compiles the graph for
# it) and each later one less: it pays off from about this many pairs of one size (measured:
# docs/experiments.md, "Why the inference code looks as it does").
OPENVINO_MIN_PAIRS = 8


# Linux's list of the logical CPUs that share cpu0's core ('0,4', '0-1'; '0' without SMT).
SIBLINGS_LIST = Path("/sys/devices/system/cpu/cpu0/topology/thread_siblings_list")


def physical_cores() -> int:
    """Cores this process may use, counting hyper-threads once where Linux tells."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        siblings = SIBLINGS_LIST.read_text()
    except OSError:
        siblings = None
    return cores_of(usable, siblings)


def cores_of(usable: int | None, siblings: str | None) -> int:
    """Physical cores among `usable` logical CPUs, given cpu0's thread_siblings_list ('0,4'
    or '0-1': two threads per core; None: not known, each CPU a core); at least 1."""
    listed = (siblings or "").strip()
    try:
        if "-" in listed:
            low, high = listed.split("-")
            per_core = int(high) - int(low) + 1
        else:
            per_core = len([part for part in listed.split(",") if part])
    except ValueError:  # a form we cannot read: each CPU a core
        per_core = 1
    return max(1, (usable or 1) // max(per_core, 1))


def openvino_installed() -> bool:
    return importlib.util.find_spec("openvino") is not None


def resolve_runtime(runtime: str, pairs: int | None = None) -> str:
    """'auto' -> 'openvino' where it is installed and `pairs` (how many pairs will be run;
    None: not known, a long-lived model) is at least OPENVINO_MIN_PAIRS, else
    'onnxruntime'; the others are checked and returned."""
    if runtime not in RUNTIMES:
        raise ModelError(f"unknown runtime {runtime!r}; choose one of {', '.join(RUNTIMES)}")
    if runtime == "auto":
        enough = pairs is None or pairs >= OPENVINO_MIN_PAIRS
        return "openvino" if enough and openvino_installed() else "onnxruntime"
    if runtime == "openvino" and not openvino_installed():
        raise ModelError('the openvino runtime is not installed: pip install "stereo-disp[openvino]"')
    return runtime


def session_options(threads: int | None = None):
    """onnxruntime settings of every stereo-disp session: graph optimisation without the NCHWc
    layout pass (its reorders between blocked and plain layouts cost more than they save on
    this network), one thread per physical core, denormal floats flushed to zero (tiny
    activations otherwise hit the CPU's slow path; the disparities do not change), and the
    threads' spinning stopped when a run returns (else they keep the cores busy for a while
    after it, and the SGBM that sgbm-fused runs next gets less of them).  The measurements
    are in docs/experiments.md, "Why the inference code looks as it does"."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED
    options.intra_op_num_threads = threads or physical_cores()
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    options.add_session_config_entry("session.set_denormal_as_zero", "1")
    options.add_session_config_entry("session.force_spinning_stop", "1")
    return options


def first_line(error: Exception) -> str:
    """`one_line`, cut to 120 characters: the engines' own messages run long."""
    return one_line(error)[:120]


def load_failure(path: Path, error: Exception, engine: str, engine_version: str) -> str:
    """The line for a graph `engine` could not load: the upgrade it needs where the graph is
    newer than the engine, else what the engine said."""
    return (refusal(path, engine, engine_version, str(error))
            or f"{path}: not a loadable ONNX model ({first_line(error)})")


class OnnxRuntimeGraph:
    """A graph in one onnxruntime CPU session, created once."""

    name = "onnxruntime"

    def __init__(self, path: Path, threads: int | None = None):
        import onnxruntime as ort

        try:
            self.session = ort.InferenceSession(str(path), session_options(threads),
                                                providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises several types for a bad file
            raise ModelError(load_failure(path, error, "onnxruntime", ort.__version__)) from None
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]

    def __call__(self, left: np.ndarray, right: np.ndarray, *maps: np.ndarray) -> np.ndarray:
        """left, right: (N, 3, H, W) float32 (and a refiner's `maps`, its further inputs in
        order, (N, 1, H, W)) -> disparity (N, 1, H, W) float32."""
        return self.outputs(("disparity",), left, right, *maps)[0]

    def outputs(self, names, left: np.ndarray, right: np.ndarray, *maps: np.ndarray) -> list:
        """The graph's outputs `names` (e.g. disparity and signals) for these inputs."""
        return self.session.run(list(names), feeds(self.input_names, left, right, maps))


def feeds(input_names: list[str], left: np.ndarray, right: np.ndarray, maps) -> dict:
    """{input name: array}: left, right, then the graph's other inputs in its order."""
    others = [name for name in input_names if name not in ("left", "right")]
    return {"left": left, "right": right, **dict(zip(others, maps))}


def declared_channels(shape) -> int | None:
    """Dimension 1 of an OpenVINO partial shape where the graph fixes it; None for an input
    of another rank (not one of our graphs: StereoModel's check of the inputs says so)."""
    if shape.rank.is_dynamic or shape.rank.get_length() < 2 or shape[1].is_dynamic:
        return None
    return shape[1].get_length()


class OpenVinoGraph:
    """A graph read once by OpenVINO and compiled for each input shape it meets (static
    shapes run faster than the graph left dynamic); the last OPENVINO_SHAPES_KEPT
    compilations are kept."""

    name = "openvino"

    def __init__(self, path: Path, threads: int | None = None):
        import openvino as ov

        self.core = ov.Core()
        try:
            self.model = self.core.read_model(str(path))
        except Exception as error:  # OpenVINO raises its own types for a bad file
            raise ModelError(load_failure(path, error, "openvino", ov.get_version())) from None
        info = self.model.get_rt_info()  # an ONNX graph's metadata_props are its 'framework'
        framework = info["framework"] if "framework" in info.keys() else {}
        self.metadata = {key: value.astype(str) for key, value in framework.items()}
        self.input_names = [port.get_any_name() for port in self.model.inputs]
        self.output_names = [port.get_any_name() for port in self.model.outputs]
        # each input's channels as the graph declares them (3 for the images, 1 for a
        # refiner's maps); batch, height and width are the graph's dynamic axes
        self.input_channels = [declared_channels(port.get_partial_shape())
                               for port in self.model.inputs]
        self.config = {
            "INFERENCE_PRECISION_HINT": "f32",
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_NUM_THREADS": threads or physical_cores(),
            "CPU_DENORMALS_OPTIMIZATION": True,
        }
        self.requests: OrderedDict[tuple[int, ...], object] = OrderedDict()
        self.path = Path(path)
        self.cache = CompiledModelCache(cache_folder())
        self.digest: str | None = None  # of the graph's files, made on the first compile

    def cache_key(self, shape: tuple[int, ...]) -> str:
        import openvino as ov

        if self.digest is None:
            self.digest = graph_digest(graph_files(self.path))
        return cache_key(self.digest, ov.get_version(), shape, {"device": "CPU", **self.config})

    def request_for(self, shape: tuple[int, ...]):
        """The infer request of the model compiled for inputs of `shape`, made on first use
        (imported from the compiled-model cache where a blob of it is kept:
        stereo_cli.network.openvino_cache)."""
        if shape in self.requests:
            self.requests.move_to_end(shape)
            return self.requests[shape]
        model = self.model.clone()
        try:
            model.reshape({name: [shape[0], channels, *shape[2:]]
                           for name, channels in zip(self.input_names, self.input_channels)})
            key = self.cache_key(shape) if self.cache.folder else ""
            request = compiled_with_cache(self.core, model, "CPU", self.config, self.cache,
                                          key).create_infer_request()
        except Exception as error:  # OpenVINO reports what it cannot compile as RuntimeError
            raise ModelError(f"OpenVINO cannot compile this graph for inputs {shape} "
                             f"({first_line(error)}); try --runtime onnxruntime") from None
        self.requests[shape] = request
        while len(self.requests) > OPENVINO_SHAPES_KEPT:
            self.requests.popitem(last=False)
        return request

    def __call__(self, left: np.ndarray, right: np.ndarray, *maps: np.ndarray) -> np.ndarray:
        """As OnnxRuntimeGraph's."""
        return self.outputs(("disparity",), left, right, *maps)[0]

    def outputs(self, names, left: np.ndarray, right: np.ndarray, *maps: np.ndarray) -> list:
        """As OnnxRuntimeGraph's."""
        request = self.request_for(tuple(left.shape))
        request.infer(feeds(self.input_names, left, right, maps))
        return [request.get_tensor(name).data.copy() for name in names]


def load_graph(path: Path, runtime: str = "auto", threads: int | None = None,
               pairs: int | None = None) -> OnnxRuntimeGraph | OpenVinoGraph:
    """The graph at `path` in the chosen runtime (`resolve_runtime`).  'auto' never picks
    OpenVINO for INT8 graphs: they are quantised for onnxruntime's kernels; OpenVINO 2026.4's
    CPU plugin did not compile them, 2026.5's does but is no faster than on the fp32 graph and
    lands 0.6 px (mean) away from onnxruntime's INT8 output."""
    if resolve_runtime(runtime, pairs) == "onnxruntime":
        return OnnxRuntimeGraph(path, threads)
    graph = OpenVinoGraph(path, threads)
    if runtime == "auto" and graph.metadata.get("stereo_disp.precision", "fp32") != "fp32":
        return OnnxRuntimeGraph(path, threads)
    return graph
