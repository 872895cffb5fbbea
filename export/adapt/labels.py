"""The pairs an adaptation learns from and the labels it learns: the input folder or list,
ground truth where it lies beside a pair, SGBM's left-right-consistent matches, and the
second round's anchor (the model's own consistent estimates)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from export.adapt.recipe import LABEL_BORDER_PX, AdaptError, AdaptPair
from stereo_cli.consistency import disagreement
from stereo_cli.errors import one_line
from stereo_cli.io.files import ImageError, read_disparity, read_image_rgb
from stereo_cli.runs.pairs import Pair, find_pairs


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


def own_consistent_anchor(anchor_px: np.ndarray, left_px: np.ndarray, right_px: np.ndarray,
                          tolerance_px: float = 1.0) -> np.ndarray:
    """The second round's anchor: the model's own left-view estimate where the right view's
    estimate confirms it within tolerance_px, the previous anchor elsewhere; (H, W) float32."""
    confirmed = disagreement(left_px, right_px) <= tolerance_px
    return np.where(confirmed, left_px, anchor_px).astype(np.float32)
