"""How many refinements `sgbm-fused`'s network runs (issue 34): the method with the shipped i1,
i2 and i3 graphs, scored by the rule of docs/methods.md (the default's rules 1 and 3: the
motorcycle's EPE and bad-2, the OAK-D photometric proxy, the lowest bad-2 winning unless a
faster candidate is within 0.2 points of it) and timed at 375x1242 in the same run.

    python -m bench.iterations [--repeats 10] [--threads 2]

Prints a markdown table and the rule's winner.
"""
from __future__ import annotations

import argparse
import statistics

import numpy as np

from bench.accuracy import (fastest_near_best, motorcycle, oakd_pairs, photometric_proxy,
                            real_cells, scores)
from bench.speed import sample_pair_rgb, time_it
from stereo_cli.methods import FusedMethod
from stereo_cli.network.session import StereoModel

REFINEMENTS = (1, 2, 3)


def candidate_rows(threads: int, repeats: int) -> list[dict]:
    """{'iterations', 'motorcycle', 'oakd', 'seconds'} per refinement count: the scores, and
    the method's median time on the desk pair at 375x1242."""
    left, right, truth = motorcycle()
    pairs = oakd_pairs()
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    rows = []
    for iterations in REFINEMENTS:
        method = FusedMethod(StereoModel(None, iterations, threads, runtime="onnxruntime"))

        def run(a, b):
            return method.predict(a.astype(np.float32), b.astype(np.float32))
        rows.append({"iterations": iterations, "motorcycle": scores(run(left, right), truth),
                     "oakd": photometric_proxy(pairs, run) if pairs else None,
                     "seconds": statistics.median(time_it(lambda: run(desk_left, desk_right),
                                                          repeats))})
    return rows


def winner(rows: list[dict], current: int) -> dict:
    """The rule's choice: among the rows no worse than the current count on the OAK-D proxy,
    the fastest whose motorcycle bad-2 is within 0.2 points of the lowest (rule 3)."""
    base = next(r for r in rows if r["iterations"] == current)
    allowed = [r for r in rows if r["oakd"] is None or base["oakd"] is None or
               r["oakd"]["error"] <= base["oakd"]["error"]]
    return fastest_near_best(allowed, lambda r: r["seconds"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--current", type=int, default=2,
                        help="the refinement count the default ran before")
    args = parser.parse_args()
    import cv2
    cv2.setNumThreads(args.threads)
    rows = candidate_rows(args.threads, args.repeats)
    print("| refinements | moto EPE | moto bad-2 % | OAK-D photo error | OAK-D LR-consistent % | "
          "s at 375x1242 |")
    print("|---|---|---|---|---|---|")
    for row in rows:
        print(f"| i{row['iterations']} | {real_cells(row)} | {row['seconds']:.3f} |")
    print(f"\nthe rule's winner: i{winner(rows, args.current)['iterations']}")


if __name__ == "__main__":
    main()
