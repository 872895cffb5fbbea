"""The edge step's A/B (issue 33): `sgbm-fused` with 0, 1 and 2 passes of
stereo_cli.methods.edges, scored by the rule of docs/methods.md ("How an edge step is to be
chosen"): the motorcycle's EPE and bad-2, the OAK-D photometric proxy, and each step's time at
375x1242 beside the default's in the same run.

    python -m bench.edges [--repeats 10] [--threads 2]

Prints a markdown table and the rule's winner.
"""
from __future__ import annotations

import argparse
import statistics

import numpy as np

from bench.accuracy import (CHANGE_TIME_BUDGET, fastest_near_best, motorcycle, oakd_pairs,
                            photometric_proxy, real_cells, scores)
from bench.speed import sample_pair_rgb, time_it
from stereo_cli.methods import FusedMethod
from stereo_cli.methods.edges import snapped_to_image_edges
from stereo_cli.network.session import StereoModel

CANDIDATES = {"none": 0, "A": 1, "B": 2}  # name: edge passes


def candidate_rows(model: StereoModel, repeats: int) -> list[dict]:
    """{'name', 'passes', 'motorcycle', 'oakd', 'default_s', 'step_s'} per candidate: the
    step's time on the fused map of the desk pair at 375x1242, the default's time on it."""
    left, right, truth = motorcycle()
    pairs = oakd_pairs()
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    plain = FusedMethod(model, edge_passes=0, surface_cell_px=None)  # as scored (issue 33)
    default_s = statistics.median(time_it(lambda: plain.predict(desk_left, desk_right),
                                          repeats))
    fused = plain.predict(desk_left, desk_right)
    rows = []
    for name, passes in CANDIDATES.items():
        method = FusedMethod(model, edge_passes=passes, surface_cell_px=None)

        def run(a, b):
            return method.predict(a.astype(np.float32), b.astype(np.float32))

        def step():
            out = fused
            for _ in range(passes):
                out = snapped_to_image_edges(desk_left, out)
        rows.append({"name": name, "passes": passes,
                     "motorcycle": scores(run(left, right), truth),
                     "oakd": photometric_proxy(pairs, run) if pairs else None,
                     "default_s": default_s,
                     "step_s": statistics.median(time_it(step, repeats)) if passes else 0.0})
    return rows


def winner(rows: list[dict]) -> dict:
    """The rule's winner: the row `none` unless a candidate qualifies (docs/methods.md)."""
    plain = next(r for r in rows if r["passes"] == 0)

    def qualifies(row: dict) -> bool:
        moto, base = row["motorcycle"], plain["motorcycle"]
        oakd_ok = row["oakd"] is None or row["oakd"]["error"] <= plain["oakd"]["error"]
        return (moto["epe"] < base["epe"] and moto["bad2"] < base["bad2"] and oakd_ok
                and row["step_s"] <= CHANGE_TIME_BUDGET * row["default_s"])
    qualified = [r for r in rows if r["passes"] and qualifies(r)]
    return fastest_near_best(qualified, lambda r: r["step_s"]) if qualified else plain


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    import cv2
    cv2.setNumThreads(args.threads)
    model = StereoModel(None, threads=args.threads, runtime="onnxruntime")
    rows = candidate_rows(model, args.repeats)
    print("| candidate | edge passes | moto EPE | moto bad-2 % | OAK-D photo error | "
          "OAK-D LR-consistent % | step ms at 375x1242 | of the default's time |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['name']} | {row['passes']} | {real_cells(row)} | "
              f"{1000 * row['step_s']:.1f} | {100 * row['step_s'] / row['default_s']:.1f} % |")
    print(f"\nthe default without a step: {1000 * rows[0]['default_s']:.0f} ms; "
          f"the rule's winner: {winner(rows)['name']}")


if __name__ == "__main__":
    main()
