"""Train iResNet: `python -m export.train --preset eighth --data synthetic --minutes 90`.

L1 losses at the paper's scales (docs/architecture.md), Adam (0.9, 0.999), multi-step learning rate, mixed datasets
with weights, periodic checkpoints, --resume, a time budget, validation on a fixed synthetic
set, and a CSV log.  Runs on CUDA when present, and under torchrun with
DistributedDataParallel (gloo on CPU, nccl on CUDA).
"""
from __future__ import annotations

import argparse
import csv
import os
import signal
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, Sampler

from export.data.augment import AugmentConfig
from export.data.classical import WithClassicalEstimate
from export.data.sources import MixedStereo, SyntheticValidation, parse_source
from export.losses import iresnet_loss, refiner_loss, self_supervised_loss
from export.model import PRESETS, IResNet, SgbmRefiner, build_model, start_unchanged
from export.recipe import Recipe, parse_args, resolve_recipe
from stereo_cli.metrics import endpoint_metrics

class StreamSampler(Sampler):
    """Indices start, start+1, ... split across ranks: resuming continues the same stream."""

    def __init__(self, start: int, rank: int, world: int):
        self.start, self.rank, self.world = start, rank, world

    def __iter__(self):
        index = self.start + self.rank
        while True:
            yield index
            index += self.world


def leave_signals_to_the_trainer(_worker_id: int) -> None:
    """Data workers ignore SIGTERM / SIGINT (Ctrl-C reaches the whole process group): the
    training process catches them, saves, and shuts its workers down itself."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def learning_rate(recipe: Recipe, step: int) -> float:
    """Multi-step schedule: halve at each milestone passed."""
    return recipe.lr * 0.5 ** sum(step >= m for m in recipe.milestones)


def network_inputs(batch: dict, device: torch.device, refiner: bool) -> tuple:
    """The model's tensor inputs from a batch: (left, right), and for an SGBM refiner also
    (initial, kept); images channels_last."""
    images = tuple(batch[side].to(device, memory_format=torch.channels_last)
                   for side in ("left", "right"))
    if not refiner:
        return images
    return (*images, batch["initial"].to(device), batch["kept"].to(device))


def validate(model: torch.nn.Module, loader: DataLoader, device: torch.device,
             iterations: int) -> dict[str, float]:
    """EPE, >1 px and >3 px (%) of the final output over the fixed synthetic set."""
    model.eval()
    predictions, truths = [], []
    refiner = isinstance(model, SgbmRefiner)
    with torch.no_grad():
        for batch in loader:
            out = model.disparity(*network_inputs(batch, device, refiner), iterations)
            predictions.append(out.cpu().numpy())
            truths.append(batch["disparity"].numpy())
    model.train()
    return endpoint_metrics(np.concatenate(predictions), np.concatenate(truths))


def truncate_log(path: Path, last_step: int) -> None:
    """Keep the header and the rows up to `last_step` of a CSV log."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    kept = rows[:1] + [row for row in rows[1:] if row and int(row[0]) <= last_step]
    with open(path, "w", newline="") as handle:
        csv.writer(handle).writerows(kept)


def save_checkpoint(path: Path, model: IResNet, optimizer: torch.optim.Optimizer,
                    recipe: Recipe, state: dict) -> None:
    """Write the checkpoint atomically (a crash mid-save keeps the previous one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(path.suffix + ".tmp")
    torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                "recipe": asdict(recipe), **state}, temporary)
    os.replace(temporary, path)


def process_group() -> tuple[torch.device, int, int]:
    """(device, rank, world size): CUDA when present; joins torchrun's process group."""
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return device, 0, 1
    dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
        torch.cuda.set_device(device)
    return device, dist.get_rank(), dist.get_world_size()


def load_matching(model: torch.nn.Module, state_dict: dict[str, torch.Tensor]) -> list[str]:
    """Copy every tensor of `state_dict` whose name and shape match the model's (a wider
    DRS-net starts from a narrower model's stem and DES-net); returns the names of the
    model's tensors that kept their initialisation."""
    own = model.state_dict()
    taken = {name: tensor for name, tensor in state_dict.items()
             if name in own and own[name].shape == tensor.shape}
    model.load_state_dict(taken, strict=False)
    return [name for name in own if name not in taken]


def widen_first_layer(layer: torch.nn.Conv2d, trained: torch.Tensor | None) -> bool:
    """Copy a trained first-layer weight that has one input channel fewer into `layer` (the
    refiner's r_conv0, which also reads SGBM's mask), the extra channel's weights zero: the
    layer then computes what it did before the mask was added.  False when it does not fit."""
    if trained is None or trained.shape[1] + 1 != layer.weight.shape[1] or \
            trained.shape[0] != layer.weight.shape[0] or \
            trained.shape[2:] != layer.weight.shape[2:]:
        return False
    with torch.no_grad():
        layer.weight.zero_()
        layer.weight[:, :trained.shape[1]] = trained
    return True


def make_optimizer(model: IResNet, recipe: Recipe) -> torch.optim.Optimizer:
    """Adam; weight decay (when asked) on DES-net's encoder weights only."""
    encoder = [p for n, p in model.named_parameters()
               if n.startswith("des_net.conv") and n.endswith("weight")]
    encoder_ids = {id(p) for p in encoder}
    others = [p for p in model.parameters() if id(p) not in encoder_ids]
    return torch.optim.Adam(
        [{"params": encoder, "weight_decay": recipe.weight_decay},
         {"params": others, "weight_decay": 0.0}],
        lr=recipe.lr, betas=(0.9, 0.999), eps=recipe.adam_eps)


LOG_COLUMNS = ["step", "wall_seconds", "lr", "loss", "initial_l1", "refined_l1", "val_epe",
               "val_bad1", "val_bad3"]


def open_log(path: Path, resumed_step: int | None):
    """(file, csv writer), line-buffered so the log can be read while the run goes on.  A
    resumed run appends after truncating rows past its checkpoint; a fresh one starts anew."""
    path.parent.mkdir(parents=True, exist_ok=True)
    append = resumed_step is not None and path.exists()
    if append:
        truncate_log(path, resumed_step)  # rows past the checkpoint are redone
    log_file = open(path, "a" if append else "w", newline="", buffering=1)
    log = csv.writer(log_file)
    if not append:
        log.writerow(LOG_COLUMNS)
    return log_file, log


def at_least_float32(tensor: torch.Tensor) -> torch.Tensor:
    """bfloat16 (autocast's) up to float32 for the loss; float32 and float64 as they are."""
    return tensor.float() if tensor.dtype in (torch.bfloat16, torch.float16) else tensor


def training_loss(net: torch.nn.Module, batch: dict, device: torch.device, recipe: Recipe,
                  step: int) -> tuple[torch.Tensor, dict[str, float]]:
    """The recipe's loss on one batch: supervised L1 and, when weighted, the photometric
    loss of the samples without ground truth."""
    refiner = PRESETS[recipe.preset].is_refiner
    inputs = network_inputs(batch, device, refiner)
    left, right = inputs[:2]
    disparity = batch["disparity"].to(device)
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=recipe.bf16):
        outputs = net(*inputs, recipe.refine_iterations)
    outputs = {key: [[at_least_float32(d) for d in scales] if isinstance(scales, list)
                     else at_least_float32(scales) for scales in outputs[key]]
               for key in ("initial", "refined")}
    if refiner:
        loss, parts = refiner_loss(outputs, disparity, recipe.reach_px)
    else:
        loss, parts = iresnet_loss(outputs, disparity, step, recipe.curriculum_steps)
    if recipe.photometric_weight:
        unlabelled = ~torch.isfinite(disparity).flatten(1).any(dim=1)
        loss = loss + recipe.photometric_weight * self_supervised_loss(
            outputs, left, right, unlabelled)
    return loss, parts


@contextmanager
def stop_on_signals(active: bool = True) -> Iterator[list]:
    """Within the block, SIGTERM and SIGINT only append to the list it yields (the loop
    finishes its step, saves and leaves); the previous handlers come back after."""
    requested: list = []
    previous = {sig: signal.signal(sig, lambda number, _frame: requested.append(number))
                for sig in (signal.SIGTERM, signal.SIGINT)} if active else {}
    try:
        yield requested
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@dataclass
class Run:
    """A training run set up: what the loop needs, and the state saved with the weights."""

    args: argparse.Namespace
    recipe: Recipe
    device: torch.device
    rank: int
    world: int
    model: IResNet
    net: torch.nn.Module  # the model, or its DistributedDataParallel wrapper
    optimizer: torch.optim.Optimizer
    state: dict  # step, wall_seconds, validation, history
    loader: DataLoader
    val_loader: DataLoader
    checkpoint: Path


def set_up(args: argparse.Namespace) -> Run:
    """Process group, threads, recipe (fresh, --init or --resume), model, optimiser, data."""
    device, rank, world = process_group()
    if args.threads:
        torch.set_num_threads(args.threads)
    # Denormal floats flushed to zero: the CPU's slow path for tiny values otherwise slows
    # every step (docs/experiments.md, "Why the inference code looks as it does").
    torch.set_flush_denormal(True)
    resume = torch.load(args.resume, map_location="cpu", weights_only=False) \
        if args.resume else None
    recipe = resolve_recipe(args, resume)
    torch.manual_seed(recipe.seed)
    # channels_last: the same arithmetic, faster training steps on CPU (oneDNN's NHWC
    # convolutions; measured in docs/experiments.md).
    model = build_model(recipe.preset).to(device, memory_format=torch.channels_last)
    if args.init:
        initial_weights = torch.load(args.init, map_location="cpu", weights_only=False)["model"]
        fresh = load_matching(model, initial_weights)
        if isinstance(model, SgbmRefiner):
            first = "drs_net.r_conv0.0.weight"
            if widen_first_layer(model.drs_net.r_conv0[0], initial_weights.get(first)):
                fresh.remove(first)
            start_unchanged(model.drs_net)  # trained heads corrected DES-net, not SGBM
        if rank == 0:
            print(f"--init {args.init}: {len(fresh)} tensors left at their initialisation"
                  + (f" ({', '.join(fresh[:4])}{', ...' if len(fresh) > 4 else ''})"
                     if fresh else ""))
    optimizer = make_optimizer(model, recipe)
    state = {"step": 0, "wall_seconds": 0.0, "validation": None, "history": []}
    if resume:
        model.load_state_dict(resume["model"])
        if "optimizer" in resume:  # a shipped checkpoint (export/ship.py) has none:
            optimizer.load_state_dict(resume["optimizer"])  # Adam's moments start afresh
        state = {k: resume[k] for k in state}
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    dataset = MixedStereo([parse_source(s) for s in recipe.data], recipe.crop, recipe.seed,
                          augment=AugmentConfig() if recipe.view_differences else None,
                          max_disparity_px=recipe.max_disparity_px,
                          photometric=recipe.view_differences)
    validation = SyntheticValidation(args.val_count, recipe.crop, recipe.max_disparity_px,
                                     recipe.view_differences)
    if isinstance(model, SgbmRefiner):
        initialiser = model.preset.initialiser
        dataset = WithClassicalEstimate(dataset, initialiser)
        validation = WithClassicalEstimate(validation, initialiser, remember=True)
    loader = DataLoader(dataset, batch_size=recipe.batch,
                        sampler=StreamSampler(state["step"] * recipe.batch * world, rank, world),
                        num_workers=args.workers, persistent_workers=args.workers > 0,
                        worker_init_fn=leave_signals_to_the_trainer,
                        prefetch_factor=4 if args.workers > 0 else None)
    val_loader = DataLoader(validation, batch_size=4)
    return Run(args, recipe, device, rank, world, model, net, optimizer, state, loader,
               val_loader, Path(args.checkpoint))


def train_step(run: Run, batch: dict) -> tuple[float, torch.Tensor, dict[str, float]]:
    """One optimiser step at the schedule's learning rate: (lr, loss, loss parts)."""
    lr = learning_rate(run.recipe, run.state["step"])
    for group in run.optimizer.param_groups:
        group["lr"] = lr
    loss, parts = training_loss(run.net, batch, run.device, run.recipe, run.state["step"])
    run.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    gradient_norm = torch.nn.utils.clip_grad_norm_(run.model.parameters(), 100.0)
    if torch.isfinite(gradient_norm):  # a non-finite batch is skipped, not learned
        run.optimizer.step()
    run.state["step"] += 1
    return lr, loss, parts


def validate_if_due(run: Run) -> dict[str, float] | None:
    """The validation set's scores every --val-every steps and at the last step."""
    step = run.state["step"]
    if step % run.args.val_every and step != run.recipe.steps:
        return None
    validation = validate(run.model, run.val_loader, run.device, run.recipe.refine_iterations)
    run.state["validation"] = validation
    run.state["history"].append({"step": step, **validation})
    return validation


def log_row(run: Run, lr: float, loss: torch.Tensor, parts: dict,
            validation: dict | None) -> list:
    return [run.state["step"], round(run.state["wall_seconds"], 1), lr, float(loss.detach()),
            parts.get("initial"), parts.get("refined"),
            *(validation[k] if validation else "" for k in ("epe", "bad1", "bad3"))]


def progress_bar(run: Run):
    if run.rank != 0 or run.args.no_progress:
        return None
    from tqdm import tqdm
    return tqdm(total=run.recipe.steps, initial=run.state["step"], dynamic_ncols=True)


def show_progress(progress, run: Run, loss: torch.Tensor, parts: dict) -> None:
    if progress is None:
        return
    postfix = {"loss": f"{float(loss.detach()):.2f}", "epe": f"{parts.get('refined', 0):.2f}"}
    if run.state["validation"]:
        postfix["val_epe"] = f"{run.state['validation']['epe']:.2f}"
    progress.set_postfix(postfix)
    progress.update(1)


def train(argv: list[str] | None = None) -> dict:
    """Run training; returns the final state (step, wall time, last validation)."""
    args = parse_args(argv)
    run = set_up(args)
    main_rank = run.rank == 0
    log_file, log = open_log(Path(args.log) if args.log else run.checkpoint.with_suffix(".csv"),
                             run.state["step"] if args.resume else None) \
        if main_rank else (None, None)
    progress = progress_bar(run)
    started = last_save = time.time()
    wall_at_start = run.state["wall_seconds"]
    run.net.train()
    with stop_on_signals(main_rank) as stop_requested:
        for batch in run.loader:
            out_of_time = args.minutes is not None and time.time() - started >= args.minutes * 60
            if run.state["step"] >= run.recipe.steps or stop_requested or out_of_time:
                break
            lr, loss, parts = train_step(run, batch)
            run.state["wall_seconds"] = wall_at_start + time.time() - started
            if not main_rank:
                continue
            log.writerow(log_row(run, lr, loss, parts, validate_if_due(run)))
            show_progress(progress, run, loss, parts)
            if time.time() - last_save >= args.save_minutes * 60:
                log_file.flush()
                save_checkpoint(run.checkpoint, run.model, run.optimizer, run.recipe, run.state)
                last_save = time.time()
    if main_rank:
        save_checkpoint(run.checkpoint, run.model, run.optimizer, run.recipe, run.state)
        log_file.close()
        if progress is not None:
            progress.close()
    if run.world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return run.state


if __name__ == "__main__":
    train()
