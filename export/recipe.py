"""What defines a training run (`Recipe`, stored in every checkpoint), the paper's recipe,
and `python -m export.train`'s options that make one (or change a resumed run's)."""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace

from export.presets import PRESETS

DESCRIPTION = "Train iResNet: `python -m export.train --preset eighth --data synthetic --minutes 90`."

# Options a resumed run may change (extend it, decay it, move it to another data mix).
RESUME_OVERRIDES = ("steps", "lr", "milestones", "data", "curriculum_steps",
                    "photometric_weight", "bf16", "crop", "batch")


@dataclass
class Recipe:
    """Everything that defines a training run; stored in every checkpoint."""

    preset: str = "eighth"
    data: list[str] = field(default_factory=lambda: ["synthetic"])
    crop: tuple[int, int] = (192, 384)  # H, W; multiples of 64
    batch: int = 4  # per process
    lr: float = 2e-4
    milestones: list[int] = field(default_factory=lambda: [60000, 80000, 90000])
    steps: int = 100000
    weight_decay: float = 0.0
    adam_eps: float = 1e-8
    refine_iterations: int = 1  # DRS passes in training (the release uses one)
    curriculum_steps: int = 5000  # steps for the loss focus to move from 1/32 to full scale
    photometric_weight: float = 0.0  # self-supervised loss on pairs without ground truth
    bf16: bool = False  # forward pass under bfloat16 autocast (CPUs with AMX or AVX-512 BF16)
    seed: int = 0
    max_disparity_px: float = 192.0  # of the scenes we render (synthetic, photos)
    reach_px: float = 16.0  # a refiner's loss: pixels whose initial error is within this
    # Per-view gain, gamma, blur and noise in the scenes we render, and the paper's chromatic
    # augmentation: off for an SGBM refiner, as they defeat SGBM far more than real cameras
    # do (docs/experiments.md: its kept pixels within 1 px, 95 % without, 51 % with).
    view_differences: bool = True


# The paper's training recipe (Section 4.1 of Liang et al.: Adam, lr 1e-4 halved at 20k, 35k
# and 50k of 65k iterations, batch 4, crops 256x576), the defaults of --preset paper.
PAPER_RECIPE = Recipe(preset="paper", crop=(256, 576), batch=4, lr=1e-4,
                      milestones=[20000, 35000, 50000], steps=65000, adam_eps=1e-4,
                      curriculum_steps=20000)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=DESCRIPTION)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="eighth")
    parser.add_argument("--data", nargs="+", default=None,
                        help="sources KIND[:PATH][@WEIGHT] (default: synthetic); kinds: "
                             "synthetic (PATH: an image corpus, export/data/corpus.py), photos "
                             "(pairs from single photos; PATH: folders of photos, "
                             "comma-separated), rendered (scenes on disk, "
                             "export/data/rendered.py), unlabelled (real pairs without ground "
                             "truth), sceneflow, kitti2015, kitti2012, middlebury")
    parser.add_argument("--crop", type=int, nargs=2, metavar=("H", "W"), default=None)
    parser.add_argument("--batch", type=int, default=None, help="per process")
    parser.add_argument("--lr", type=float, default=None)
    parser.add_argument("--milestones", type=int, nargs="*", default=None,
                        help="steps at which the learning rate halves")
    parser.add_argument("--steps", type=int, default=None, help="stop after this many steps")
    parser.add_argument("--weight-decay", type=float, default=0.0)
    parser.add_argument("--max-disparity", dest="max_disparity_px", type=float, default=None,
                        help="largest disparity of the scenes we render, px (default 192)")
    parser.add_argument("--no-view-differences", dest="view_differences", action="store_false",
                        default=None,
                        help="render both views alike (no per-view gain, gamma, blur, noise) "
                             "and skip the chromatic augmentation")
    parser.add_argument("--reach", dest="reach_px", type=float, default=None,
                        help="an SGBM refiner's loss counts the pixels whose initial error "
                             "is within this, px (default 16)")
    parser.add_argument("--curriculum-steps", type=int, default=None,
                        help="steps over which the loss moves from 1/32 to full scale")
    parser.add_argument("--photometric-weight", type=float, default=None,
                        help="weight of the self-supervised photometric + smoothness loss on "
                             "samples without ground truth (unlabelled:PATH sources)")
    parser.add_argument("--bf16", action="store_true", default=None,
                        help="run the forward pass under bfloat16 autocast (losses in float32)")
    parser.add_argument("--minutes", type=float, default=None, help="time budget of this run")
    parser.add_argument("--checkpoint", default="runs/latest.pt", help="where to save")
    parser.add_argument("--resume", default=None,
                        help="checkpoint to continue from, with its recipe; --steps, --lr, "
                             "--milestones, --data, --curriculum-steps, --photometric-weight, "
                             "--bf16, --crop and --batch given here replace the stored ones")
    parser.add_argument("--init", default=None,
                        help="start from these weights (every tensor whose name and shape "
                             "match) with a fresh optimiser and step count")
    parser.add_argument("--save-minutes", type=float, default=5.0)
    parser.add_argument("--val-every", type=int, default=500)
    parser.add_argument("--val-count", type=int, default=32)
    parser.add_argument("--log", default=None, help="CSV log (default: next to --checkpoint)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args(argv)


def apply_given(recipe: Recipe, args: argparse.Namespace, names: tuple[str, ...]) -> None:
    """Set each recipe field of `names` that the command line gave (not None)."""
    for name in names:
        if getattr(args, name) is not None:
            setattr(recipe, name, getattr(args, name))


def recipe_from_args(args: argparse.Namespace) -> Recipe:
    """Defaults: PAPER_RECIPE for `paper`, Recipe's own otherwise; then what was given."""
    base = PAPER_RECIPE if args.preset == "paper" else Recipe(preset=args.preset)
    recipe = replace(base, milestones=list(base.milestones),
                     data=list(args.data or ["synthetic"]), seed=args.seed,
                     weight_decay=args.weight_decay)
    if args.crop:
        recipe.crop = tuple(args.crop)
    apply_given(recipe, args, ("batch", "lr", "milestones", "steps", "curriculum_steps",
                               "photometric_weight", "bf16", "max_disparity_px", "reach_px",
                               "view_differences"))
    if any(side % 64 for side in recipe.crop):
        raise ValueError("--crop H W must be multiples of 64")
    return recipe


def resolve_recipe(args: argparse.Namespace, resume: dict | None) -> Recipe:
    """The command line's recipe, or a resumed run's own with RESUME_OVERRIDES applied."""
    if not resume:
        return recipe_from_args(args)
    recipe = Recipe(**resume["recipe"])
    apply_given(recipe, args, RESUME_OVERRIDES)  # a last stage may train at larger crops
    recipe.crop = tuple(recipe.crop)
    if any(side % 64 for side in recipe.crop):
        raise ValueError("--crop H W must be multiples of 64")
    return recipe
