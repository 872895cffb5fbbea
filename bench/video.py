"""Frames per second of `stereo-disp video` against `stereo-disp batch --sbs` on the same
frames, and of OpenCV SGBM alone (128 disparities) on them: a side-by-side video of the
sample desk pair panning, and its frames (as OpenCV decodes them) as PNG files in a folder.

    python -m bench.video [--frames 24] [--sizes 640x480 1242x375] [--rounds 2]
                          [--method sgbm-fused]

Each command row is the installed command timed from start to exit (model loading and
writing included): `video` writes the colour video and a KITTI PNG per frame (--frames),
`batch` a KITTI PNG and a colour PNG per frame; `video --rerun` also records every frame for
the Rerun viewer (the left view, disparity, depth and point cloud at the default stride;
needs the viewer extra); `video --method sgbm` is the classical method
through the same command.  The SGBM row is cv2.StereoSGBM (3-way, 128 disparities) on the
decoded frames in this process, nothing read or written: the ceiling a classical matcher
sets.  The rounds alternate the rows, and each gives its best round.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from bench.throughput import installed_command, timed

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


def sgbm_seconds(pngs: Path) -> float:
    """OpenCV SGBM (3-way, 128 disparities) over every frame of the folder, decoded first."""
    import time

    from bench.sgbm import sgbm_matcher

    frames = [cv2.imread(str(p)) for p in sorted(pngs.glob("*.png"))]
    matcher = sgbm_matcher(128)
    started = time.perf_counter()
    for frame in frames:
        half = frame.shape[1] // 2
        matcher.compute(frame[:, :half], frame[:, half:])
    return time.perf_counter() - started


def size_rows(exe: str, frames: int, width: int, height: int, rounds: int, method: str
              ) -> dict[str, float]:
    """{row: best seconds} for one frame size."""
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        video, pngs = make_inputs(work, frames, width, height)
        commands = {
            f"video --method {method} (colour video + --frames PNGs)":
                lambda k: [exe, "video", str(video), "--sbs", "-o", str(work / f"v{k}.mp4"),
                           "--frames", str(work / f"vf{k}"), "-q", "--method", method],
            f"video --method {method} --rerun (the same, recorded with depth and cloud)":
                lambda k: [exe, "video", str(video), "--sbs", "-o", str(work / f"r{k}.mp4"),
                           "--frames", str(work / f"rf{k}"), "-q", "--method", method,
                           "--focal", "500", "--baseline", "0.1", "--rerun",
                           str(work / f"r{k}.rrd")],
            f"batch --sbs --method {method} (PNG + colour PNG)":
                lambda k: [exe, "batch", str(pngs), "--sbs", "-o", str(work / f"b{k}"), "-q",
                           "--method", method],
            "video --method sgbm":
                lambda k: [exe, "video", str(video), "--sbs", "-o", str(work / f"s{k}.mp4"),
                           "-q", "--method", "sgbm"],
        }
        best = {name: float("inf") for name in [*commands, "OpenCV SGBM 3-way, 128 disp"]}
        for round_index in range(rounds):  # alternated: a slow spell hits every row
            for name, make in commands.items():
                best[name] = min(best[name], timed([make(round_index)]))
            best["OpenCV SGBM 3-way, 128 disp"] = min(best["OpenCV SGBM 3-way, 128 disp"],
                                                      sgbm_seconds(pngs))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--sizes", nargs="+", default=["640x480", "1242x375"],
                        help="one view's WIDTHxHEIGHT")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--method", default="sgbm-fused")
    args = parser.parse_args()
    exe = installed_command()
    print(f"| {args.frames} side-by-side frames, best of {args.rounds} rounds | view size "
          "| seconds | frames/s |")
    print("|---|---|---|---|")
    for size in args.sizes:
        width, height = (int(v) for v in size.split("x"))
        for name, seconds in size_rows(exe, args.frames, width, height, args.rounds,
                                       args.method).items():
            print(f"| {name} | {size} | {seconds:.1f} | {args.frames / seconds:.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
