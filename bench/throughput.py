"""Pairs per second of `stereo-disp batch` at 375x1242: one process, two shards side by side,
and Ray with two workers, in one run.

    python -m bench.throughput [--pairs 32] [--iters 2]

Every row is the installed command, timed from start to exit (model loading, Ray's cluster
start, writing the PNGs included), over the same folder of pairs (the sample desk pair
resized to 1242x375) into a fresh output folder.  The shards and the Ray workers take one
thread each; the single process takes the default (all physical cores).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent.parent
SIZE = (1242, 375)  # width, height: KITTI


def make_pairs(folder: Path, count: int) -> None:
    left = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_left.png")), SIZE)
    right = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_right.png")), SIZE)
    for index in range(count):
        scene = folder / f"{index:04d}"
        scene.mkdir(parents=True)
        cv2.imwrite(str(scene / "pair_left.png"), left)
        cv2.imwrite(str(scene / "pair_right.png"), right)


def installed_command() -> str:
    """The `stereo-disp` on PATH; SystemExit with the fix when there is none."""
    exe = shutil.which("stereo-disp")
    if not exe:
        raise SystemExit("stereo-disp is not installed: pip install -e .")
    return exe


def timed(commands: list[list[str]], env: dict | None = None) -> float:
    """Seconds from starting the commands side by side (in `env`, default this process's)
    until the last one exits."""
    started = time.perf_counter()
    processes = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  env=env) for c in commands]
    for process, command in zip(processes, commands):
        _, stderr = process.communicate()
        if process.returncode:
            raise SystemExit(f"{' '.join(command)} failed:\n{stderr.decode()[-2000:]}")
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pairs", type=int, default=32)
    parser.add_argument("--iters", default="2")
    args = parser.parse_args()
    exe = installed_command()
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        make_pairs(work / "in", args.pairs)
        base = [exe, "batch", str(work / "in"), "-q", "--no-color", "--iters", args.iters]
        rows = [
            ("one process", None, [[*base, "-o", str(work / "one")]]),
            ("two shards side by side", "1 each",
             [[*base, "-o", str(work / "shards"), "--threads", "1", "--shard", f"{k}/2"]
              for k in (1, 2)]),
        ]
        try:
            import ray  # noqa: F401
            rows.append(("Ray, two workers (local cluster)", "1 each",
                         [[*base, "-o", str(work / "ray"), "--threads", "1", "--ray",
                           "--ray-workers", "2"]]))
        except ImportError:
            print("(Ray is not installed: pip install -e '.[ray]' for its row)")
        print(f"| {args.pairs} pairs at {SIZE[1]}x{SIZE[0]}, i{args.iters} | threads | "
              "seconds | pairs/s |")
        print("|---|---|---|---|")
        for name, threads, commands in rows:
            seconds = timed(commands)
            print(f"| {name} | {threads or 'default'} | {seconds:.1f} | "
                  f"{args.pairs / seconds:.2f} |", flush=True)


if __name__ == "__main__":
    main()
