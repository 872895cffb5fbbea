"""Speed table: latency and peak memory of each method (`--method`: iresnet, sgbm-fused, sgbm;
and sgbm-fused's `--quality` presets other than the default; with SGBM's share of the time, and what `--confidence` adds to it), the shipped graphs (fp32 and INT8; in onnxruntime and, where
installed, OpenVINO), OpenCV SGBM and PyTorch eager, then `stereo-disp batch` throughput.

    python -m bench.speed [--repeats 10] [--rounds 3] [--sizes 375x1242 480x640 1110x1282]

Every measurement runs in a fresh process (so its peak memory, max RSS, is its own), on the
sample pair resized to each size, timed after warm-up runs.  The whole set of rows is run
`--rounds` times, interleaved, so that a slow spell of a shared machine spreads over all rows;
each row's median and min are over all its runs.  INT8 graphs are made from the shipped ones
at the start (`bench/variants.py`).  All rows come from the same run.
"""
from __future__ import annotations

import argparse
import glob
import os
import platform
import resource
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from stereo_cli.methods import METHODS
from stereo_cli.network.runtimes import RUNTIMES

ROOT = Path(__file__).resolve().parent.parent
# The rows of sgbm-fused's presets besides its default (`best` is the default for now).
PRESET_ROWS = ("sgbm-fused:fast",)


def sample_pair(height: int, width: int):
    import cv2
    import numpy as np

    images = [cv2.imread(str(ROOT / "examples" / f"desk_{side}.png"), cv2.IMREAD_COLOR)
              for side in ("left", "right")]
    return [cv2.resize(i, (width, height), interpolation=cv2.INTER_AREA).astype(np.uint8)
            for i in images]


def sample_pair_rgb(height: int, width: int):
    """The sample pair as the methods take it: (H, W, 3) float32 RGB 0..255."""
    import numpy as np

    return tuple(v[:, :, ::-1].astype(np.float32) for v in sample_pair(height, width))


def time_it(run, repeats: int, warmup: int = 2) -> list[float]:
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return times


def measure(kind: str, target: str, height: int, width: int, repeats: int,
            threads: int | None, runtime: str = "onnxruntime") -> dict:
    """One row, in its own process."""
    import numpy as np

    left, right = sample_pair(height, width)
    sgbm_share = confidence_cost = None
    if kind == "method":
        from stereo_cli.methods import predict_with_confidence
        from stereo_cli.methods.options import ModelOptions
        from stereo_cli.methods.quality import DEFAULT_QUALITY
        from stereo_cli.methods.classical import (classical_matches, coarse_range,
                                                  disparity_range, fitting_range)

        target, _, quality = target.partition(":")  # "sgbm-fused:fast": --quality fast
        method = ModelOptions(method=target, threads=threads, runtime=runtime,
                              quality=quality or DEFAULT_QUALITY).load()
        lf, rf = left[:, :, ::-1].astype(np.float32), right[:, :, ::-1].astype(np.float32)
        times = time_it(lambda: method.predict(lf, rf), repeats)
        with_confidence = time_it(lambda: predict_with_confidence(method, lf, rf), repeats)
        confidence_cost = statistics.median(with_confidence) / statistics.median(times) - 1
        if target != "iresnet":  # SGBM alone, over the range the method searched
            fused = method if target == "sgbm-fused" else getattr(method, "fused", None)
            searched = fitting_range(disparity_range(fused.network.predict(lf, rf)) if fused
                                     else coarse_range(lf, rf), width)
            alone = time_it(lambda: classical_matches(lf, rf, searched), repeats)
            sgbm_share = statistics.median(alone) / statistics.median(times)
        preset = f" --quality {quality}" if quality else ""
        name = f"--method {target}{preset} ({method.describe()})"
    elif kind == "onnx":
        from stereo_cli.network.session import StereoModel

        model = StereoModel(target, threads=threads, runtime=runtime)
        lf, rf = left[:, :, ::-1].astype(np.float32), right[:, :, ::-1].astype(np.float32)
        times = time_it(lambda: model.run(lf, rf), repeats)  # OpenVINO compiles in warm-up
        name = f"{Path(target).name}, {model.runtime}"
    elif kind == "sgbm":
        import cv2

        from bench.sgbm import sgbm_matcher

        if threads:
            cv2.setNumThreads(threads)
        matcher = sgbm_matcher(int(target))
        times = time_it(lambda: matcher.compute(left, right), repeats)
        name = f"OpenCV SGBM 3-way, {target} disp"
    else:  # PyTorch eager on the checkpoint's weights
        import torch

        from export.onnx_export import PaddedIResNet, load_checkpoint

        if threads:
            torch.set_num_threads(threads)
        torch.set_flush_denormal(True)  # as the ONNX sessions do
        model, _ = load_checkpoint(target)
        wrapper = PaddedIResNet(model, 2).eval()
        lt = torch.from_numpy(left[:, :, ::-1].copy()).permute(2, 0, 1)[None].float()
        rt = torch.from_numpy(right[:, :, ::-1].copy()).permute(2, 0, 1)[None].float()

        def run():
            with torch.no_grad():
                wrapper(lt, rt)
        times = time_it(run, repeats)
        name = f"PyTorch eager i2 ({Path(target).name})"
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"method": name, "size": f"{height}x{width}", "times": times, "peak_mb": peak_mb,
            "sgbm_share": sgbm_share, "confidence_cost": confidence_cost}


def batch_throughput(pairs: int, height: int, width: int, threads: int | None) -> dict:
    """`stereo-disp batch` over a folder of `pairs` PNG pairs (the sample pair at this size,
    each shifted by a different amount): pairs per second as the command reports it (model
    loading excluded; reading and writing PNGs included, reading overlapped with inference),
    and the same pairs one `stereo-disp` process each, for comparison."""
    import subprocess
    import tempfile

    import cv2
    import numpy as np

    left, right = sample_pair(height, width)
    with tempfile.TemporaryDirectory() as folder:
        inputs = Path(folder) / "in"
        inputs.mkdir()
        for index in range(pairs):
            shifted = np.roll(right, index, axis=1)
            cv2.imwrite(str(inputs / f"p{index:03d}_left.png"), left)
            cv2.imwrite(str(inputs / f"p{index:03d}_right.png"), shifted)
        command = [sys.executable, "-c", "from stereo_cli.cli import main; main()"]
        extra = ["--threads", str(threads)] if threads else []
        started = time.perf_counter()
        result = subprocess.run([*command, "batch", str(inputs), "-o", str(Path(folder) / "out"),
                                 "-q", "--no-color", *extra], capture_output=True, text=True,
                                cwd=ROOT, check=True)
        batch_wall = time.perf_counter() - started
        reported = float(result.stdout.split(" pairs/s")[0].rsplit(", ", 1)[1])
        started = time.perf_counter()
        for index in range(pairs):
            stem = inputs / f"p{index:03d}"
            subprocess.run([*command, f"{stem}_left.png", f"{stem}_right.png", "-o",
                            str(Path(folder) / f"single{index}.png"), "-q", "--no-color",
                            *extra], capture_output=True, cwd=ROOT, check=True)
        single_wall = time.perf_counter() - started
    return {"pairs": pairs, "size": f"{height}x{width}", "batch_pairs_per_s": reported,
            "batch_wall_s": batch_wall, "single_pairs_per_s": pairs / single_wall}


def main() -> None:
    import tempfile

    from bench.variants import (graph_runtimes, installed_runtimes, int8_graphs, served_method,
                                shipped_graphs)

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10, help="timed runs per row and round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--sizes", nargs="+", default=["375x1242", "480x640", "1110x1282"])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--models", nargs="*", default=None,
                        help="graphs (default: the shipped ones, plus INT8 versions)")
    parser.add_argument("--no-int8", action="store_true", help="skip making INT8 graphs")
    parser.add_argument("--no-torch", action="store_true", help="skip the PyTorch eager rows")
    parser.add_argument("--runtimes", nargs="+", choices=RUNTIMES[1:], default=None,
                        help="engines for the graph rows (default: onnxruntime, and OpenVINO "
                             "where installed; INT8 graphs run in onnxruntime only)")
    parser.add_argument("--batch-pairs", type=int, default=8,
                        help="pairs for the `stereo-disp batch` throughput rows (0: none)")
    args = parser.parse_args()
    checkpoints = sorted(glob.glob(str(ROOT / "models" / "*.pt")))
    with tempfile.TemporaryDirectory() as folder:
        models = args.models if args.models is not None else shipped_graphs()
        if not args.no_int8 and args.models is None:
            # In a child process: this one must stay small, because a child's peak RSS
            # starts from its parent's (Linux keeps ru_maxrss across fork and exec).
            with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                models = models + pool.submit(int8_graphs, models, folder).result()
        engines = graph_runtimes([m for m in models if served_method(m) == "iresnet"],
                                 args.runtimes or installed_runtimes())
        jobs = []
        for size in args.sizes:
            height, width = (int(v) for v in size.split("x"))
            jobs += [("method", m, height, width, runtime)
                     for m in (*METHODS, *PRESET_ROWS)
                     for runtime in (args.runtimes or installed_runtimes())[:1]]
            jobs += [("onnx", m, height, width, runtime) for m, runtime in engines]
            jobs += [("sgbm", d, height, width) for d in ("128", "192")]
            if checkpoints and not args.no_torch:
                jobs.append(("torch", checkpoints[0], height, width))
        print(f"machine: {platform.processor() or platform.machine()}, "
              f"{len(os.sched_getaffinity(0))} cores usable; "
              f"{args.rounds} rounds x {args.repeats} runs per row", flush=True)
        rows: dict[tuple, dict] = {}
        for _ in range(args.rounds):
            for job in jobs:
                with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                    kind, target, height, width, *runtime = job
                    row = pool.submit(measure, kind, target, height, width, args.repeats,
                                      args.threads, *runtime).result()
                kept = rows.setdefault(job, {**row, "times": []})
                kept["times"] += row["times"]
                kept["peak_mb"] = max(kept["peak_mb"], row["peak_mb"])
                kept.setdefault("shares", []).append(row["sgbm_share"])
                kept.setdefault("costs", []).append(row["confidence_cost"])
    print("| method | size (HxW) | median s | min s | peak MB | SGBM's share "
          "| --confidence adds |")
    print("|---|---|---|---|---|---|---|")

    def median_percent(values: list) -> str:
        values = [value for value in values if value is not None]
        return f"{100 * statistics.median(values):.0f} %" if values else "-"
    for row in rows.values():
        print(f"| {row['method']} | {row['size']} | {statistics.median(row['times']):.3f} "
              f"| {min(row['times']):.3f} | {row['peak_mb']:.0f} "
              f"| {median_percent(row['shares'])} | {median_percent(row['costs'])} |")
    if args.batch_pairs:
        height, width = (int(v) for v in args.sizes[0].split("x"))
        result = batch_throughput(args.batch_pairs, height, width, args.threads)
        print(f"\n| `stereo-disp` (default model), {result['pairs']} PNG pairs {result['size']} "
              "| pairs/s |\n|---|---|")
        print(f"| `batch` (one session, next pair read during inference) "
              f"| {result['batch_pairs_per_s']:.2f} |")
        print(f"| one process per pair | {result['single_pairs_per_s']:.2f} |")


if __name__ == "__main__":
    main()
