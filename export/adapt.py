"""Adapt a model to your camera: fine-tune it on your own rectified pairs, without ground truth.

    python -m export.adapt PAIRS/ -o adapted/ [--from MODEL.pt] [--minutes 10] [--holdout K]
    stereo-disp left.png right.png --model adapted/iresnet-eighth-i2.onnx

The labels are the pairs' own: SGBM's left-right-consistent matches (as Tonioni et al.,
"Unsupervised Adaptation for Deep Stereo", ICCV 2017, use a classical method's confident
disparities), with the photometric loss (the left view rebuilt from the right, as MADNet
adapts online) and edge-aware smoothness where SGBM has none, and an anchor to the starting
model's own estimates there, so that what it knew is not forgotten; halfway (a second round)
the anchor becomes the adapted model's own left-right-consistent estimates.  The learning
rate falls along a cosine to 0 over the time budget.  The recipe's defaults were chosen by
measurement (docs/experiments.md, "Adapting to a camera").

OUT_DIR receives the adapted checkpoint (adapted.pt), its graphs i1/i2/i3 (metadata: adapted
from which model, on how many pairs, steps, minutes, losses and weights) and report.json: the
proxies before and after on the held-out and the adapted pairs (and EPE / bad-2 where ground
truth lies beside a pair), of the network and of `--method sgbm-fused` with it.  Ctrl-C
saves and leaves usable graphs; --resume goes on.
"""
from __future__ import annotations

import argparse
import functools
import json
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from stereo_cli.confidence.model import METADATA_KEY
from stereo_cli.consistency import disagreement, reconstruction_error
from stereo_cli.errors import InputError, one_line
from stereo_cli.io.files import (ImageError, atomic_write, read_disparity, read_image_rgb,
                                 write_bytes)
from stereo_cli.methods.fusion import behind_background
from stereo_cli.runs.pairs import Pair, find_pairs

MODELS = Path(__file__).resolve().parent.parent / "models"
DEFAULT_FROM = MODELS / "iresnet-eighth.pt"
CHECKPOINT_NAME = "adapted.pt"
REPORT_NAME = "report.json"
AGREEMENT_PX = 1.0  # a disparity agrees with SGBM's, or with the other view's, within this
BAD_PX = 2.0  # bad-2, where ground truth lies beside a pair
LABEL_BORDER_PX = 3  # SGBM's labels within this of the image's edge are left out


class AdaptError(ValueError):
    """Bad input to the adaptation: no pairs, views of two sizes, a checkpoint it cannot use."""


@dataclass
class AdaptRecipe:
    """What defines an adaptation run; stored in its checkpoint and its graphs."""
    lr: float = 1e-4
    lr_schedule: str = "cosine"  # from lr down to 0 over the run's budget; or "constant"
    crop: tuple[int, int] = (256, 512)  # H, W; multiples of 64, shrunk to fit small pairs
    batch: int = 1
    iterations: int = 2  # DRS passes trained and evaluated (the command's default)
    label_weight: float = 1.0  # L1 to SGBM's left-right-consistent matches
    label_confidence: float = 0.0  # of those, only where SGBM's confidence is at least this
    photometric_weight: float = 0.2  # photometric + smoothness (export.losses)
    anchor_weight: float = 0.25  # L1 to the starting model's own estimate where SGBM has none
    anchor: str = "network"  # or "behind": never nearer than SGBM's background fill there, as
    # sgbm-fused fills its holes (stereo_cli.methods.fusion.behind_background)
    second_round: float = 0.5  # at this share of the run, the anchor becomes the model's own
    # left-right-consistent estimates where it has them (0: never)
    replay: float = 0.5  # share of steps on our synthetic scenes and their ground truth
    seed: int = 0


@dataclass
class AdaptPair:
    """One pair in memory: views (H, W, 3) float32 RGB, SGBM's labels (H, W) px (NaN where
    its left-right check kept no match), the starting model's estimate (anchor), and the
    ground truth beside it (NaN = invalid) where there is one."""
    key: str
    left: np.ndarray
    right: np.ndarray
    labels: np.ndarray | None = None
    anchor: np.ndarray | None = None
    truth: np.ndarray | None = None
    extra: dict = field(default_factory=dict)  # a refiner's initial estimate and mask
    mirrored_extra: dict = field(default_factory=dict)  # the same of the mirrored pair


LR_SCHEDULES = ("constant", "cosine")
ANCHORS = ("network", "behind")


def scheduled_lr(lr: float, schedule: str, done: float) -> float:
    """The learning rate when the share `done` (0..1) of the run's budget is spent: lr
    throughout ("constant"), or lr * (1 + cos(pi * done)) / 2 ("cosine": lr at the start,
    half at mid-run, 0 at the end)."""
    if schedule == "constant":
        return lr
    return lr * 0.5 * (1.0 + float(np.cos(np.pi * min(max(done, 0.0), 1.0))))


def own_consistent_anchor(anchor_px: np.ndarray, left_px: np.ndarray, right_px: np.ndarray,
                          tolerance_px: float = 1.0) -> np.ndarray:
    """The second round's anchor: the model's own left-view estimate where the right view's
    estimate confirms it within tolerance_px, the previous anchor elsewhere; (H, W) float32."""
    from stereo_cli.consistency import disagreement

    confirmed = disagreement(left_px, right_px) <= tolerance_px
    return np.where(confirmed, left_px, anchor_px).astype(np.float32)


# --- inputs -------------------------------------------------------------------------------

def listed_pairs(path: Path) -> list[Pair]:
    """A text file of 'LEFT RIGHT' lines (paths relative to the file; # comments)."""
    pairs = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2:
            raise AdaptError(f"{path}:{number}: a line names two images, LEFT RIGHT")
        left, right = (Path(p) if Path(p).is_absolute() else path.parent / p for p in parts)
        pairs.append(Pair(left, right, Path(parts[0]).with_suffix("").as_posix()))
    return pairs


def input_pairs(source: str) -> list[Pair]:
    """The pairs of INPUT: a folder in any layout `stereo-disp batch` reads, or a list file."""
    path = Path(source)
    if path.is_dir():
        pairs = find_pairs(path)
    elif path.is_file():
        pairs = listed_pairs(path)
    else:
        raise AdaptError(f"{source}: no such folder or list of pairs")
    if not pairs:
        raise AdaptError(f"{source}: no stereo pairs found")
    return pairs


def ground_truth_beside(pair: Pair) -> np.ndarray | None:
    """Middlebury's disp0.pfm (or disp0GT.pfm) beside im0, KITTI's disp_noc_0/NAME.png for
    image_2/NAME.png; None when there is none."""
    folder = pair.left.parent
    candidates = [folder / "disp0.pfm", folder / "disp0GT.pfm"] if pair.left.stem == "im0" \
        else [folder.parent / "disp_noc_0" / pair.left.name, folder.parent / "disp_noc" /
              pair.left.name]
    for path in candidates:
        if path.is_file():
            return read_disparity(path)
    return None


def read_pairs(pairs: list[Pair]) -> list[AdaptPair]:
    """Every pair read; AdaptError names a pair whose views cannot be read or differ in size."""
    read = []
    for pair in pairs:
        try:
            left, right = read_image_rgb(pair.left), read_image_rgb(pair.right)
        except ImageError as error:
            raise AdaptError(one_line(error)) from None
        if left.shape != right.shape:
            raise AdaptError(f"{pair.key}: left is {left.shape[1]}x{left.shape[0]}, right is "
                             f"{right.shape[1]}x{right.shape[0]}: a rectified pair has one "
                             "size")
        if min(left.shape[:2]) < 64:
            raise AdaptError(f"{pair.key}: {left.shape[1]}x{left.shape[0]} is too small to "
                             "adapt on (64 px at least)")
        truth = ground_truth_beside(pair)
        if truth is not None and truth.shape != left.shape[:2]:
            truth = None
        read.append(AdaptPair(pair.key, left, right, truth=truth))
    return read


def sgbm_labels(left: np.ndarray, right: np.ndarray, min_confidence: float = 0.0
                ) -> np.ndarray:
    """SGBM's left-right-consistent matches of a pair, (H, W) float32 px; NaN elsewhere, within
    LABEL_BORDER_PX of the edge, and where the `sgbm` method's confidence (stereo_cli.
    confidence) is below min_confidence.  One run of the `sgbm` method (its range from its
    own coarse pass) gives the matches, its check and the confidence's signals."""
    from stereo_cli.methods import ClassicalMethod, all_signals

    method = ClassicalMethod()
    model = method.confidence_model() if min_confidence > 0 else None
    disparity, signals = all_signals(method, left, right, wanted=model.features if model else ())
    kept = signals["kept"] > 0
    if model:
        kept &= model(signals) >= min_confidence
    labels = np.where(kept, disparity, np.nan).astype(np.float32)
    # SGBM's block reaches past the image there: its last columns read 0 yet pass its check
    labels[:LABEL_BORDER_PX], labels[-LABEL_BORDER_PX:] = np.nan, np.nan
    labels[:, :LABEL_BORDER_PX], labels[:, -LABEL_BORDER_PX:] = np.nan, np.nan
    return labels


# --- the model -----------------------------------------------------------------------------

def load_start(path: Path):
    """(model in train mode, its checkpoint dict) of --from / --resume; AdaptError when the
    file is no checkpoint of ours."""
    import torch

    from export.model import PRESETS, build_model

    if not path.is_file():
        raise AdaptError(f"{path}: no such checkpoint")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
        preset = checkpoint["recipe"]["preset"]
        if preset not in PRESETS:
            raise KeyError(preset)
        model = build_model(preset)
        model.load_state_dict(checkpoint["model"])
    except Exception as error:  # noqa: BLE001 - a foreign file fails in a dozen ways
        raise AdaptError(f"{path}: not a checkpoint of export.train ({one_line(error)})") \
            from None
    return model, checkpoint


def is_refiner(model) -> bool:
    from export.model import SgbmRefiner
    return isinstance(model, SgbmRefiner)


@functools.lru_cache(maxsize=None)
def fused_method():
    """sgbm-fused over the shipped network, loaded once (the fused refiner's initialiser, as
    the refiner was trained on it)."""
    from stereo_cli.methods import refiner_initialiser
    from stereo_cli.session import StereoModel

    return refiner_initialiser(StereoModel(runtime="onnxruntime"))


def refiner_inputs(model, left: np.ndarray, right: np.ndarray) -> dict:
    """A refiner's initial estimate and mask of the pair (H, W, 3), as `--method
    sgbm-refined` makes them (its initialiser's), (H, W) float32."""
    import torch

    from export.data.classical import classical_tensors

    fused = fused_method() if model.preset.initialiser == "sgbm-fused" else None
    tensors = classical_tensors(torch.from_numpy(np.ascontiguousarray(left)).permute(2, 0, 1),
                                torch.from_numpy(np.ascontiguousarray(right)).permute(2, 0, 1),
                                fused)
    return {name: tensor[0].numpy() for name, tensor in tensors.items()}


def with_refiner_inputs(model, pair: AdaptPair) -> None:
    """The pair's refiner inputs, and those of the mirrored pair (for the right view's
    estimate), computed once."""
    pair.extra = refiner_inputs(model, pair.left, pair.right)
    pair.mirrored_extra = refiner_inputs(model, pair.right[:, ::-1], pair.left[:, ::-1])


def padded_forward(model, left, right, extra: dict, iterations: int):
    """The model on (N, C, H, W) tensors of any size (padded to its multiple, cropped back):
    outputs as model.forward gives them, each map cropped to (H, W)."""
    from export.model import refiner_size_multiple
    from export.onnx_export import padded

    multiple = refiner_size_multiple(model.preset) if is_refiner(model) else 64
    height, width = left.shape[2:]
    inputs = [padded(t, multiple) for t in (left, right, *extra.values())]
    outputs = model(*inputs, iterations)

    def crop(maps):
        return [m[:, :, :height // (2 ** s), :width // (2 ** s)] for s, m in enumerate(maps)]
    return {"initial": crop(outputs["initial"]),
            "refined": [crop(scales) for scales in outputs["refined"]]}


def estimate(model, pair: AdaptPair, iterations: int, mirrored: bool = False) -> np.ndarray:
    """The model's disparity of the pair (H, W) float32 px (eval mode, no gradients); with
    `mirrored`, the right view's (the mirrored right image matched to the mirrored left)."""
    import torch

    from export.model import final_disparity

    def tensor(image):
        image = image[:, :, None] if image.ndim == 2 else image
        return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float()
    if mirrored:
        left, right, extra = pair.right[:, ::-1], pair.left[:, ::-1], pair.mirrored_extra
    else:
        left, right, extra = pair.left, pair.right, pair.extra
    extra = {name: tensor(value) for name, value in extra.items()}
    was_training = model.training
    model.eval()
    with torch.no_grad():
        outputs = padded_forward(model, tensor(left), tensor(right), extra, iterations)
    model.train(was_training)
    result = final_disparity(outputs)[0, 0].numpy()
    return np.ascontiguousarray(result[:, ::-1] if mirrored else result).astype(np.float32)


# --- the loss ------------------------------------------------------------------------------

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


# --- the report ----------------------------------------------------------------------------

def pair_proxies(pair: AdaptPair, left_px: np.ndarray, right_px: np.ndarray) -> dict:
    """What says, without ground truth, how good a pair's estimate is: 'sgbm_agreement' (% of
    SGBM's left-right-consistent pixels within 1 px of it), 'photometric' (mean |left -
    right(x - d)| grey levels over the pixels the right view's estimate confirms within 1 px)
    and 'consistent' (% of pixels it confirms); with ground truth also 'epe' and 'bad2'."""
    labelled = np.isfinite(pair.labels)
    agreed = disagreement(left_px, right_px) <= AGREEMENT_PX
    error = reconstruction_error(pair.left.mean(axis=2), pair.right.mean(axis=2), left_px)
    found = {"sgbm_agreement": 100 * float(np.mean(np.abs(left_px - pair.labels)[labelled]
                                                    <= AGREEMENT_PX)) if labelled.any()
             else float("nan"),
             "photometric": float(error[agreed].mean()) if agreed.any() else float("nan"),
             "consistent": 100 * float(agreed.mean())}
    if pair.truth is not None:
        valid = np.isfinite(pair.truth)
        wrong = np.abs(left_px - pair.truth)[valid]
        found["epe"] = float(wrong.mean())
        found["bad2"] = 100 * float(np.mean(wrong > BAD_PX))
    return found


def mean_proxies(rows: list[dict]) -> dict:
    """Each proxy's mean over the pairs' rows (a pair without ground truth has no 'epe')."""
    names = {name for row in rows for name in row}
    return {name: float(np.nanmean([row[name] for row in rows if name in row]))
            for name in sorted(names)}


def proxies(model, pairs: list[AdaptPair], iterations: int) -> dict:
    """The pairs' proxies (pair_proxies) of the model, each the mean over the pairs; {} for
    no pairs."""
    return mean_proxies([pair_proxies(p, estimate(model, p, iterations),
                                      estimate(model, p, iterations, mirrored=True))
                         for p in pairs])


def predict_proxies(predict, pairs: list[AdaptPair]) -> dict:
    """The same of a method, `predict(left, right)` -> (H, W) px (the right view's estimate:
    the method on the mirrored pair)."""
    from stereo_cli.consistency import right_view_disparity

    return mean_proxies([pair_proxies(p, predict(p.left, p.right),
                                      right_view_disparity(predict, p.left, p.right))
                         for p in pairs])


def fused_proxies(graph: Path, pairs: list[AdaptPair]) -> dict:
    """predict_proxies of `--method sgbm-fused --model GRAPH`."""
    from stereo_cli.methods import FusedMethod
    from stereo_cli.session import StereoModel

    if not pairs:
        return {}
    return predict_proxies(FusedMethod(StereoModel(str(graph), runtime="onnxruntime")).predict,
                           pairs)


def starting_fused_proxies(model, checkpoint: dict, iterations: int,
                           held_out: list[AdaptPair], trained: list[AdaptPair]) -> dict:
    """fused_proxies before adapting: over the starting model's graph, exported to a
    temporary folder (a --from checkpoint need not have graphs)."""
    import tempfile

    from export.onnx_export import export_graph, graph_metadata

    with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's notes
        graph = export_graph(model.eval(), iterations, Path(folder) / "start.onnx",
                             graph_metadata(model, iterations, checkpoint))
        model.train()
        return {"held_out": fused_proxies(graph, held_out),
                "adapted_on": fused_proxies(graph, trained)}


REPORT_ROWS = (("sgbm_agreement", "agreement with SGBM's confident pixels (% within 1 px)"),
               ("photometric", "photometric error (grey levels)"),
               ("consistent", "left-right consistent (%)"),
               ("epe", "EPE (px), ground truth"), ("bad2", "bad-2 (%), ground truth"))


def report_table(report: dict) -> str:
    """The report's proxies before and after as one markdown table: the adapted model's,
    then sgbm-fused's with it (a network's report)."""
    lines = ["| | held out, before | held out, after | adapted on, before | adapted on, after |",
             "|---|---|---|---|---|"]
    parts = [(f"{report['method']}: ", report)]
    if "sgbm_fused" in report:
        parts.append(("sgbm-fused: ", report["sgbm_fused"]))
    for prefix, scores in parts:
        for name, label in REPORT_ROWS:
            cells = [scores[part][when].get(name) for part in ("held_out", "adapted_on")
                     for when in ("before", "after")]
            if all(c is None for c in cells):
                continue
            lines.append(f"| {prefix}{label} | " + " | ".join("" if c is None else f"{c:.2f}"
                                                                for c in cells) + " |")
    return "\n".join(lines)


# --- the run -------------------------------------------------------------------------------

def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m export.adapt", description=__doc__.split("\n")[0])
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


def graph_metadata_of(model, iterations: int, checkpoint: dict, adaptation: dict) -> dict:
    """The graph's metadata (export.onnx_export.graph_metadata), the adaptation's, and the
    confidence models of the shipped graph it was adapted from (stereo_cli.confidence)."""
    from export.onnx_export import graph_metadata

    from export.confidence_fit import shipped_confidence_models
    from export.onnx_export import graph_name

    metadata = graph_metadata(model, iterations, checkpoint)
    metadata.update({f"stereo_disp.adapted_{k}": json.dumps(v) if not isinstance(v, str) else v
                     for k, v in adaptation.items()})
    # --confidence keeps working: the shipped graph's fit, whose signals mean the same here
    confidence = shipped_confidence_models(graph_name(model, iterations))
    if confidence:
        metadata[METADATA_KEY] = confidence
    return metadata


def write_graphs(model, out_dir: Path, checkpoint: dict, adaptation: dict) -> list[Path]:
    """Graphs i1, i2, i3 of the model in OUT_DIR, each written atomically (an interrupted
    export leaves the previous graphs whole)."""
    from export.onnx_export import export_graph, graph_name

    model.eval()
    written = []
    for iterations in (1, 2, 3):
        path = out_dir / graph_name(model, iterations)
        with atomic_write(path) as temporary:
            try:
                with warnings.catch_warnings():  # the TorchScript exporter's notes
                    warnings.simplefilter("ignore")
                    export_graph(model, iterations, temporary,
                                 graph_metadata_of(model, iterations, checkpoint, adaptation))
            finally:  # export_graph's own temporary, left where it was interrupted
                temporary.with_suffix(".tmp.onnx").unlink(missing_ok=True)
        written.append(path)
    model.train()
    return written


def save(path: Path, model, optimizer, recipe: AdaptRecipe, start_checkpoint: dict,
         state: dict) -> dict:
    """The adapted checkpoint (atomically): export.train's layout, so that export.onnx_export,
    export.ship and export.train --resume read it; returns what was saved (no tensors)."""
    import torch

    checkpoint = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                  "recipe": start_checkpoint["recipe"], "step": start_checkpoint.get("step", 0),
                  "wall_seconds": start_checkpoint.get("wall_seconds", 0.0),
                  "validation": start_checkpoint.get("validation"), "history": [],
                  "adaptation": {**state, "recipe": asdict(recipe)}}
    with atomic_write(path) as temporary:
        torch.save(checkpoint, temporary)
    return {k: v for k, v in checkpoint.items() if k not in ("model", "optimizer")}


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


def progress_bar(budget_s: float):
    from tqdm import tqdm
    return tqdm(total=max(int(budget_s), 1), unit="s", dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} s, {remaining} left{postfix}")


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


if __name__ == "__main__":
    main()
