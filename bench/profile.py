"""Where a graph's time goes: onnxruntime's own profiler, summed by operator type and by node.

    python bench/profile.py [models/iresnet-eighth-i2.onnx] [--size 375x1242] [--runs 5]

Runs the graph through the CLI's session settings (full graph optimisation, threads = physical
cores) on the sample pair, after one warm-up, and prints two tables: time per operator type
(share of all node time) and the slowest nodes.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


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


def by_op_type(times: dict[tuple[str, str], float]) -> list[tuple[str, float, int]]:
    """[(op type, microseconds per run, node count)], slowest first."""
    summed: dict[str, list] = defaultdict(lambda: [0.0, 0])
    for (_, op_type), micros in times.items():
        summed[op_type][0] += micros
        summed[op_type][1] += 1
    return sorted(((k, v[0], v[1]) for k, v in summed.items()), key=lambda r: -r[1])


def main() -> None:
    import numpy as np
    import onnxruntime as ort

    from bench.speed import sample_pair
    from stereo_cli.runtimes import physical_cores, session_options

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("model", nargs="?", default=str(ROOT / "models" / "iresnet-eighth-i2.onnx"))
    parser.add_argument("--size", default="375x1242")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    height, width = (int(v) for v in args.size.split("x"))
    left, right = (i[:, :, ::-1].transpose(2, 0, 1)[None].astype(np.float32)
                   for i in sample_pair(height, width))
    with tempfile.TemporaryDirectory() as folder:
        options = session_options()
        options.enable_profiling = True
        options.profile_file_prefix = str(Path(folder) / "profile")
        session = ort.InferenceSession(args.model, options, providers=["CPUExecutionProvider"])
        for _ in range(1 + args.runs):
            session.run(None, {"left": left, "right": right})
        with open(session.end_profiling()) as handle:
            events = json.load(handle)
    times = node_times(events, skip_runs=1)
    total = sum(times.values())
    print(f"{Path(args.model).name} at {args.size}: {total / 1e3:.1f} ms of node time per run "
          f"(mean of {args.runs}, {physical_cores()} threads)")
    print("| operator | ms | share | nodes |")
    print("|---|---|---|---|")
    for op_type, micros, count in by_op_type(times):
        print(f"| {op_type} | {micros / 1e3:.1f} | {100 * micros / total:.1f} % | {count} |")
    print(f"\n| slowest nodes | operator | ms |")
    print("|---|---|---|")
    for (name, op_type), micros in sorted(times.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"| {name} | {op_type} | {micros / 1e3:.2f} |")


if __name__ == "__main__":
    main()
