"""The refiner's input on every training pair: SGBM as the command computes it.

`WithClassicalEstimate` wraps a dataset of {'left', 'right', 'disparity'} tensors and adds
'initial' (1, H, W) px, SGBM's disparity with its holes filled from the background, and 'kept'
(1, H, W) 0/1, its left-right mask, from stereo_cli.methods.classical.classical_estimate: the
same function, on the same (augmented) images, as `--method sgbm-refined` runs.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from stereo_cli.methods.classical import classical_estimate


def classical_tensors(left_chw: torch.Tensor, right_chw: torch.Tensor
                      ) -> dict[str, torch.Tensor]:
    """{'initial', 'kept'}: (1, H, W) float32 tensors of SGBM's estimate of one pair given
    as (3, H, W) RGB 0..255 tensors."""
    left = left_chw.permute(1, 2, 0).numpy()
    right = right_chw.permute(1, 2, 0).numpy()
    matches = classical_estimate(left, right)
    return {"initial": torch.from_numpy(matches.filled())[None],
            "kept": torch.from_numpy(matches.kept.astype(np.float32))[None]}


class WithClassicalEstimate(Dataset):
    """`dataset`'s items with SGBM's estimate added (classical_tensors)."""

    def __init__(self, dataset: Dataset):
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        item = self.dataset[index]
        return {**item, **classical_tensors(item["left"], item["right"])}
