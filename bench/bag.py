"""Pairs per second of `stereo-disp bag` against `stereo-disp batch` on the same pairs, and
what reading and writing the bag cost alone: the sample desk pair panning, recorded as a
rectified stereo bag with CameraInfo (ROS 1, and ROS 2 in mcap), and as a batch folder of
the same PNGs.

    python -m bench.bag [--pairs 16] [--size 640x480] [--rounds 2] [--method sgbm-fused]

The command rows are the installed command timed from start to exit (model loading
included): `bag` writes per pair the DisparityImage, the PointCloud2, the rectified left view
and its CameraInfo; `batch` a KITTI PNG and a colour PNG.  The I/O rows are this process
reading every pair of the bag (decoded, checked) and writing those messages of a disparity
made once, nothing run: their seconds per pair, and that as a share of the `bag` row's.
The rounds alternate the rows, and each gives its best round.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench.throughput import installed_command, timed

ROOT = Path(__file__).resolve().parent.parent
START_NS = 1_700_000_000_000_000_000


def views(pairs: int, width: int, height: int) -> list:
    left = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_left.png")), (width, height))
    right = cv2.resize(cv2.imread(str(ROOT / "examples" / "desk_right.png")), (width, height))
    return [(np.roll(left, 2 * i, axis=1), np.roll(right, 2 * i, axis=1)) for i in range(pairs)]


def record(path: Path, frames: list, storage: str = "mcap") -> Path:
    """A stereo bag of `frames` (BGR uint8 pairs) at 10 Hz: /stereo/{left,right}/image_rect
    (bgr8) and their camera_info (f 500 px, B 0.1 m), written by our own BagWriter."""
    from stereo_cli.ros.bags import BagWriter
    from stereo_cli.ros.messages import MessageMaker

    writer = BagWriter(path, storage)
    maker = MessageMaker(writer.typestore)
    height, width = frames[0][0].shape[:2]
    k = [500.0, 0, width / 2, 0, 500, height / 2, 0, 0, 1]
    for index, pair in enumerate(frames):
        stamp = START_NS + index * 100_000_000
        for side, view, tx in (("left", pair[0], 0.0), ("right", pair[1], -50.0)):
            header = maker.header(stamp, f"{side}_optical")
            writer.write(f"/stereo/{side}/image_rect", stamp, maker.image(header, {
                "height": height, "width": width, "encoding": "bgr8", "is_bigendian": 0,
                "step": 3 * width, "data": view.reshape(-1)}))
            roi = maker.make("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0,
                             height=0, width=0, do_rectify=False)
            writer.write(f"/stereo/{side}/camera_info", stamp, maker.make(
                "sensor_msgs/msg/CameraInfo", header=header, height=height, width=width,
                distortion_model="plumb_bob", d=np.zeros(5), k=np.array(k),
                r=np.eye(3).reshape(-1),
                p=np.array([500.0, 0, width / 2, tx, 0, 500, height / 2, 0, 0, 0, 1, 0]),
                binning_x=0, binning_y=0, roi=roi))
    writer.finish()
    return path


def io_seconds_per_pair(bag: Path, output: Path) -> float:
    """Reading every pair of `bag` and writing its messages (of one disparity made once)."""
    from stereo_cli.ros import BagStereo, BagWriter
    from stereo_cli.ros.results import ResultTopics, write_results

    started = time.perf_counter()
    with BagStereo(bag) as source:
        writer = BagWriter(output, "mcap")
        topics = ResultTopics("/stereo", 1 / 256)
        count, disparity = 0, None
        for pair in source:
            if disparity is None:
                disparity = np.full(pair.left.shape[:2], 20.0, np.float32)
            write_results(writer, topics, pair, disparity, 160.0)
            count += 1
        writer.finish()
    return (time.perf_counter() - started) / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pairs", type=int, default=16)
    parser.add_argument("--size", default="640x480", help="one view's WIDTHxHEIGHT")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--method", default="sgbm-fused")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    exe = installed_command()
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        frames = views(args.pairs, width, height)
        bags = {"ROS 1 .bag": record(work / "in.bag", frames),
                "ROS 2 mcap": record(work / "in_mcap", frames, "mcap")}
        folder = work / "pairs"
        folder.mkdir()
        for index, (left, right) in enumerate(frames):
            cv2.imwrite(str(folder / f"{index:06d}_left.png"), left)
            cv2.imwrite(str(folder / f"{index:06d}_right.png"), right)
        outputs = {"ROS 1 .bag": "out{}.bag", "ROS 2 mcap": "out{}_mcap"}
        commands = {f"bag, {kind} in and out": (lambda k, bag=bag, kind=kind: [
            exe, "bag", str(bag), "-o", str(work / outputs[kind].format(k)), "-q",
            "--method", args.method]) for kind, bag in bags.items()}
        commands["batch (PNG + colour PNG)"] = lambda k: [
            exe, "batch", str(folder), "-o", str(work / f"batch{k}"), "-q", "--method",
            args.method]
        best = {name: float("inf") for name in commands}
        io_best = {kind: float("inf") for kind in bags}
        for round_index in range(args.rounds):  # alternated: a slow spell hits every row
            for name, make in commands.items():
                best[name] = min(best[name], timed([make(round_index)]))
            for kind, bag in bags.items():
                io_best[kind] = min(io_best[kind], io_seconds_per_pair(
                    bag, work / f"io{round_index}_{outputs[kind].format('')}"))
    print(f"| {args.pairs} pairs of {args.size}, --method {args.method}, best of "
          f"{args.rounds} rounds | seconds | pairs/s |")
    print("|---|---|---|")
    for name, seconds in best.items():
        print(f"| {name} | {seconds:.1f} | {args.pairs / seconds:.2f} |")
    print()
    print("| reading and writing alone | ms per pair | share of the bag row's time |")
    print("|---|---|---|")
    for kind, seconds in io_best.items():
        row = best[f"bag, {kind} in and out"] / args.pairs
        print(f"| {kind} | {1000 * seconds:.1f} | {100 * seconds / row:.1f} % |")


if __name__ == "__main__":
    main()
