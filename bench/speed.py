"""Speed table: latency and peak memory of the shipped graphs, OpenCV SGBM and PyTorch eager.

    python bench/speed.py [--repeats 10] [--sizes 375x1242 480x640 1110x1282] [--threads N]

Every row runs in a fresh process (so its peak memory, max RSS, is its own), on the sample
pair resized to each size, timed after warm-up runs; all rows come from the same run.
"""
from __future__ import annotations

import argparse
import glob
import platform
import resource
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def sample_pair(height: int, width: int):
    import cv2
    import numpy as np

    images = [cv2.imread(str(ROOT / "examples" / f"desk_{side}.png"), cv2.IMREAD_COLOR)
              for side in ("left", "right")]
    return [cv2.resize(i, (width, height), interpolation=cv2.INTER_AREA).astype(np.uint8)
            for i in images]


def time_it(run, repeats: int, warmup: int = 2) -> tuple[float, float]:
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times), min(times)


def measure(kind: str, target: str, height: int, width: int, repeats: int,
            threads: int | None) -> dict:
    """One row, in its own process."""
    import numpy as np

    left, right = sample_pair(height, width)
    if kind == "onnx":
        from stereo_cli.session import StereoModel

        model = StereoModel(target, threads=threads)
        lf, rf = left[:, :, ::-1].astype(np.float32), right[:, :, ::-1].astype(np.float32)
        median, best = time_it(lambda: model.run(lf, rf), repeats)
        name = Path(target).name
    elif kind == "sgbm":
        import cv2

        from bench.sgbm import sgbm_matcher

        if threads:
            cv2.setNumThreads(threads)
        matcher = sgbm_matcher(int(target))
        median, best = time_it(lambda: matcher.compute(left, right), repeats)
        name = f"OpenCV SGBM 3-way, {target} disp"
    else:  # PyTorch eager on the checkpoint's weights
        import torch

        from export.onnx_export import PaddedIResNet, load_checkpoint

        if threads:
            torch.set_num_threads(threads)
        model, _ = load_checkpoint(target)
        wrapper = PaddedIResNet(model, 2).eval()
        lt = torch.from_numpy(left[:, :, ::-1].copy()).permute(2, 0, 1)[None].float()
        rt = torch.from_numpy(right[:, :, ::-1].copy()).permute(2, 0, 1)[None].float()

        def run():
            with torch.no_grad():
                wrapper(lt, rt)
        median, best = time_it(run, repeats)
        name = f"PyTorch eager i2 ({Path(target).name})"
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"method": name, "size": f"{height}x{width}", "median_s": median, "min_s": best,
            "peak_mb": peak_mb}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--sizes", nargs="+", default=["375x1242", "480x640", "1110x1282"])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--models", nargs="*", default=None)
    parser.add_argument("--no-torch", action="store_true", help="skip the PyTorch eager rows")
    args = parser.parse_args()
    models = args.models or sorted(glob.glob(str(ROOT / "models" / "iresnet-*.onnx")))
    checkpoints = sorted(glob.glob(str(ROOT / "models" / "*.pt")))
    jobs = []
    for size in args.sizes:
        height, width = (int(v) for v in size.split("x"))
        jobs += [("onnx", m, height, width) for m in models]
        jobs += [("sgbm", d, height, width) for d in ("128", "192")]
        if checkpoints and not args.no_torch:
            jobs.append(("torch", checkpoints[0], height, width))
    print(f"machine: {platform.processor() or platform.machine()}, "
          f"{len(__import__('os').sched_getaffinity(0))} cores usable; repeats {args.repeats}")
    print("| method | size (HxW) | median s | min s | peak MB |")
    print("|---|---|---|---|---|")
    for job in jobs:
        with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
            row = pool.submit(measure, *job, args.repeats, args.threads).result()
        print(f"| {row['method']} | {row['size']} | {row['median_s']:.3f} | {row['min_s']:.3f} "
              f"| {row['peak_mb']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
