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


def scale_weights(step: int, curriculum_steps: int, scales: int = 7) -> list[float]:
    """DispNet-style schedule for DES-net's outputs (full scale first in the list).

    The weight peaks at a focus scale that moves from 1/32 at step 0 to full resolution at
    `curriculum_steps`, halving per scale away from it: the network first learns coarse
    disparity from deep features, then each finer scale in turn.
    """
    focus = (scales - 2) * (1.0 - min(step / max(curriculum_steps, 1), 1.0))
    return [0.5 ** abs(s - focus) for s in range(scales)]


def iresnet_loss(outputs: dict[str, list], disparity_px: torch.Tensor, step: int,
                 curriculum_steps: int) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted sum of L1 terms; returns (loss, {'initial': full-res L1, 'refined': ...}).

    DES-net's scales follow `scale_weights`; the refinement terms (REFINED_WEIGHTS) are
    scaled by the full-resolution weight, so they grow as the curriculum reaches full scale.
    """
    targets = {}

    def target(scale: int) -> torch.Tensor:
        if scale not in targets:
            targets[scale] = downsample_ground_truth(disparity_px, 2 ** scale)
        return targets[scale]

    weights = scale_weights(step, curriculum_steps, len(outputs["initial"]))
    loss = disparity_px.new_zeros(())
    parts = {}
    for scale, (weight, prediction) in enumerate(zip(weights, outputs["initial"])):
        term = masked_l1(prediction, target(scale))
        loss = loss + weight * term
        if scale == 0:
            parts["initial"] = float(term.detach())
    for iteration in outputs["refined"]:
        for weight, prediction, scale in zip(REFINED_WEIGHTS, iteration, (0, 1, 2)):
            term = masked_l1(prediction, target(scale))
            loss = loss + weights[0] * weight * term
            if scale == 0:
                parts["refined"] = float(term.detach())
    return loss, parts
