"""Where a graph's time goes: the engine's own profiler, summed by operator type and by node.

    python -m bench.profile [models/iresnet-eighth-i2.onnx] [--size 375x1242] [--runs 5]
                            [--runtime onnxruntime|openvino]

Runs the graph with the CLI's engine settings (threads = physical cores) on the sample pair,
after one warm-up, and prints two tables: time per operator type (share of all node time)
and the slowest nodes.  onnxruntime's operators are its fused kernels (FusedConv...);
OpenVINO's are its compiled nodes, named "type (kernel)".
"""
from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def node_times(events: list[dict], skip_runs: int) -> dict[tuple[str, str], float]:
    """(node name, op type) -> mean microseconds per run, from a profile's events, leaving
    out the first `skip_runs` runs (warm-up)."""
    runs = [e for e in events if e.get("cat") == "Session" and e.get("name") == "model_run"]
    start = runs[skip_runs]["ts"] if len(runs) > skip_runs else 0
    counted = max(1, len(runs) - skip_runs)
    totals: dict[tuple[str, str], float] = defaultdict(float)
    for event in events:
        if event.get("cat") != "Node" or event["ts"] < start:
            continue
        if not event["name"].endswith("_kernel_time"):
            continue
        op_type = event.get("args", {}).get("op_name", "?")
        totals[(event["name"][:-len("_kernel_time")], op_type)] += event["dur"] / counted
    return dict(totals)


def openvino_node_times(model_path: str, feed: dict, runs: int) -> dict[tuple[str, str], float]:
    """(node name, 'type (kernel)') -> mean microseconds per run, from OpenVINO's per-node
    counters, the model compiled for the feed's shape as the CLI compiles it."""
    from stereo_cli.network.runtimes import OpenVinoGraph

    graph = OpenVinoGraph(Path(model_path))
    graph.config["PERF_COUNT"] = True
    request = graph.request_for(tuple(feed["left"].shape))
    request.infer(feed)  # warm-up
    totals: dict[tuple[str, str], float] = defaultdict(float)
    for _ in range(runs):
        request.infer(feed)
        for node in request.profiling_info:
            key = (node.node_name, f"{node.node_type} ({node.exec_type})")
            totals[key] += node.real_time.total_seconds() * 1e6 / runs
    return dict(totals)


def by_op_type(times: dict[tuple[str, str], float]) -> list[tuple[str, float, int]]:
    """[(op type, microseconds per run, node count)], slowest first."""
    summed: dict[str, list] = defaultdict(lambda: [0.0, 0])
    for (_, op_type), micros in times.items():
        summed[op_type][0] += micros
        summed[op_type][1] += 1
    return sorted(((k, v[0], v[1]) for k, v in summed.items()), key=lambda r: -r[1])


def onnxruntime_node_times(model_path: str, feed: dict, runs: int
                           ) -> dict[tuple[str, str], float]:
    """(node name, op type) -> mean microseconds per run, from onnxruntime's profiler, in a
    session with the CLI's settings."""
    import onnxruntime as ort

    from stereo_cli.network.runtimes import session_options

    with tempfile.TemporaryDirectory() as folder:
        options = session_options()
        options.enable_profiling = True
        options.profile_file_prefix = str(Path(folder) / "profile")
        session = ort.InferenceSession(model_path, options, providers=["CPUExecutionProvider"])
        for _ in range(1 + runs):
            session.run(None, feed)
        with open(session.end_profiling()) as handle:
            events = json.load(handle)
    return node_times(events, skip_runs=1)


def main() -> None:
    import numpy as np

    from bench.speed import sample_pair
    from stereo_cli.network.runtimes import physical_cores

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("model", nargs="?", default=str(ROOT / "models" / "iresnet-eighth-i2.onnx"))
    parser.add_argument("--size", default="375x1242")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--runtime", choices=("onnxruntime", "openvino"), default="onnxruntime")
    args = parser.parse_args()
    height, width = (int(v) for v in args.size.split("x"))
    left, right = (np.ascontiguousarray(i[:, :, ::-1].transpose(2, 0, 1)[None], np.float32)
                   for i in sample_pair(height, width))
    if args.runtime == "openvino":
        times = openvino_node_times(args.model, {"left": left, "right": right}, args.runs)
    else:
        times = onnxruntime_node_times(args.model, {"left": left, "right": right}, args.runs)
    total = sum(times.values())
    print(f"{Path(args.model).name} at {args.size} in {args.runtime}: {total / 1e3:.1f} ms of "
          f"node time per run (mean of {args.runs}, {physical_cores()} threads)")
    print("| operator | ms | share | nodes |")
    print("|---|---|---|---|")
    for op_type, micros, count in by_op_type(times):
        print(f"| {op_type} | {micros / 1e3:.1f} | {100 * micros / total:.1f} % | {count} |")
    print("\n| slowest nodes | operator | ms |")
    print("|---|---|---|")
    for (name, op_type), micros in sorted(times.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"| {name} | {op_type} | {micros / 1e3:.2f} |")


if __name__ == "__main__":
    main()
