"""SGBM's own setting chosen by measurement (issue 33): the settings of bench.sgbm's grid on
the synthetic world without per-view differences and on the OAK-D pairs, ranked by the rule
of docs/methods.md ("How SGBM's own setting is to be chosen").  Never the evaluation pairs.

    python -m bench.sgbm_choice [--scenes 32] [--top 15] [--no-time-budget] [--threads 2]
    python -m bench.sgbm_choice --evaluate MODE BLOCK P1 P2 UNIQUENESS SPECKLE

First every setting is timed on the desk pair at 375x1242, beside the default; only those
within the time budget (the current setting's time plus 10 % of the default's) are scored,
unless --no-time-budget (the first scoring's rule).  Prints the current setting's row, the
rule's winner, and the best rows by the rule's rank.

--evaluate puts one setting (the winner) through the gate after the rule: `sgbm-fused` and
`sgbm` with it against the current setting on the motorcycle (evaluation only), the OAK-D
proxy and the time at 375x1242, in one run.
"""
from __future__ import annotations

import argparse
import statistics

import numpy as np

from bench.accuracy import (CHANGE_TIME_BUDGET, method_function, motorcycle, oakd_pairs,
                            photometric_proxy, real_cells, scores)
from bench.sgbm import SGBM_GRID, fixed_matches
from bench.speed import sample_pair_rgb, time_it
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.metrics import endpoint_metrics
from stereo_cli.methods import ClassicalMethod, FusedMethod
from stereo_cli.methods.classical import (LR_TOLERANCE_PX, MODES, SETTING, SgbmSetting,
                                          coarse_range, disparity_range, fitting_range)
from stereo_cli.network.session import StereoModel

SCENE_HW = (256, 512)
SCENE_DISPARITIES = 128
CONSISTENT_SLACK_POINTS = 2.0
assert LR_TOLERANCE_PX == 1  # the grid's disp12MaxDiff


def synthetic_bad2(setting: SgbmSetting, scenes) -> float:
    """bad-2 (%) pooled over the scenes' valid ground truth, holes filled as the devkit does."""
    estimates, truths = [], []
    for scene in scenes:
        estimates.append(fixed_matches(setting, scene.left, scene.right, SCENE_DISPARITIES)
                         .filled().ravel())
        truths.append(scene.disparity_px.ravel())
    return endpoint_metrics(np.concatenate(estimates), np.concatenate(truths), (2,))["bad2"]


def oakd_scores(setting: SgbmSetting, pairs) -> dict[str, float]:
    """The photometric proxy of the setting at the product's range rule."""
    def method(left, right):
        searched = fitting_range(coarse_range(left, right), left.shape[1])
        return fixed_matches(setting, left, right, searched).filled()
    return photometric_proxy(pairs, method)


TIMING_REPEATS = 5
TIMING_HW = (375, 1242)


def desk_seconds(settings, threads: int) -> tuple[float, dict[SgbmSetting, float]]:
    """(the default's time, {setting: its SGBM's time}) on the desk pair at 375x1242, each
    SGBM at the range the default searches there: medians of TIMING_REPEATS, one run."""
    left, right = sample_pair_rgb(*TIMING_HW)
    default = FusedMethod(StereoModel(None, threads=threads, runtime="onnxruntime"))
    default_s = statistics.median(time_it(lambda: default.predict(left, right),
                                          TIMING_REPEATS))
    searched = fitting_range(disparity_range(default.network.predict(left, right)),
                             left.shape[1])
    return default_s, {setting: statistics.median(time_it(
        lambda: fixed_matches(setting, left, right, searched), TIMING_REPEATS))
        for setting in settings}


def within_budget(seconds: dict[SgbmSetting, float], default_s: float,
                  current: SgbmSetting = SETTING) -> list[SgbmSetting]:
    """The settings whose time is at most the current setting's plus CHANGE_TIME_BUDGET of
    the default's (docs/methods.md, before rule 1)."""
    ceiling = seconds[current] + CHANGE_TIME_BUDGET * default_s
    return [setting for setting, s in seconds.items() if s <= ceiling]


def chosen(rows: list[dict], current_setting: SgbmSetting = SETTING) -> dict:
    """The rule's winner among rows {'setting', 'bad2', 'error', 'consistent'} (the
    settings that the time budget let through, in the second scoring)."""
    current = next(r for r in rows if r["setting"] == current_setting)
    qualified = [r for r in rows
                 if r["consistent"] >= current["consistent"] - CONSISTENT_SLACK_POINTS]
    for key in ("bad2", "error"):
        for rank, row in enumerate(sorted(qualified, key=lambda r: r[key])):
            row[f"{key}_rank"] = rank + 1
    return min(qualified, key=lambda r: (r["bad2_rank"] + r["error_rank"], r["bad2"]))


GATE_ROUNDS = 3


def gate_rows(candidate: SgbmSetting, threads: int) -> dict[str, list[dict]]:
    """{'sgbm-fused': rows, 'sgbm': rows}, each [current, candidate] as {'setting',
    'motorcycle', 'oakd', 'seconds'}: the method with each setting, its time on the desk pair
    at 375x1242 (medians over GATE_ROUNDS interleaved rounds of TIMING_REPEATS)."""
    left, right, truth = motorcycle()
    pairs = oakd_pairs()
    desk_left, desk_right = sample_pair_rgb(*TIMING_HW)
    network = StereoModel(None, threads=threads, runtime="onnxruntime")
    methods = {"sgbm-fused": lambda s: FusedMethod(network, sgbm_setting=s),
               "sgbm": ClassicalMethod}
    table = {}
    for name, make in methods.items():
        rows = []
        for setting in (SETTING, candidate):
            run = method_function(make(setting))
            rows.append({"setting": setting, "motorcycle": scores(run(left, right), truth),
                         "oakd": photometric_proxy(pairs, run), "times": []})
        for _ in range(GATE_ROUNDS):
            for row in rows:
                method = make(row["setting"])
                row["times"] += time_it(lambda: method.predict(desk_left, desk_right),
                                        TIMING_REPEATS)
        for row in rows:
            row["seconds"] = statistics.median(row.pop("times"))
        table[name] = rows
    return table


def passes_gate(current: dict, candidate: dict) -> bool:
    """docs/methods.md, after rule 3: the candidate lowers the motorcycle's bad-2 and EPE,
    does not raise the OAK-D photometric error, and adds at most CHANGE_TIME_BUDGET to the
    method's time."""
    moto, base = candidate["motorcycle"], current["motorcycle"]
    return (moto["bad2"] < base["bad2"] and moto["epe"] < base["epe"]
            and candidate["oakd"]["error"] <= current["oakd"]["error"]
            and candidate["seconds"] <= (1 + CHANGE_TIME_BUDGET) * current["seconds"])


def print_gate(table: dict[str, list[dict]]) -> None:
    print("| method | SGBM setting | moto EPE | moto bad-2 % | OAK-D photo error | "
          "OAK-D consistent % | s at 375x1242 |")
    print("|---|---|---|---|---|---|---|")
    for name, rows in table.items():
        for row in rows:
            print(f"| {name} | {row['setting'].describe()} | {real_cells(row)} | "
                  f"{row['seconds']:.3f} |")
    for name, (current, candidate) in table.items():
        verdict = "passes" if passes_gate(current, candidate) else "does not pass"
        print(f"{name}: the candidate {verdict} the gate")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--no-time-budget", action="store_true",
                        help="score every setting (the first scoring's rule)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--evaluate", nargs=6, metavar=("MODE", "BLOCK", "P1", "P2",
                                                        "UNIQUENESS", "SPECKLE"),
                        help="put this setting through the gate after the rule")
    args = parser.parse_args()
    import cv2
    cv2.setNumThreads(args.threads)
    pairs = oakd_pairs()
    if not pairs:
        raise SystemExit("the OAK-D pairs (../shared/data/oakd) are not beside the checkout")
    if args.evaluate:
        mode, *numbers = args.evaluate
        if mode not in MODES or not all(n.isdigit() for n in numbers):
            parser.error(f"--evaluate takes a mode ({', '.join(MODES)}) and five whole numbers")
        block, p1, p2, uniqueness, speckle = map(int, numbers)
        print_gate(gate_rows(SgbmSetting(block, mode, p1, p2, uniqueness, speckle),
                             args.threads))
        return
    config = SceneConfig(height=SCENE_HW[0], width=SCENE_HW[1],
                         max_disparity_px=SCENE_DISPARITIES, photometric=False)
    scenes = [validation_scene(i, config) for i in range(args.scenes)]
    settings = SGBM_GRID
    seconds = {}
    if not args.no_time_budget:
        default_s, seconds = desk_seconds(SGBM_GRID, args.threads)
        settings = within_budget(seconds, default_s)
        print(f"the default: {1000 * default_s:.0f} ms; the current SGBM "
              f"{1000 * seconds[SETTING]:.0f} ms; {len(settings)} of {len(SGBM_GRID)} settings "
              f"within {1000 * (seconds[SETTING] + CHANGE_TIME_BUDGET * default_s):.0f} ms",
              flush=True)
        for setting, s in seconds.items():
            print(f"  {setting.describe()}: {1000 * s:.0f} ms", flush=True)
    rows = []
    for setting in settings:
        rows.append({"setting": setting, "bad2": synthetic_bad2(setting, scenes),
                     **oakd_scores(setting, pairs)})
        print(f"{len(rows)}/{len(settings)} {setting.describe()}: bad-2 "
              f"{rows[-1]['bad2']:.2f} %, OAK-D {rows[-1]['error']:.3f} / "
              f"{rows[-1]['consistent']:.1f} %", flush=True)
    winner = chosen(rows)
    current = next(r for r in rows if r["setting"] == SETTING)
    print("\n| setting | synthetic bad-2 % | OAK-D photo error | OAK-D consistent % | rank sum "
          "| SGBM ms at 375x1242 |")
    print("|---|---|---|---|---|---|")
    ranked = sorted((r for r in rows if "bad2_rank" in r),
                    key=lambda r: (r["bad2_rank"] + r["error_rank"], r["bad2"]))
    for row in [current, *[r for r in ranked[:args.top] if r is not current]]:
        rank = row["bad2_rank"] + row["error_rank"] if "bad2_rank" in row else "-"
        mark = " (current)" if row is current else " (the rule's winner)" if row is winner else ""
        ms = f"{1000 * seconds[row['setting']]:.0f}" if seconds else "-"
        print(f"| {row['setting'].describe()}{mark} | {row['bad2']:.2f} | {row['error']:.3f} "
              f"| {row['consistent']:.1f} | {rank} | {ms} |")
    better = winner["bad2"] < current["bad2"] and winner["error"] < current["error"]
    print(f"\nwinner: {winner['setting'].describe()}; "
          f"{'beats' if better else 'does not beat'} the current setting on both measures")


if __name__ == "__main__":
    main()
