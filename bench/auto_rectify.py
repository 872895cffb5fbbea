"""`--rectify auto`: what it costs, how well it puts rows back, and what the disparity loses.

    python -m bench.auto_rectify [--photos DIR] [--rounds 3]

1. Time: the OAK-D pairs (640x480, shared/data/oakd) through the default method in this
   process, as they are and with rectify="auto" (estimated from each pair, as the pair
   command does); seconds per pair (median over pairs of the best round) and the difference.
   The estimate alone is timed too.
2. Rows: every .mpo under DIR (real 3D photos, e.g. Pillow's test images: `pip download
   --no-binary :all: --no-deps pillow` holds four in Tests/images), estimated as they are:
   matches kept, vertical disparity of those matches before and after (median, 95th
   percentile, px), the converged offset.
3. Disparity: scikit-image's motorcycle (evaluation only, never tuned on), its right view
   turned, shifted down and scaled about its centre, then run with rectify="auto"; EPE and
   bad-2 (%) over the valid ground truth against the unperturbed pair's, after the constant
   offset (the median difference) is taken out, in the left view's grid.  Beside it, the
   same turned view put back by the exact inverse of what turned it (bicubic, as auto
   resamples): what the perturbation's own resampling and lost borders cost, which no
   rectification can win back.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from bench.accuracy import motorcycle, oakd_pairs
from stereo_cli import predict
from stereo_cli.cameras.auto_rectify import estimate_rectification
from stereo_cli.cameras.stereo_photos import read_mpo

PERTURBATIONS = ((0.2, 1.0, 1.005), (0.5, 2.5, 1.01), (1.0, 4.0, 1.02), (-0.7, 3.0, 0.985))


def best_seconds(function, rounds: int) -> float:
    best = float("inf")
    for _ in range(rounds):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return best


def timing_rows(pairs, rounds: int) -> list[str]:
    predict(*pairs[0])  # the model loaded once, outside the timings
    plain = [best_seconds(lambda p=p: predict(*p), rounds) for p in pairs]
    auto = [best_seconds(lambda p=p: predict(*p, rectify="auto"), rounds) for p in pairs]
    alone = [best_seconds(lambda p=p: estimate_rectification([p]), rounds) for p in pairs]
    plain_s, auto_s, alone_s = (float(np.median(v)) for v in (plain, auto, alone))
    return ["| run (640x480, sgbm-fused) | s per pair |", "|---|---|",
            f"| as rectified | {plain_s:.3f} |", f"| rectify='auto' | {auto_s:.3f} |",
            f"| added | {auto_s - plain_s:+.3f} |", f"| the estimate alone | {alone_s:.3f} |"]


def photo_rows(folder: Path) -> list[str]:
    rows = ["| photo | size | matches | rows before (median / p95 px) | rows after | offset px |",
            "|---|---|---|---|---|---|"]
    for path in sorted(folder.rglob("*.mpo")):
        try:
            left, right = read_mpo(path)
            report = estimate_rectification([(left, right)]).report
        except Exception as error:  # a damaged test file: say so, go on
            rows.append(f"| {path.name} | | {str(error)[:60]} | | | |")
            continue
        before, after = report.rows_before_px, report.rows_after_px
        rows.append(f"| {path.name} | {left.shape[1]}x{left.shape[0]} | {report.matches} | "
                    f"{before[0]:.2f} / {before[1]:.2f} | {after[0]:.2f} / {after[1]:.2f} | "
                    f"{report.offset_px:.0f} |")
    return rows


def offset_free_scores(disparity, truth) -> tuple[float, float]:
    valid = np.isfinite(truth) & np.isfinite(disparity)
    difference = disparity[valid] - truth[valid]
    difference -= np.median(difference)
    return float(np.mean(np.abs(difference))), float(np.mean(np.abs(difference) > 2) * 100)


def disparity_rows() -> list[str]:
    left, right, truth = motorcycle()
    left, right = left.astype(np.float32), right.astype(np.float32)
    height, width = truth.shape
    epe, bad = offset_free_scores(predict(left, right), truth)
    rows = ["| right view (turn deg, down px, scale) | EPE px | bad-2 % | exact inverse: EPE, "
            "bad-2 |", "|---|---|---|---|", f"| as recorded | {epe:.3f} | {bad:.2f} | |"]
    for degrees, down, scale in PERTURBATIONS:
        matrix = cv2.getRotationMatrix2D(((width - 1) / 2, (height - 1) / 2), -degrees, scale)
        matrix[1, 2] += down
        moved = cv2.warpAffine(right, matrix, (width, height), flags=cv2.INTER_LINEAR)
        epe_moved, bad_moved = offset_free_scores(predict(left, moved, rectify="auto"), truth)
        inverse = np.linalg.inv(np.vstack([matrix, [0, 0, 1]]))
        back = np.clip(cv2.warpPerspective(moved, inverse, (width, height),
                                           flags=cv2.INTER_CUBIC), 0, 255)
        epe_back, bad_back = offset_free_scores(predict(left, back), truth)
        rows.append(f"| {degrees:+.1f}, {down:.1f}, {scale:.3f}, rectify='auto' | "
                    f"{epe_moved:.3f} ({epe_moved / epe - 1:+.1%}) | {bad_moved:.2f} "
                    f"({bad_moved / bad - 1:+.1%}) | {epe_back:.3f} ({epe_back / epe - 1:+.1%}),"
                    f" {bad_back:.2f} ({bad_back / bad - 1:+.1%}) |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos", type=Path, help="A folder of real .mpo 3D photos.")
    parser.add_argument("--rounds", type=int, default=3)
    arguments = parser.parse_args()
    pairs = oakd_pairs()
    if pairs:
        print("\n".join(timing_rows(list(pairs), arguments.rounds)), end="\n\n")
    if arguments.photos:
        print("\n".join(photo_rows(arguments.photos)), end="\n\n")
    print("\n".join(disparity_rows()))


if __name__ == "__main__":
    main()
