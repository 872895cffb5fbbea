"""Frames per second of `stereo-disp video` against `stereo-disp batch --sbs` on the same
frames: a side-by-side video of the sample desk pair panning, and its frames (as OpenCV
decodes them) as PNG files in a folder.

    python -m bench.video [--frames 24] [--size 640x480] [--rounds 2] [--method sgbm-fused]

Each row is the installed command timed from start to exit (model loading and writing
included): `video` writes the colour video and a KITTI PNG per frame (--frames), `batch` a
KITTI PNG and a colour PNG per frame.  The rounds alternate the two commands, and each row
gives the best round.
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from bench.throughput import timed

ROOT = Path(__file__).resolve().parent.parent


def make_inputs(folder: Path, frames: int, width: int, height: int) -> tuple[Path, Path]:
    """(a side-by-side MJPG video of `frames` frames, a folder of the same frames as PNGs)."""
    left = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_left.png")), (width, height))
    right = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_right.png")), (width, height))
    video = folder / "pan.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30,
                             (2 * width, height))
    for index in range(frames):
        writer.write(cv2.hconcat([np.roll(left, 2 * index, axis=1),
                                  np.roll(right, 2 * index, axis=1)]))
    writer.release()
    pngs = folder / "frames"
    pngs.mkdir()
    capture, index = cv2.VideoCapture(str(video)), 0
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        cv2.imwrite(str(pngs / f"{index:06d}.png"), frame)
        index += 1
    return video, pngs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", default="640x480", help="one view's WIDTHxHEIGHT")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--method", default="sgbm-fused")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    exe = shutil.which("stereo-disp")
    if not exe:
        raise SystemExit("stereo-disp is not installed: pip install -e .")
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        video, pngs = make_inputs(work, args.frames, width, height)
        commands = {
            "video (colour video + --frames PNGs)":
                lambda k: [exe, "video", str(video), "--sbs", "-o", str(work / f"v{k}.mp4"),
                           "--frames", str(work / f"vf{k}"), "-q", "--method", args.method],
            "batch --sbs (PNG + colour PNG)":
                lambda k: [exe, "batch", str(pngs), "--sbs", "-o", str(work / f"b{k}"), "-q",
                           "--method", args.method],
        }
        best = {name: float("inf") for name in commands}
        for round_index in range(args.rounds):  # alternated: a slow spell hits both
            for name, make in commands.items():
                best[name] = min(best[name], timed([make(round_index)]))
    print(f"| {args.frames} side-by-side frames, {width}x{height} per view, --method "
          f"{args.method} | seconds | frames/s |")
    print("|---|---|---|")
    for name, seconds in best.items():
        print(f"| {name} | {seconds:.1f} | {args.frames / seconds:.2f} |")
    video_s, batch_s = best.values()
    print(f"\nvideo's frames/s = {batch_s / video_s:.2f} x batch's (best of {args.rounds} "
          "rounds each)")


if __name__ == "__main__":
    main()
