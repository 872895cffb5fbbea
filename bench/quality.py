"""The quality presets' A/B (issue 46): `--quality fast` and `best` picked from a grid of
`sgbm-fused` settings (stereo_cli.methods.quality.QualitySetting).

    python -m bench.quality [--scenes 32] [--repeats 5] [--json OUT]
    python -m bench.quality --timing 30
    python -m bench.quality --best-only --first-scene 744

--timing N times only the presets as they ship (stereo_cli.methods.quality.QUALITIES),
SGBM-128 and the network alone, in N interleaved rounds, and prints each one's median and
fastest time and their ratios to SGBM-128's: the README's time column (the grid's
per-setting ratios are too noisy on a shared machine for a table of record).

The grid: the network's resolution (0.5, 0.625, 0.75, 1 of the pair's size), its refinements
(i1, i2, i3), the edge step's passes (0, 1, 2) and the surface step's grid (none, 12, 16,
24 px), as FAST_GRID and BEST_GRID list them.  Each setting is scored on the synthetic world
without per-view differences (where SGBM behaves as on real pairs: docs/methods.md), 32
scenes at 256x512 from validation scene 232 on (never scored before), disparities up to 128
px: EPE and bad-2 pooled over them; on the OAK-D photometric proxy; and on its time at
375x1242 (the desk sample pair) as a multiple of OpenCV SGBM's (3-way, 128 disparities)
measured beside it.

Each time is the median of --repeats runs, each run of the setting beside one of SGBM-128,
so that a slow spell of the machine weighs on both.

The rule (the second scoring's, 2026-12-22; docs/methods.md has why the first was redone):
- fast: of the settings that beat SGBM at its best on the motorcycle on EPE and bad-2
  (bench.accuracy's oracle row, computed in the same run) and score a lower OAK-D error than
  the issues' reference SGBM (80 disparities, holes filled as the devkit fills them), the
  quickest (as a multiple of SGBM-128's time); within TIME_TIE of it, the lowest synthetic
  bad-2.  None qualifying, fast is the default.  Issue 46 defines fast so ("the quickest
  setting that still beats SGBM at its best on the motorcycle"), so the motorcycle is a gate
  here, as in docs/methods.md's rule for the default; no setting's parameter is tuned on it.
  (The synthetic world cannot be the gate: SGBM at its best there scores several times the
  network's error.)  The issue's target for fast, at most FAST_TARGET x SGBM-128, is
  reported, not a condition.
- best: of the settings that take at most BEST_CEILING x the default's time (as multiples
  of SGBM-128's) and have an OAK-D error no higher than the default's, the lowest synthetic
  bad-2, if at least BEST_GAIN_POINTS below the default's; else best is the default.  The
  motorcycle is reported, never used to choose it.

The third scoring's rule (2026-12-22, ninth session, written before it was scored): `best`
again, the default now running the two-grid surface step (and the grid's surface settings
with it), over fresh scenes 744..775 (`--best-only --first-scene 744`: the default and
BEST_GRID, never the fast settings, whose choice nothing has changed), by the rule above,
and with the board pairs' photometric error (bench/board_pairs.py, where made) no higher
than the default's too.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import asdict

import cv2
import numpy as np

from bench.accuracy import (PROXY_SETS, motorcycle, photometric_proxy, proxy_sets, scores,
                            sgbm_at_its_best)
from bench.sgbm import sgbm_filled, sgbm_matcher
from bench.speed import sample_pair, sample_pair_rgb
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.methods import ClassicalMethod, FusedMethod
from stereo_cli.methods.quality import DEFAULT_QUALITY, QUALITIES, QualitySetting
from stereo_cli.metrics import endpoint_metrics
from stereo_cli.network.session import StereoModel

FIRST_SCENE = 232  # bench.surfaces' second A/B took 200..231
SCENE_HW = (256, 512)
SCENE_DISPARITIES = 128
FAST_TARGET = 3.0  # x SGBM-128: issue 46's target for fast (reported)
BEST_CEILING = 3.0  # x the default's time (issue 46)
TIME_TIE = 0.05  # of the quickest's time
BEST_GAIN_POINTS = 0.2
FAST_GRID = [QualitySetting(resolution, iterations, edges, cell)
             for resolution in (0.5, 0.625, 0.75) for iterations in (1, 2)
             for edges in (0, 1) for cell in (None, 16)]
BEST_GRID = [QualitySetting(1.0, iterations, edges, cell)
             for iterations in (2, 3) for edges in (1, 2) for cell in (12, 16, 24)]


def grid(best_only: bool = False) -> list[QualitySetting]:
    """The default first, then FAST_GRID (unless best_only) and BEST_GRID without repeats."""
    default = QUALITIES[DEFAULT_QUALITY]
    settings = [default]
    for setting in ([] if best_only else FAST_GRID) + BEST_GRID:
        if setting not in settings:
            settings.append(setting)
    return settings


def fast_qualifies(row: dict, sgbm_best: dict, reference: dict) -> bool:
    """Whether a row clears fast's bars (the rule's accuracy gates, time aside): ahead of
    SGBM at its best on the motorcycle on EPE and bad-2, and an OAK-D error (None: no
    pairs) below the reference SGBM's."""
    proxy_ok = row["oakd"] is None or row["oakd"] < reference["oakd"]
    return (row["moto_epe"] < sgbm_best["epe"] and row["moto_bad2"] < sgbm_best["bad2"]
            and proxy_ok)


def fast_choice(rows: list[dict], sgbm_best: dict, reference: dict) -> dict:
    """The rule's fast (module docstring) over rows with 'bad2', 'oakd' (the proxy's error,
    or None), 'moto_epe', 'moto_bad2', 'times_sgbm'; rows[0] is the default; `sgbm_best`
    ('epe', 'bad2': SGBM at its best on the motorcycle) and `reference` ('oakd') are the
    bars."""
    qualified = [row for row in rows if fast_qualifies(row, sgbm_best, reference)]
    if not qualified:
        return rows[0]
    quickest = min(row["times_sgbm"] for row in qualified)
    near = [row for row in qualified if row["times_sgbm"] <= quickest * (1 + TIME_TIE)]
    return min(near, key=lambda row: row["bad2"])


def best_choice(rows: list[dict]) -> dict:
    """The rule's best (module docstring); rows[0] is the default."""
    default = rows[0]

    def qualifies(row):
        # each real set's proxy no worse (the board pairs' since the third scoring)
        proxy_ok = all(default.get(name) is None or row[name] <= default[name]
                       for name in PROXY_SETS)
        return row["times_sgbm"] <= BEST_CEILING * default["times_sgbm"] and proxy_ok
    qualified = [row for row in rows[1:] if qualifies(row)]
    if not qualified:
        return default
    lowest = min(qualified, key=lambda row: row["bad2"])
    return lowest if lowest["bad2"] <= default["bad2"] - BEST_GAIN_POINTS else default


class Graphs:
    """The shipped network graphs, one per (iterations, resolution), loaded once."""

    def __init__(self, threads: int):
        self.threads, self.loaded = threads, {}

    def __call__(self, iterations: int, resolution: float) -> StereoModel:
        key = (iterations, resolution)
        if key not in self.loaded:
            self.loaded[key] = StereoModel(None, iterations, self.threads,
                                           runtime="onnxruntime", resolution=resolution)
        return self.loaded[key]


def setting_method(graphs: Graphs, setting: QualitySetting) -> FusedMethod:
    return FusedMethod(graphs(setting.iterations, setting.network_resolution),
                       setting.edge_passes, surface_cell_px=setting.surface_cell_px)


def interleaved_seconds(run, sgbm_run, repeats: int) -> tuple[float, float]:
    """(the median time of run(), the median time of sgbm_run()), s: interleaved_rounds of
    the two."""
    times = interleaved_rounds({"run": run, "sgbm": sgbm_run}, repeats)
    return statistics.median(times["run"]), statistics.median(times["sgbm"])


def scored_row(name: str, run, synthetic, real_sets: dict, timed_s: float, sgbm_s: float
               ) -> dict:
    """A row of the table: `run` (left, right) -> disparity scored as the docstring says
    (real_sets: bench.accuracy.proxy_sets())."""
    def predict(left, right):
        return run(left.astype(np.float32), right.astype(np.float32))
    moto_left, moto_right, moto_truth = motorcycle()
    moto = scores(predict(moto_left, moto_right), moto_truth)
    estimates = np.concatenate([predict(left, right).ravel() for left, right, _ in synthetic])
    truths = np.concatenate([truth.ravel() for _, _, truth in synthetic])
    metrics = endpoint_metrics(estimates, truths, (2,))
    return {"setting": name, "epe": metrics["epe"], "bad2": metrics["bad2"],
            **{set_name: photometric_proxy(pairs, predict)["error"] if pairs else None
               for set_name, pairs in real_sets.items()},
            "moto_epe": moto["epe"], "moto_bad2": moto["bad2"], "seconds": timed_s,
            "sgbm_s": sgbm_s, "times_sgbm": timed_s / sgbm_s}


def row_line(row: dict) -> str:
    oakd, boards = (f"{row[k]:.3f}" if row.get(k) is not None else "-" for k in PROXY_SETS)
    return (f"| {row['setting']} | {row['epe']:.3f} | {row['bad2']:.2f} | {oakd} | {boards} | "
            f"{row['moto_epe']:.3f} | {row['moto_bad2']:.2f} | {row['seconds']:.3f} s | "
            f"{row['times_sgbm']:.2f}x |")


def interleaved_rounds(runs: dict, rounds: int) -> dict[str, list[float]]:
    """{name: its times, s} of one run of each of `runs` ({name: run()}) per round, after a
    warm-up of each: a slow spell of the machine weighs on every one alike."""
    times = {name: [] for name in runs}
    for run in runs.values():
        run()
    for _ in range(rounds):
        for name, run in runs.items():
            started = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - started)
    return times


def desk_sgbm_128():
    """run() of OpenCV SGBM-128 on the desk pair at 375x1242: what every time is a multiple
    of."""
    desk_bgr = sample_pair(375, 1242)
    matcher = sgbm_matcher(128)
    return lambda: matcher.compute(*desk_bgr)


SGBM_128 = "OpenCV SGBM 3-way, 128 disparities"
NETWORK_ALONE = "the network alone (iresnet, i2)"


def print_preset_timing(rounds: int, threads: int) -> None:
    """--timing: SGBM-128, the network alone (i2: docs/methods.md's budget for the default is
    1.5x its time) and each distinct shipped preset, one run of each per round."""
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    graphs = Graphs(threads)
    network = graphs(2, 1.0)
    runs = {SGBM_128: desk_sgbm_128(),
            NETWORK_ALONE: lambda: network.predict(desk_left, desk_right)}
    timed_settings = set()
    for name, setting in QUALITIES.items():
        if setting in timed_settings:  # best is the default for now: timed once
            continue
        timed_settings.add(setting)
        method = setting_method(graphs, setting)
        runs[f"--quality {name}"] = lambda method=method: method.predict(desk_left, desk_right)
    print_rounds(interleaved_rounds(runs, rounds), rounds)


def print_rounds(times: dict[str, list[float]], rounds: int) -> None:
    """The table of interleaved_rounds' times, SGBM-128's first."""
    sgbm_median, sgbm_min = (f(times[SGBM_128]) for f in (statistics.median, min))
    print(f"| at 375x1242, {rounds} interleaved rounds | median | x SGBM-128 | fastest | "
          "x SGBM-128 |\n|---|---|---|---|---|")
    for name, measured in times.items():
        median, fastest = statistics.median(measured), min(measured)
        print(f"| {name} | {median:.3f} s | {median / sgbm_median:.2f}x | {fastest:.3f} s | "
              f"{fastest / sgbm_min:.2f}x |")


def retime_candidates(recorded: dict) -> list[dict]:
    """The rows of a recorded scoring (--json's) that --retime times again: the default
    (rows[0]) and every setting that clears fast's bars."""
    rows = recorded["rows"]
    return [rows[0]] + [row for row in rows[1:] if fast_qualifies(
        row, recorded["sgbm_at_its_best"], recorded["reference"])]


def retimed_fast(recorded: dict, rounds: int, threads: int) -> dict:
    """--retime: the settings of a recorded scoring (--json's file) that clear fast's bars,
    timed again beside SGBM-128 in `rounds` interleaved rounds, and fast chosen by the rule
    over them with those times (the default, rows[0], timed too)."""
    candidates = retime_candidates(recorded)
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    graphs = Graphs(threads)
    runs = {SGBM_128: desk_sgbm_128()}
    for row in candidates:
        method = setting_method(graphs, QualitySetting(**row["quality"]))
        runs[row["setting"]] = lambda method=method: method.predict(desk_left, desk_right)
    times = interleaved_rounds(runs, rounds)
    print_rounds(times, rounds)
    sgbm_s = statistics.median(times[SGBM_128])
    retimed = [row | {"seconds": statistics.median(times[row["setting"]]),
                      "times_sgbm": statistics.median(times[row["setting"]]) / sgbm_s}
               for row in candidates]
    return fast_choice(retimed, recorded["sgbm_at_its_best"], recorded["reference"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--first-scene", type=int, default=FIRST_SCENE)
    parser.add_argument("--best-only", action="store_true",
                        help="score the default and BEST_GRID only, and choose best")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", metavar="OUT", help="also write the rows as JSON")
    parser.add_argument("--timing", type=int, metavar="ROUNDS",
                        help="time only SGBM-128, the network alone and the shipped "
                             "presets, interleaved")
    parser.add_argument("--retime", metavar="JSON",
                        help="a scoring's --json file: time the settings that clear fast's "
                             "bars again, in --timing rounds (default 30), and choose fast")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    if args.retime:
        with open(args.retime) as recorded:
            fast = retimed_fast(json.load(recorded), args.timing or 30, args.threads)
        print(f"\nthe rule's fast: {fast['setting']} ({fast['times_sgbm']:.2f}x SGBM-128; "
              f"the target: at most {FAST_TARGET:g}x)")
        return
    if args.timing:
        print_preset_timing(args.timing, args.threads)
        return
    config = SceneConfig(height=SCENE_HW[0], width=SCENE_HW[1],
                         max_disparity_px=SCENE_DISPARITIES, photometric=False)
    synthetic = [(s.left, s.right, s.disparity_px) for s in
                 (validation_scene(i, config)
                  for i in range(args.first_scene, args.first_scene + args.scenes))]
    real_sets = proxy_sets()
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    sgbm_128 = desk_sgbm_128()

    def timed(run):
        return interleaved_seconds(lambda: run(desk_left, desk_right), sgbm_128, args.repeats)
    sgbm_best = sgbm_at_its_best(*motorcycle())["motorcycle"]
    print(f"SGBM at its best on the motorcycle (fast's bar): EPE {sgbm_best['epe']:.3f}, "
          f"bad-2 {sgbm_best['bad2']:.2f} %\n")
    print("| setting | synthetic EPE | bad-2 | OAK-D error | board error | motorcycle EPE | "
          "bad-2 | time at 375x1242 | x SGBM-128 beside it |")
    print("|---|---|---|---|---|---|---|---|---|")
    classical = ClassicalMethod()
    sgbm = scored_row("sgbm", classical.predict, synthetic, real_sets,
                      *timed(classical.predict))
    print(row_line(sgbm), flush=True)
    reference = scored_row("reference SGBM, 80 disparities (fast's OAK-D bar)", sgbm_filled,
                           synthetic, real_sets, *timed(sgbm_filled))
    print(row_line(reference), flush=True)
    graphs, rows = Graphs(args.threads), []
    for setting in grid(args.best_only):
        method = setting_method(graphs, setting)
        rows.append(scored_row(setting.describe(), method.predict, synthetic, real_sets,
                               *timed(method.predict)) | {"quality": asdict(setting)})
        print(row_line(rows[-1]), flush=True)
    sgbm_s = statistics.median(row["sgbm_s"] for row in rows)
    print(f"\nOpenCV SGBM 3-way, 128 disparities, at 375x1242: {sgbm_s:.3f} s (the median "
          "beside the settings)")
    if not args.best_only:
        fast = fast_choice(rows, sgbm_best, reference)
        print(f"the rule's fast: {fast['setting']} ({fast['times_sgbm']:.2f}x SGBM-128; the "
              f"target: at most {FAST_TARGET:g}x)")
    print(f"the rule's best: {best_choice(rows)['setting']}")
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"sgbm_at_its_best": sgbm_best, "sgbm": sgbm, "reference": reference,
                       "rows": rows,
                       "sgbm_128_s": sgbm_s}, out, indent=1)


if __name__ == "__main__":
    main()
