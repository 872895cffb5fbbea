"""What defines an adaptation run (its recipe, stored in its checkpoint and graphs), a pair
as it holds it in memory, and the learning-rate schedule."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


MODELS = Path(__file__).resolve().parents[2] / "models"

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
