"""Roofline: how far each shipped graph is from what this CPU can do.

    python -m bench.roofline [--sizes 375x1242 480x640] [--runs 5] [--threads N]

For each graph and size: the multiply-accumulates (MACs) counted from the ONNX graph itself
(each Conv, ConvTranspose and MatMul node, its shapes taken from a run of the graph on the
sample pair), the bytes those nodes read and write, and their time in onnxruntime's profiler
with the command's settings; then, per operator class, the achieved MAC rate as a share of
the chip's peak and of the roofline's bound (the lower of the peak and the class's
MACs-per-byte times the memory bandwidth).  The peak is measured in the same run by a large
float32 matrix product in onnxruntime, the bandwidth by a large float32 addition, both on
the threads the command uses.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from export.onnx_stamp import stamped, stamped_model

ROOT = Path(__file__).resolve().parent.parent
GRAPHS = ("iresnet-eighth-i1.onnx", "iresnet-eighth-i2.onnx", "iresnet-eighth-i3.onnx")
# onnxruntime's profiled operator types (its fused kernels included) by the class they count in
# (convolutions are further split by the scale of their output: conv_class)
OP_CLASSES = {"Conv": "convolution", "FusedConv": "convolution",
              "ConvTranspose": "transposed convolution",
              "MatMul": "correlation (MatMul)", "FusedMatMul": "correlation (MatMul)",
              "Gather": "gathers (warp, shuffles)", "GatherElements": "gathers (warp, shuffles)",
              "Pad": "padding (Pad)",
              **{op: "layout (Slice, Concat, Transpose, Reshape, ...)"
                 for op in ("Slice", "Concat", "Transpose", "Reshape", "Expand", "Split",
                            "Unsqueeze", "Squeeze", "DepthToSpace", "Tile")}}
MAC_OPS = ("Conv", "ConvTranspose", "MatMul")


def op_class(op_type: str) -> str:
    """The class an operator type is summed in ('element-wise and other' for the rest)."""
    return OP_CLASSES.get(op_type, "element-wise and other")


def conv_class(input_height: int, output_height: int) -> str:
    """A convolution's class by the scale of its output against the input image's height:
    'convolution, full resolution', 'convolution, 1/2', ... (the nearest power of two)."""
    scale = 2 ** int(round(np.log2(max(input_height / max(output_height, 1), 1.0))))
    return "convolution, " + ("full resolution" if scale == 1 else f"1/{scale}")


def conv_macs(output_shape, weight_shape) -> int:
    """MACs of a Conv: every output value (N, C_out, H, W) sums C_in/group x kH x kW
    products; weight (C_out, C_in/group, kH, kW)."""
    return int(np.prod(output_shape, dtype=np.int64) * np.prod(weight_shape[1:], dtype=np.int64))


def conv_transpose_macs(input_shape, weight_shape) -> int:
    """MACs of a ConvTranspose: every input value (N, C_in, H, W) is scattered into
    C_out/group x kH x kW outputs; weight (C_in, C_out/group, kH, kW)."""
    return int(np.prod(input_shape, dtype=np.int64) * np.prod(weight_shape[1:], dtype=np.int64))


def matmul_macs(a_shape, b_shape) -> int:
    """MACs of a (broadcast) MatMul of (..., M, K) by (..., K, N)."""
    batch = np.broadcast_shapes(tuple(a_shape[:-2]), tuple(b_shape[:-2]))
    return int(np.prod(batch, dtype=np.int64) * a_shape[-2] * a_shape[-1] * b_shape[-1])


def node_macs(op_type: str, inputs: list, output) -> int:
    """MACs of one node from its input shapes and its (first) output's shape."""
    if op_type == "Conv":
        return conv_macs(output, inputs[1])
    if op_type == "ConvTranspose":
        return conv_transpose_macs(inputs[0], inputs[1])
    if op_type == "MatMul":
        return matmul_macs(inputs[0], inputs[1])
    return 0


def bound_macs_per_s(macs: float, bytes_moved: float, peak_macs_per_s: float,
                     bandwidth_bytes_per_s: float) -> float:
    """The roofline: min(peak, arithmetic intensity (MACs per byte) x bandwidth)."""
    if bytes_moved <= 0:
        return peak_macs_per_s
    return min(peak_macs_per_s, macs / bytes_moved * bandwidth_bytes_per_s)


def counted_nodes(model_path: str, feed: dict) -> list[dict]:
    """[{'name', 'op_type', 'class', 'macs', 'bytes'}] for each Conv, ConvTranspose and
    MatMul of the graph: shapes from one run of it (every such node's float inputs and output
    made outputs of the graph, unoptimised), bytes = its inputs' and output's float32 sizes."""
    import onnx
    import onnxruntime as ort

    model = onnx.load(model_path)
    initializers = {t.name: tuple(t.dims) for t in model.graph.initializer}
    constants = {n.output[0]: tuple(n.attribute[0].t.dims) for n in model.graph.node
                 if n.op_type == "Constant" and n.attribute and n.attribute[0].type == 4}
    known = {**initializers, **constants}
    wanted = [n for n in model.graph.node if n.op_type in MAC_OPS]
    present = {o.name for o in model.graph.output}
    probes = {name for n in wanted for name in (*n.input, n.output[0])
              if name and name not in known and name not in present}
    probes -= {i.name for i in model.graph.input}
    for name in sorted(probes):
        model.graph.output.append(onnx.helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT,
                                                                     None))
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    options.log_severity_level = 3
    session = ort.InferenceSession(model.SerializeToString(), options,
                                   providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    shapes = {name: value.shape for name, value in zip(names, session.run(names, feed))}
    shapes.update({name: value.shape for name, value in feed.items()})
    shapes.update(known)
    nodes = []
    for node in wanted:
        inputs = [shapes[name] for name in node.input if name]
        output = shapes[node.output[0]]
        moved = 4 * (sum(int(np.prod(s, dtype=np.int64)) for s in inputs)
                     + int(np.prod(output, dtype=np.int64)))
        kind = (conv_class(feed["left"].shape[2], output[2]) if node.op_type == "Conv"
                else op_class(node.op_type))
        nodes.append({"name": node.name, "op_type": node.op_type, "class": kind,
                      "macs": node_macs(node.op_type, inputs, output), "bytes": moved})
    return nodes


def ort_matrix_product_rate(threads: int, size: int = 2048, runs: int = 5) -> float:
    """MACs per second of onnxruntime's float32 MatMul of two size x size matrices."""
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("MatMul", ["a", "b"], ["c"])], "peak",
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, [size, size]) for n in "ab"],
        [helper.make_tensor_value_info("c", TensorProto.FLOAT, [size, size])])
    session = small_session(stamped_model(graph), threads)
    rng = np.random.default_rng(0)
    feed = {n: rng.standard_normal((size, size), dtype=np.float32) for n in "ab"}
    seconds = best_time(lambda: session.run(None, feed), runs)
    return size ** 3 / seconds


def ort_bandwidth(threads: int, values: int = 1 << 25, runs: int = 5) -> float:
    """Bytes per second onnxruntime's float32 Add moves (two inputs read, one output
    written) on arrays far larger than the caches."""
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("Add", ["a", "b"], ["c"])], "bandwidth",
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, [values]) for n in "ab"],
        [helper.make_tensor_value_info("c", TensorProto.FLOAT, [values])])
    session = small_session(stamped_model(graph), threads)
    feed = {n: np.ones(values, np.float32) for n in "ab"}
    seconds = best_time(lambda: session.run(None, feed), runs)
    return 3 * 4 * values / seconds


def small_session(model, threads: int):
    import onnx
    import onnxruntime as ort

    from stereo_cli.network.runtimes import session_options

    onnx.checker.check_model(stamped(model))
    return ort.InferenceSession(model.SerializeToString(), session_options(threads),
                                providers=["CPUExecutionProvider"])


def best_time(run, runs: int) -> float:
    run()  # warm-up
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return min(times)


def graph_row(model_path: str, feed: dict, threads: int, runs: int) -> dict:
    """Counts, whole-graph median time and per-class profiled time of one graph."""
    import onnxruntime as ort

    from bench.profile import onnxruntime_node_times
    from stereo_cli.network.runtimes import session_options

    nodes = counted_nodes(model_path, feed)
    session = ort.InferenceSession(model_path, session_options(threads),
                                   providers=["CPUExecutionProvider"])
    session.run(None, feed)
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        session.run(None, feed)
        times.append(time.perf_counter() - started)
    profiled = onnxruntime_node_times(model_path, feed, runs)
    classes: dict[str, dict] = defaultdict(lambda: {"macs": 0, "bytes": 0, "seconds": 0.0,
                                                    "nodes": 0})
    for node in nodes:
        classes[node["class"]]["macs"] += node["macs"]
        classes[node["class"]]["bytes"] += node["bytes"]
    class_of = {node["name"]: node["class"] for node in nodes}  # the profiler keeps names
    for (name, op_type), micros in profiled.items():
        kind = class_of.get(name, op_class(op_type))
        classes[kind]["seconds"] += micros / 1e6
        classes[kind]["nodes"] += 1
    return {"graph": Path(model_path).name, "seconds": statistics.median(times),
            "macs": sum(n["macs"] for n in nodes), "bytes": sum(n["bytes"] for n in nodes),
            "node_seconds": sum(profiled.values()) / 1e6, "classes": dict(classes)}


def markdown(rows: list[dict], peak: float, bandwidth: float) -> list[str]:
    """The two tables: per graph, and per graph and operator class."""
    lines = ["| graph | size (HxW) | GMAC | median s | GMAC/s | of peak | MACs/byte "
             "| of roofline |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        rate = row["macs"] / row["seconds"]
        bound = bound_macs_per_s(row["macs"], row["bytes"], peak, bandwidth)
        lines.append(f"| {row['graph']} | {row['size']} | {row['macs'] / 1e9:.2f} "
                     f"| {row['seconds']:.3f} | {rate / 1e9:.1f} | {100 * rate / peak:.1f} % "
                     f"| {row['macs'] / row['bytes']:.1f} | {100 * rate / bound:.1f} % |")
    lines += ["", "| graph | size | operator class | GMAC | share of MACs | ms (profiler) "
              "| share of time | GMAC/s | of peak | MACs/byte | of roofline |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        for name, c in sorted(row["classes"].items(), key=lambda kv: -kv[1]["seconds"]):
            rate = c["macs"] / c["seconds"] if c["seconds"] else 0.0
            intensity = f"{c['macs'] / c['bytes']:.1f}" if c["bytes"] else "-"
            bound = bound_macs_per_s(c["macs"], c["bytes"], peak, bandwidth)
            cells = (f"{rate / 1e9:.1f} | {100 * rate / peak:.1f} % | {intensity} "
                     f"| {100 * rate / bound:.1f} %") if c["macs"] else "- | - | - | -"
            lines.append(f"| {row['graph']} | {row['size']} | {name} | {c['macs'] / 1e9:.2f} "
                         f"| {100 * c['macs'] / max(row['macs'], 1):.0f} % "
                         f"| {1e3 * c['seconds']:.1f} "
                         f"| {100 * c['seconds'] / row['node_seconds']:.0f} % | {cells} |")
    return lines


def main() -> None:
    from bench.speed import sample_pair
    from stereo_cli.network.runtimes import physical_cores

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="*", default=[str(ROOT / "models" / g) for g in GRAPHS])
    parser.add_argument("--sizes", nargs="+", default=["375x1242", "480x640"])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    threads = args.threads or physical_cores()
    peak = ort_matrix_product_rate(threads)
    bandwidth = ort_bandwidth(threads)
    rows = []
    for size in args.sizes:
        height, width = (int(v) for v in size.split("x"))
        left, right = (np.ascontiguousarray(i[:, :, ::-1].transpose(2, 0, 1)[None], np.float32)
                       for i in sample_pair(height, width))
        for model in args.models:
            rows.append({**graph_row(model, {"left": left, "right": right}, threads,
                                     args.runs), "size": size})
    print(f"{threads} threads; peak (onnxruntime float32 MatMul 2048^3): {peak / 1e9:.1f} "
          f"GMAC/s; bandwidth (float32 Add, 3 x 128 MiB): {bandwidth / 1e9:.1f} GB/s; ridge "
          f"{peak / bandwidth:.1f} MACs/byte")
    print("\n".join(markdown(rows, peak, bandwidth)))


if __name__ == "__main__":
    main()
