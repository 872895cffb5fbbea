"""Synthetic data throughput: pairs/s of the training source (render + augmentation).

    python -m bench.data [--count 40] [--crops 192x384 256x512]

Compare with what training consumes: batch / seconds per step (the CSV log's wall_seconds).
"""
from __future__ import annotations

import argparse
import time

from export.data.sources import MixedStereo, parse_source


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--count", type=int, default=40)
    parser.add_argument("--crops", nargs="+", default=["192x384", "256x512"])
    args = parser.parse_args()
    print("| crop (HxW) | pairs/s (one core) |")
    print("|---|---|")
    for crop in args.crops:
        height, width = (int(v) for v in crop.split("x"))
        dataset = MixedStereo([parse_source("synthetic")], (height, width), seed=123)
        dataset[0]  # load the photo textures once
        started = time.perf_counter()
        for index in range(1, args.count + 1):
            dataset[index]
        print(f"| {crop} | {args.count / (time.perf_counter() - started):.1f} |")


if __name__ == "__main__":
    main()
