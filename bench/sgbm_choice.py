"""SGBM's own setting chosen by measurement (issue 33): every setting of bench.sgbm's grid on
the synthetic world without per-view differences and on the OAK-D pairs, ranked by the rule
of docs/methods.md ("How SGBM's own setting is to be chosen").  Never the evaluation pairs.

    python -m bench.sgbm_choice [--scenes 32] [--top 15]

Prints the current setting's row, the rule's winner, and the best rows by the rule's rank.
"""
from __future__ import annotations

import argparse

import numpy as np

from bench.accuracy import oakd_pairs, photometric_proxy
from bench.sgbm import SGBM_GRID, SgbmSetting
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.evaluation.metrics import endpoint_metrics
from stereo_cli.methods.classical import (BLOCK_SIZE_PX, LR_TOLERANCE_PX, classical_estimate,
                                          fitting_range)

SCENE_HW = (256, 512)
SCENE_DISPARITIES = 128
CONSISTENT_SLACK_POINTS = 2.0
# the product's setting today (stereo_cli.methods.classical: 3-way, 5 px block, P1/P2 8/32,
# uniqueness 10, the speckle filter on)
CURRENT = SgbmSetting(BLOCK_SIZE_PX, "3-way", 8, 32, 10, 100)
assert LR_TOLERANCE_PX == 1  # the grid's disp12MaxDiff


def synthetic_bad2(setting: SgbmSetting, scenes) -> float:
    """bad-2 (%) pooled over the scenes' valid ground truth, holes filled as the devkit does."""
    estimates, truths = [], []
    for scene in scenes:
        estimates.append(setting.matches(scene.left, scene.right, SCENE_DISPARITIES)
                         .filled().ravel())
        truths.append(scene.disparity_px.ravel())
    return endpoint_metrics(np.concatenate(estimates), np.concatenate(truths), (2,))["bad2"]


def oakd_scores(setting: SgbmSetting, pairs) -> dict[str, float]:
    """The photometric proxy of the setting at the product's range rule."""
    def method(left, right):
        searched = classical_estimate(left, right).num_disparities
        return setting.matches(left, right, fitting_range(searched, left.shape[1])).filled()
    return photometric_proxy(pairs, method)


def chosen(rows: list[dict]) -> dict:
    """The rule's winner among rows {'setting', 'bad2', 'error', 'consistent'}."""
    current = next(r for r in rows if r["setting"] == CURRENT)
    qualified = [r for r in rows
                 if r["consistent"] >= current["consistent"] - CONSISTENT_SLACK_POINTS]
    for key in ("bad2", "error"):
        for rank, row in enumerate(sorted(qualified, key=lambda r: r[key])):
            row[f"{key}_rank"] = rank + 1
    return min(qualified, key=lambda r: (r["bad2_rank"] + r["error_rank"], r["bad2"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    config = SceneConfig(height=SCENE_HW[0], width=SCENE_HW[1],
                         max_disparity_px=SCENE_DISPARITIES, photometric=False)
    scenes = [validation_scene(i, config) for i in range(args.scenes)]
    pairs = oakd_pairs()
    if not pairs:
        raise SystemExit("the OAK-D pairs (../shared/data/oakd) are not beside the checkout")
    rows = []
    for setting in SGBM_GRID:
        rows.append({"setting": setting, "bad2": synthetic_bad2(setting, scenes),
                     **oakd_scores(setting, pairs)})
        print(f"{len(rows)}/{len(SGBM_GRID)} {setting.describe()}: bad-2 "
              f"{rows[-1]['bad2']:.2f} %, OAK-D {rows[-1]['error']:.3f} / "
              f"{rows[-1]['consistent']:.1f} %", flush=True)
    winner = chosen(rows)
    current = next(r for r in rows if r["setting"] == CURRENT)
    print("\n| setting | synthetic bad-2 % | OAK-D photo error | OAK-D consistent % | rank sum |")
    print("|---|---|---|---|---|")
    ranked = sorted((r for r in rows if "bad2_rank" in r),
                    key=lambda r: (r["bad2_rank"] + r["error_rank"], r["bad2"]))
    for row in [current, *[r for r in ranked[:args.top] if r is not current]]:
        rank = row["bad2_rank"] + row["error_rank"] if "bad2_rank" in row else "-"
        mark = " (current)" if row is current else " (the rule's winner)" if row is winner else ""
        print(f"| {row['setting'].describe()}{mark} | {row['bad2']:.2f} | {row['error']:.3f} "
              f"| {row['consistent']:.1f} | {rank} |")
    better = winner["bad2"] < current["bad2"] and winner["error"] < current["error"]
    print(f"\nwinner: {winner['setting'].describe()}; "
          f"{'beats' if better else 'does not beat'} the current setting on both measures")


if __name__ == "__main__":
    main()
