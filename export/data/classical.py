"""The refiner's input on every training pair: the initial estimate as the command computes it.

`WithClassicalEstimate` wraps a dataset of {'left', 'right', 'disparity'} tensors and adds
'initial' (1, H, W) px and 'kept' (1, H, W) 0/1, SGBM's left-right mask, from the functions
`--method sgbm-refined` runs, on the same (augmented) images: for the `sgbm` initialiser
SGBM's disparity with its holes filled from the background
(stereo_cli.methods.classical.classical_estimate); for `sgbm-fused`, the fused map of the
shipped network and SGBM (stereo_cli.methods.FusedMethod.fused; the network runs in
onnxruntime on one thread, loaded once per data worker).
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from stereo_cli.methods import REFINER_SGBM_SETTING, FusedMethod, refiner_initialiser
from stereo_cli.methods.classical import classical_estimate
from stereo_cli.network.session import StereoModel


def classical_tensors(left_chw: torch.Tensor, right_chw: torch.Tensor,
                      fused: FusedMethod | None = None) -> dict[str, torch.Tensor]:
    """{'initial', 'kept'}: (1, H, W) float32 tensors of the initial estimate of one pair
    given as (3, H, W) RGB 0..255 tensors: SGBM's, or with `fused` the fused map."""
    left = left_chw.permute(1, 2, 0).numpy()
    right = right_chw.permute(1, 2, 0).numpy()
    if fused is None:
        matches = classical_estimate(left, right, setting=REFINER_SGBM_SETTING)
        initial = matches.filled()
    else:
        initial, matches = fused.fused(left, right)
    return {"initial": torch.from_numpy(initial)[None],
            "kept": torch.from_numpy(matches.kept.astype(np.float32))[None]}


class WithClassicalEstimate(Dataset):
    """`dataset`'s items with the initial estimate of `initialiser` added (classical_tensors).
    With `remember` (a fixed set, such as the validation scenes, read again and again) each
    item's estimate is computed once."""

    def __init__(self, dataset: Dataset, initialiser: str = "sgbm", remember: bool = False):
        if initialiser not in ("sgbm", "sgbm-fused"):
            raise ValueError(f"no initial estimate {initialiser!r} for a refiner")
        self.dataset, self.initialiser = dataset, initialiser
        self.fused: FusedMethod | None = None
        self.remembered: dict[int, dict[str, torch.Tensor]] | None = {} if remember else None

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        if self.initialiser == "sgbm-fused" and self.fused is None:  # once per process
            self.fused = refiner_initialiser(StereoModel(runtime="onnxruntime", threads=1))
        item = self.dataset[index]
        if self.remembered is not None and index in self.remembered:
            return {**item, **self.remembered[index]}
        estimate = classical_tensors(item["left"], item["right"], self.fused)
        if self.remembered is not None:
            self.remembered[index] = estimate
        return {**item, **estimate}
