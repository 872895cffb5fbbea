"""Peak memory of one inference by input size and engine, and the fit stereo_cli/network/memory.py uses.

    python -m bench.memory [--sizes 480x640 1000x1500 1500x2250] [--iters 2]

Each row is a fresh process (peak RSS of that process after one pair, images included);
the fit is peak = base + bytes_per_pixel * H * W by least squares per engine.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PROBE = """
import resource, sys, numpy as np
from stereo_cli.network.session import StereoModel
height, width, runtime, iterations = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
model = StereoModel(runtime=runtime, iterations=iterations)
left = np.random.default_rng(0).uniform(0, 255, (height, width, 3)).astype(np.float32)
model.predict(left, np.roll(left, -5, 1))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def peak_bytes(height: int, width: int, runtime: str, iterations: int) -> int:
    done = subprocess.run([sys.executable, "-c", PROBE, str(height), str(width), runtime,
                           str(iterations)], cwd=ROOT, capture_output=True, text=True,
                          check=True)
    return int(done.stdout.strip().splitlines()[-1])


def fit(pixels: list[int], peaks: list[int]) -> tuple[float, float]:
    """(base bytes, bytes per pixel) of the least-squares line through the points."""
    slope, base = np.polyfit(np.array(pixels, float), np.array(peaks, float), 1)
    return float(base), float(slope)


def main() -> None:
    from bench.variants import installed_runtimes

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["480x640", "1000x1500", "1500x2250"])
    parser.add_argument("--iters", type=int, default=2)
    args = parser.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes]
    print("| engine | " + " | ".join(f"{h}x{w} peak MB" for h, w in sizes) +
          " | base MB | bytes per pixel |")
    print("|---" * (len(sizes) + 3) + "|")
    for runtime in installed_runtimes():
        peaks = [peak_bytes(h, w, runtime, args.iters) for h, w in sizes]
        base, per_pixel = fit([h * w for h, w in sizes], peaks)
        print(f"| {runtime} | " + " | ".join(f"{p / 2 ** 20:.0f}" for p in peaks) +
              f" | {base / 2 ** 20:.0f} | {per_pixel:.0f} |", flush=True)


if __name__ == "__main__":
    main()
