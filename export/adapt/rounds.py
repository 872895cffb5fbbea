"""The training rounds: random crops of the pairs and replayed synthetic scenes, the loss
(SGBM's labels, photometric, anchor), the second round's anchor, and the steps until the
budget, a step count or a signal ends the run."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from export.adapt.labels import own_consistent_anchor
from export.adapt.network import estimate, is_refiner, padded_forward, refiner_inputs
from export.adapt.outputs import save
from export.adapt.recipe import AdaptPair, AdaptRecipe, scheduled_lr
from stereo_cli.methods.fusion import behind_background


def random_crop(rng: np.random.Generator, pair: AdaptPair, crop: tuple[int, int]) -> dict:
    """One random crop of the pair's views, labels, anchor and refiner inputs, as (1, C, h, w)
    tensors; the crop shrunk to multiples of 64 that fit the pair."""
    import torch

    height, width = pair.left.shape[:2]
    crop_h = min(crop[0], height // 64 * 64)
    crop_w = min(crop[1], width // 64 * 64)
    top = int(rng.integers(0, height - crop_h + 1))
    left_edge = int(rng.integers(0, width - crop_w + 1))
    window = (slice(top, top + crop_h), slice(left_edge, left_edge + crop_w))

    def tensor(array):
        array = array[window]
        array = array[:, :, None] if array.ndim == 2 else array
        return torch.from_numpy(np.ascontiguousarray(array)).permute(2, 0, 1)[None].float()
    crops = {"left": tensor(pair.left), "right": tensor(pair.right),
             "labels": tensor(pair.labels), "anchor": tensor(pair.anchor)}
    crops["extra"] = {k: tensor(v) for k, v in pair.extra.items()}
    return crops


class Replay:
    """Scenes of our synthetic world (as the shipped models trained on) with their ground
    truth, as crops of the adaptation's form: a share of the steps keeps what the model knew."""

    def __init__(self, model, start_recipe: dict, crop: tuple[int, int], seed: int):
        from export.data.augment import AugmentConfig
        from export.data.sources import MixedStereo, parse_source

        differences = start_recipe.get("view_differences", True)
        self.scenes = MixedStereo([parse_source("synthetic")], crop, seed + 1,
                                  augment=AugmentConfig() if differences else None,
                                  max_disparity_px=start_recipe.get("max_disparity_px", 192.0),
                                  photometric=differences)
        self.model = model

    def crops(self, index: int) -> dict:
        import torch

        item = self.scenes[index]
        extra = {}
        if is_refiner(self.model):
            inputs = refiner_inputs(self.model, item["left"].permute(1, 2, 0).numpy(),
                                    item["right"].permute(1, 2, 0).numpy())
            extra = {k: torch.from_numpy(v)[None, None] for k, v in inputs.items()}
        truth = item["disparity"][None]
        return {"left": item["left"][None], "right": item["right"][None], "labels": truth,
                "anchor": torch.full_like(truth, torch.nan), "extra": extra}


def adaptation_loss(model, crops: dict, recipe: AdaptRecipe):
    """(loss, {'labels', 'photometric', 'anchor'}) of one crop: L1 to SGBM's labels at every
    output (export.losses' scale weights, full-scale focus), photometric + smoothness, and
    L1 to the anchor where SGBM has no label."""
    import torch

    from export.losses import iresnet_loss, masked_l1, refiner_loss, self_supervised_loss

    outputs = padded_forward(model, crops["left"], crops["right"], crops["extra"],
                             recipe.iterations)
    labels = crops["labels"]
    if is_refiner(model):
        label_loss, _ = refiner_loss(outputs, labels, reach_px=16.0)
    else:  # curriculum done: the full scale weighs most, as at the end of training
        label_loss, _ = iresnet_loss(outputs, labels, step=1, curriculum_steps=1)
    everyone = torch.ones(labels.shape[0], dtype=torch.bool)
    photometric = self_supervised_loss(outputs, crops["left"], crops["right"], everyone)
    unlabelled_anchor = torch.where(torch.isfinite(labels), torch.nan, crops["anchor"])
    anchor = masked_l1(outputs["refined"][-1][0], unlabelled_anchor)
    loss = recipe.label_weight * label_loss + recipe.photometric_weight * photometric + \
        recipe.anchor_weight * anchor
    return loss, {"labels": float(label_loss.detach()), "photometric": float(photometric.detach()),
                  "anchor": float(anchor.detach())}


def begin_second_round(model, pairs: list[AdaptPair], recipe: AdaptRecipe) -> None:
    """Each pair's anchor becomes the model's own left-right-consistent estimate where it has
    one (own_consistent_anchor; with --anchor behind, never nearer than SGBM's
    background fill: methods.fusion.behind_background)."""
    for pair in pairs:
        pair.anchor = own_consistent_anchor(
            pair.anchor, estimate(model, pair, recipe.iterations),
            estimate(model, pair, recipe.iterations, mirrored=True))
        if recipe.anchor == "behind":
            pair.anchor = behind_background(pair.anchor, pair.labels)


@dataclass
class AdaptRun:
    """What one run of the command works with (start_run gathers it)."""
    args: argparse.Namespace
    out_dir: Path
    checkpoint_path: Path
    pairs: list  # every pair: those adapted on, then those held out
    trained: list
    held_out: list
    resumed: dict | None  # the checkpoint a --resume goes on from
    start_path: Path
    model: object
    start_checkpoint: dict
    recipe: AdaptRecipe

    @property
    def refiner(self) -> bool:
        return is_refiner(self.model)


def training_state(run: AdaptRun, before: dict):
    """(the optimizer, the run's state: counts, seconds, losses, scores before), a
    --resume's carried on."""
    import torch

    recipe = run.recipe
    optimizer = torch.optim.Adam(run.model.parameters(), lr=recipe.lr)
    state = {"from": str(run.start_path), "pairs": len(run.trained),
             "held_out": len(run.held_out), "steps": 0, "seconds": 0.0,
             "losses": {"labels": recipe.label_weight,
                        "label_confidence": recipe.label_confidence,
                        "photometric": recipe.photometric_weight,
                        "anchor": recipe.anchor_weight, "anchor_target": recipe.anchor,
                        "second_round": recipe.second_round, "replay": recipe.replay}}
    if run.resumed:
        run.model.load_state_dict(run.resumed["model"])
        optimizer.load_state_dict(run.resumed["optimizer"])
        state.update({k: run.resumed["adaptation"][k] for k in ("steps", "seconds")})
    state["before"] = before
    return optimizer, state


def train(run: AdaptRun, optimizer, state: dict, started: float) -> tuple[bool, dict]:
    """Steps until the minutes (counted from `started`), --steps or a signal end the run,
    saving every --save-minutes; returns (whether a signal stopped it, the last losses)."""
    from export.train import stop_on_signals

    args, recipe = run.args, run.recipe
    rng = np.random.default_rng(recipe.seed + state["steps"])
    replay = Replay(run.model, run.start_checkpoint["recipe"], recipe.crop, recipe.seed) \
        if recipe.replay else None
    budget_s = args.minutes * 60 - (time.time() - started)
    print(f"adapting on {len(run.trained)} pairs ({len(run.held_out)} held out) for "
          f"{max(budget_s, 0) / 60:.1f} min; Ctrl-C saves and writes the graphs",
          file=sys.stderr, flush=True)
    progress = None if args.no_progress else progress_bar(budget_s)
    loop_started = last_save = time.time()
    seconds_at_start = state["seconds"]
    parts: dict = {}
    run.model.train()
    interrupted = False
    with stop_on_signals() as stop_requested:
        while True:
            elapsed = time.time() - loop_started
            if stop_requested or elapsed >= budget_s or \
                    (args.steps is not None and state["steps"] >= args.steps):
                interrupted = bool(stop_requested)
                break
            if replay is not None and rng.random() < recipe.replay:
                crops = replay.crops(state["steps"])
            else:
                crops = random_crop(rng, run.trained[int(rng.integers(len(run.trained)))],
                                    recipe.crop)
            # the share of the run spent: of its seconds (a resumed run's earlier ones too) or
            # of --steps, whichever ends it first
            done = max((seconds_at_start + elapsed) / max(seconds_at_start + budget_s, 1e-9),
                       state["steps"] / args.steps if args.steps else 0.0)
            loss, parts = training_step(run, optimizer, state, crops, done)
            state["seconds"] = seconds_at_start + time.time() - loop_started
            if progress is not None:
                progress.n = min(int(time.time() - loop_started), progress.total)
                progress.set_postfix(step=state["steps"], loss=f"{float(loss):.3f}")
            if time.time() - last_save >= args.save_minutes * 60:
                save(run.checkpoint_path, run.model, optimizer, recipe, run.start_checkpoint,
                     state)
                last_save = time.time()
    if progress is not None:
        progress.close()
    return interrupted, parts


def training_step(run: AdaptRun, optimizer, state: dict, crops: dict, done: float):
    """One step at `done` (the share of the run spent): the scheduled learning rate, the
    second round when it is due, the loss and its update; returns (loss, its parts)."""
    import torch

    recipe = run.recipe
    for group in optimizer.param_groups:
        group["lr"] = scheduled_lr(recipe.lr, recipe.lr_schedule, done)
    if recipe.second_round and done >= recipe.second_round and \
            not state.get("second_round_done"):
        begin_second_round(run.model, run.trained, recipe)
        state["second_round_done"] = True
    loss, parts = adaptation_loss(run.model, crops, recipe)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if torch.isfinite(torch.nn.utils.clip_grad_norm_(run.model.parameters(), 100.0)):
        optimizer.step()
    state["steps"] += 1
    return loss, parts


def progress_bar(budget_s: float):
    from tqdm import tqdm
    return tqdm(total=max(int(budget_s), 1), unit="s", dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} s, {remaining} left{postfix}")
