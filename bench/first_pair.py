"""One pair, one process: what `stereo-disp L R` costs from start to exit in each engine,
OpenVINO with its compiled-model cache cold (off) and warm (stereo_cli.network.openvino_cache).

    python -m bench.first_pair [--sizes 480x640 375x1242] [--rounds 3] [--method sgbm-fused]

The sample pair resized to each size; each row is the best of --rounds runs, alternated.
This is what decides `--runtime auto` for a single pair.
"""
from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import cv2

from bench.throughput import installed_command, timed

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["480x640", "375x1242"])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--method", default="sgbm-fused")
    args = parser.parse_args()
    exe = installed_command()
    print(f"| one pair, --method {args.method}, start to exit | size (HxW) | best of "
          f"{args.rounds}, s |")
    print("|---|---|---|")
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for size in args.sizes:
            height, width = (int(v) for v in size.split("x"))
            pair = []
            for side in ("left", "right"):
                image = cv2.imread(str(ROOT / "examples" / f"desk_{side}.png"))
                path = work / f"{side}-{size}.png"
                cv2.imwrite(str(path), cv2.resize(image, (width, height),
                                                  interpolation=cv2.INTER_AREA))
                pair.append(str(path))
            command = [exe, *pair, "-o", str(work / "d.png"), "-q", "--no-color",
                       "--method", args.method]
            warm = {**os.environ, "STEREO_DISP_CACHE_DIR": str(work / "cache")}
            cold = {**os.environ, "STEREO_DISP_CACHE": "off"}
            timed([command + ["--runtime", "openvino"]], env=warm)  # fills the cache
            rows = {"onnxruntime": (["--runtime", "onnxruntime"], None),
                    "openvino, no cache": (["--runtime", "openvino"], cold),
                    "openvino, cache warm": (["--runtime", "openvino"], warm)}
            best = {name: float("inf") for name in rows}
            for _ in range(args.rounds):
                for name, (extra, env) in rows.items():
                    best[name] = min(best[name], timed([command + extra], env=env))
            for name, seconds in best.items():
                print(f"| {name} | {size} | {seconds:.2f} |", flush=True)


if __name__ == "__main__":
    main()
