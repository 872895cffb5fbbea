"""Training losses: L1 over valid ground truth at every scale the network predicts."""
from __future__ import annotations

import torch
import torch.nn.functional as F

REFINED_WEIGHTS = (1.0, 0.2, 0.2)  # refined full, 1/2, 1/4 (the release's weights)


def downsample_ground_truth(disparity_px: torch.Tensor, factor: int) -> torch.Tensor:
    """Invalid-aware average pool of (N, 1, H, W) GT (NaN = invalid); values not rescaled."""
    if factor == 1:
        return disparity_px
    valid = torch.isfinite(disparity_px).float()
    total = F.avg_pool2d(torch.nan_to_num(disparity_px) * valid, factor, factor)
    count = F.avg_pool2d(valid, factor, factor)
    return torch.where(count > 0, total / count.clamp(min=1e-6), torch.nan)


def masked_l1(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean |prediction - target| over the batch's valid target pixels (0 when none)."""
    valid = torch.isfinite(target)
    if not valid.any():
        return prediction.sum() * 0.0
    return (prediction[valid] - target[valid]).abs().mean()


def initial_scale_weights(progress: float, scales: int = 7) -> list[float]:
    """DispNet-style schedule for DES-net's outputs (full scale first in the list).

    Full resolution always weighs 1; coarser scale s starts at 0.5**s and fades linearly to
    zero by the middle of training, so the weight moves from coarse to fine.
    """
    fade = max(0.0, 1.0 - 2.0 * progress)
    return [1.0] + [0.5 ** s * fade for s in range(1, scales)]


def iresnet_loss(outputs: dict[str, list], disparity_px: torch.Tensor, progress: float
                 ) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted sum of L1 terms; returns (loss, {'initial': full-res L1, 'refined': ...})."""
    targets = {}

    def target(scale: int) -> torch.Tensor:
        if scale not in targets:
            targets[scale] = downsample_ground_truth(disparity_px, 2 ** scale)
        return targets[scale]

    loss = disparity_px.new_zeros(())
    parts = {}
    for scale, (weight, prediction) in enumerate(zip(initial_scale_weights(progress),
                                                     outputs["initial"])):
        if weight > 0:
            term = masked_l1(prediction, target(scale))
            loss = loss + weight * term
            if scale == 0:
                parts["initial"] = float(term.detach())
    for iteration in outputs["refined"]:
        for weight, prediction, scale in zip(REFINED_WEIGHTS, iteration, (0, 1, 2)):
            term = masked_l1(prediction, target(scale))
            loss = loss + weight * term
            if scale == 0:
                parts["refined"] = float(term.detach())
    return loss, parts
