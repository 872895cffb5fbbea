"""`python -m export.adapt`: the command's options, then the run as its steps (start, labels,
scores before, training rounds, finish: checkpoint, graphs, report.json)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

from export.adapt.labels import input_pairs, read_pairs, sgbm_labels
from export.adapt.network import estimate, is_refiner, load_start, with_refiner_inputs
from export.adapt.outputs import save, write_graphs
from export.adapt.recipe import (ANCHORS, CHECKPOINT_NAME, DEFAULT_FROM, LR_SCHEDULES,
                                 REPORT_NAME, AdaptError, AdaptRecipe)
from export.adapt.report import fused_proxies, proxies, report_table, starting_fused_proxies
from export.adapt.rounds import AdaptRun, train, training_state
from stereo_cli.errors import InputError, one_line
from stereo_cli.io.atomic import write_bytes
from stereo_cli.methods.fusion import behind_background

DESCRIPTION = ("Adapt a model to your camera: fine-tune it on your own rectified pairs, "
               "without ground truth.")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m export.adapt", description=DESCRIPTION)
    parser.add_argument("input", metavar="INPUT",
                        help="a folder of rectified pairs (any layout `stereo-disp batch` "
                             "reads) or a text file of 'LEFT RIGHT' lines")
    parser.add_argument("-o", "--out-dir", required=True, help="where the results go")
    parser.add_argument("--from", dest="start", default=None,
                        help=f"checkpoint to adapt (default: the shipped {DEFAULT_FROM.name}); "
                             "a refiner's too (models/fused-refiner-eighth.pt)")
    parser.add_argument("--minutes", type=float, default=10.0, help="time budget (default 10)")
    parser.add_argument("--steps", type=int, default=None, help="stop after this many steps")
    parser.add_argument("--holdout", type=int, default=0,
                        help="the last K pairs (by name) are not trained on, only scored")
    parser.add_argument("--resume", action="store_true",
                        help=f"go on from OUT_DIR/{CHECKPOINT_NAME}")
    defaults = AdaptRecipe()
    for name in ("lr", "label_weight", "label_confidence", "photometric_weight",
                 "anchor_weight", "replay"):
        parser.add_argument("--" + name.replace("_", "-"), type=float,
                            default=getattr(defaults, name))
    parser.add_argument("--lr-schedule", choices=LR_SCHEDULES, default=defaults.lr_schedule,
                        help="the learning rate over the run's budget (minutes, or --steps)")
    parser.add_argument("--anchor", choices=ANCHORS, default=defaults.anchor,
                        help="where SGBM has no label: the starting model's estimate, or that "
                             "but never nearer than SGBM's background fill (behind)")
    parser.add_argument("--second-round", type=float, default=defaults.second_round,
                        metavar="SHARE",
                        help="at this share of the run, anchor to the model's own "
                             "left-right-consistent estimates where SGBM has no label "
                             "(default 0.5; 0: never)")
    parser.add_argument("--crop", type=int, nargs=2, metavar=("H", "W"), default=defaults.crop)
    parser.add_argument("--iterations", type=int, choices=(1, 2, 3), default=None,
                        help="DRS passes (default: 2, and 1 for a refiner)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--save-minutes", type=float, default=2.0)
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args(argv)


def check_torch() -> None:
    """AdaptError naming the extra to install when torch is absent."""
    try:
        import torch  # noqa: F401
    except ImportError:
        raise AdaptError("python -m export.adapt trains with torch: pip install torch==2.13.0 "
                         "&& pip install 'stereo-disp[train]'") from None


def recipe_from(args: argparse.Namespace, refiner: bool) -> AdaptRecipe:
    if any(side % 64 or side <= 0 for side in args.crop):
        raise AdaptError("--crop H W must be positive multiples of 64")
    if not 0 <= args.replay < 1:
        raise AdaptError("--replay is a share of the steps, in [0, 1)")
    if not 0 <= args.second_round < 1:
        raise AdaptError("--second-round is a share of the run, in [0, 1)")
    if not 0 <= args.label_confidence <= 1:
        raise AdaptError("--label-confidence is a confidence, in [0, 1]")
    return AdaptRecipe(lr=args.lr, lr_schedule=args.lr_schedule, anchor=args.anchor,
                       crop=tuple(args.crop), iterations=args.iterations or
                       (1 if refiner else 2), label_weight=args.label_weight,
                       label_confidence=args.label_confidence,
                       photometric_weight=args.photometric_weight,
                       anchor_weight=args.anchor_weight, second_round=args.second_round,
                       replay=args.replay, seed=args.seed)


def adapt(argv=None) -> dict:
    """The command's work; returns the report.  Raises AdaptError for bad input."""
    args = parse_args(argv)
    check_torch()
    import torch

    started = time.time()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    run = start_run(args)
    prepare_pairs(run)
    before = scores_before(run)
    optimizer, state = training_state(run, before)
    interrupted, parts = train(run, optimizer, state, started)
    state["last_losses"] = parts
    return finish(run, optimizer, state, before, interrupted)


def start_run(args: argparse.Namespace) -> AdaptRun:
    """The run's folder, pairs (split into adapted and held out), starting model and recipe
    (a --resume's own); AdaptError for a folder, --resume or --holdout that cannot be."""
    import torch

    out_dir = Path(args.out_dir)
    checkpoint_path = out_dir / CHECKPOINT_NAME
    if checkpoint_path.exists() and not args.resume:
        raise AdaptError(f"{out_dir} holds an adaptation already: --resume to go on, or "
                         "another folder")
    if args.resume and not checkpoint_path.exists():
        raise AdaptError(f"--resume: no {checkpoint_path}")
    pairs = read_pairs(input_pairs(args.input))
    if args.holdout < 0 or args.holdout >= len(pairs):
        raise AdaptError(f"--holdout {args.holdout} of {len(pairs)} pairs leaves none to adapt "
                         "on")
    resumed = torch.load(checkpoint_path, map_location="cpu", weights_only=False) \
        if args.resume else None
    start_path = Path(resumed["adaptation"]["from"]) if resumed else \
        Path(args.start) if args.start else DEFAULT_FROM
    starting_model, start_checkpoint = load_start(start_path)
    recipe = AdaptRecipe(**{**resumed["adaptation"]["recipe"],
                            "crop": tuple(resumed["adaptation"]["recipe"]["crop"])}) \
        if resumed else recipe_from(args, is_refiner(starting_model))
    out_dir.mkdir(parents=True, exist_ok=True)
    return AdaptRun(args, out_dir, checkpoint_path, pairs, pairs[:len(pairs) - args.holdout],
                    pairs[len(pairs) - args.holdout:], resumed, start_path, starting_model,
                    start_checkpoint, recipe)


def prepare_pairs(run: AdaptRun) -> None:
    """Each pair's SGBM labels, refiner inputs (for a refiner) and anchor (the starting
    model's estimate, behind the background with --anchor behind)."""
    recipe = run.recipe
    for pair in run.pairs:
        pair.labels = sgbm_labels(pair.left, pair.right, recipe.label_confidence)
        if run.refiner:
            with_refiner_inputs(run.model, pair)
        pair.anchor = estimate(run.model, pair, recipe.iterations)
        if recipe.anchor == "behind":
            pair.anchor = behind_background(pair.anchor, pair.labels)


def scores_before(run: AdaptRun) -> dict:
    """The proxies of the starting model on the held-out and adapted pairs (and, for the
    network, of sgbm-fused with it); a resumed run's are its checkpoint's."""
    if run.resumed:
        return run.resumed["adaptation"]["before"]
    iterations = run.recipe.iterations
    before = {"held_out": proxies(run.model, run.held_out, iterations),
              "adapted_on": proxies(run.model, run.trained, iterations)}
    if not run.refiner:  # the default method with the network, as it comes
        before["sgbm_fused"] = starting_fused_proxies(run.model, run.start_checkpoint,
                                                      iterations, run.held_out, run.trained)
    return before


def finish(run: AdaptRun, optimizer, state: dict, before: dict, interrupted: bool) -> dict:
    """The scores after, the saved checkpoint, the graphs and report.json; returns the
    report."""
    recipe = run.recipe
    after = {"held_out": proxies(run.model, run.held_out, recipe.iterations),
             "adapted_on": proxies(run.model, run.trained, recipe.iterations)}
    state["after"] = after
    saved = save(run.checkpoint_path, run.model, optimizer, recipe, run.start_checkpoint, state)
    minutes = round(state["seconds"] / 60, 2)
    adaptation = {"from": run.start_path.name, "pairs": len(run.trained),
                  "steps": state["steps"], "minutes": minutes, "losses": state["losses"],
                  "recipe": asdict(recipe)}
    graphs = write_graphs(run.model, run.out_dir, saved, adaptation)
    report = {"input": str(run.args.input), "from": str(run.start_path),
              "pairs": len(run.trained), "held_out_pairs": [p.key for p in run.held_out],
              "adapted_on_pairs": [p.key for p in run.trained], "steps": state["steps"],
              "minutes": minutes, "recipe": asdict(recipe), "interrupted": interrupted,
              "method": "sgbm-refined" if run.refiner else "iresnet",
              "graphs": [str(g) for g in graphs],
              "held_out": {"before": before["held_out"], "after": after["held_out"]},
              "adapted_on": {"before": before["adapted_on"], "after": after["adapted_on"]}}
    if "sgbm_fused" in before:  # the default method with the adapted graph the command names
        graph = graphs[recipe.iterations - 1]
        report["sgbm_fused"] = {part: {"before": before["sgbm_fused"][part],
                                       "after": fused_proxies(graph, pairs_of)}
                                for part, pairs_of in (("held_out", run.held_out),
                                                       ("adapted_on", run.trained))}
    write_bytes(run.out_dir / REPORT_NAME, (json.dumps(report, indent=2) + "\n").encode())
    return report


def main(argv=None) -> None:
    try:
        report = adapt(argv)
    except (AdaptError, InputError, OSError) as error:
        print(f"Error: {one_line(error)}", file=sys.stderr)
        raise SystemExit(1) from None
    except KeyboardInterrupt:  # before the loop (labels, first scores) or after (export)
        print("interrupted outside the training steps; what was saved before is whole",
              file=sys.stderr)
        raise SystemExit(130) from None
    print(report_table(report))
    # the graph the method runs by default: a refiner's i1, the network's i2
    use = f"--method sgbm-refined --model {report['graphs'][0]}" \
        if report["method"] == "sgbm-refined" else \
        f"--model {report['graphs'][1]} (--method iresnet, or sgbm-fused with it)"
    print(f"{report['steps']} steps in {report['minutes']:.1f} min on {report['pairs']} pairs"
          f"{' (interrupted: saved)' if report['interrupted'] else ''}; run it with {use}")
    if report["interrupted"]:
        raise SystemExit(130)
