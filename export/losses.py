"""Training losses: L1 over valid ground truth at every scale the network predicts, and a
self-supervised photometric loss for real pairs that have no ground truth."""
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


def refiner_loss(outputs: dict[str, list], disparity_px: torch.Tensor, reach_px: float
                 ) -> tuple[torch.Tensor, dict[str, float]]:
    """L1 of the refiner's outputs at each scale (REFINED_WEIGHTS, every iteration) over the
    pixels whose initial estimate is within reach_px of the truth: the errors a refinement
    can reach.  Where SGBM is wholly wrong the refiner is not asked to override it (on our
    synthetic scenes that would teach it to distrust SGBM more than real images warrant).
    Returns (loss, {'initial': the initial estimate's L1 there, 'refined': the last full-
    resolution one})."""
    initial = outputs["initial"][0]
    reachable = torch.isfinite(disparity_px) & ((initial - disparity_px).abs() <= reach_px)
    truth = torch.where(reachable, disparity_px, torch.nan)
    targets = [downsample_ground_truth(truth, 2 ** scale) for scale in (0, 1, 2)]
    loss = disparity_px.new_zeros(())
    parts = {"initial": float(masked_l1(initial, truth).detach())}
    for iteration in outputs["refined"]:
        for weight, prediction, target in zip(REFINED_WEIGHTS, iteration, targets):
            loss = loss + weight * masked_l1(prediction, target)
        parts["refined"] = float(masked_l1(iteration[0], truth).detach())
    return loss, parts


# Self-supervised terms for pairs without ground truth (after Monodepth, Godard et al. 2017).
SSIM_SHARE = 0.85  # photometric error = 0.85 * (1 - SSIM) / 2 + 0.15 * |difference|
SMOOTHNESS_WEIGHT = 0.1  # edge-aware smoothness, relative to the photometric term


def ssim_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 over 3x3 windows, (N, 1, H, W), channel mean; images in 0..1."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    x, y = F.pad(x, (1, 1, 1, 1), mode="reflect"), F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    var_x = F.avg_pool2d(x * x, 3, 1) - mu_x ** 2
    var_y = F.avg_pool2d(y * y, 3, 1) - mu_y ** 2
    cov = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    ssim = ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / \
        ((mu_x ** 2 + mu_y ** 2 + c1) * (var_x + var_y + c2))
    return ((1 - ssim) / 2).clamp(0, 1).mean(dim=1, keepdim=True)


def photometric_error(left: torch.Tensor, right: torch.Tensor, disparity_px: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-pixel error of the left image rebuilt from the right one by `disparity_px`
    (gradients reach the disparity), and the mask of pixels whose match lies inside the
    right image.  Images (N, 3, H, W) in 0..255."""
    from export.ops import warp_right_to_left

    left, right = left / 255.0, right / 255.0
    rebuilt = warp_right_to_left(right, disparity_px, through_disparity=True)
    error = SSIM_SHARE * ssim_distance(left, rebuilt) + \
        (1 - SSIM_SHARE) * (left - rebuilt).abs().mean(dim=1, keepdim=True)
    xs = torch.arange(left.shape[3], dtype=left.dtype, device=left.device).view(1, 1, 1, -1)
    inside = (xs - disparity_px.detach()) >= 0
    return error, inside


def edge_aware_smoothness(disparity_px: torch.Tensor, left: torch.Tensor) -> torch.Tensor:
    """Mean |gradient| of disparity / its mean, down-weighted across image edges."""
    disparity = disparity_px / (disparity_px.mean(dim=(2, 3), keepdim=True).detach() + 1e-3)
    grey = left.mean(dim=1, keepdim=True) / 255.0
    dx = (disparity[..., :, 1:] - disparity[..., :, :-1]).abs()
    dy = (disparity[..., 1:, :] - disparity[..., :-1, :]).abs()
    wx = torch.exp(-10 * (grey[..., :, 1:] - grey[..., :, :-1]).abs())
    wy = torch.exp(-10 * (grey[..., 1:, :] - grey[..., :-1, :]).abs())
    return (dx * wx).mean() + (dy * wy).mean()


def self_supervised_loss(outputs: dict[str, list], left: torch.Tensor, right: torch.Tensor,
                         unlabelled: torch.Tensor) -> torch.Tensor:
    """Photometric + smoothness on the full-resolution outputs (DES-net's and every
    refinement's) of the samples flagged `unlabelled` (N,) bool; 0 when there are none."""
    if not unlabelled.any():
        return left.new_zeros(())
    left, right = left[unlabelled], right[unlabelled]
    full_resolution = [outputs["initial"][0]] + [scales[0] for scales in outputs["refined"]]
    loss = left.new_zeros(())
    for prediction in full_resolution:
        disparity = prediction[unlabelled].clamp(min=0)
        error, inside = photometric_error(left, right, disparity)
        photometric = (error * inside).sum() / inside.sum().clamp(min=1)
        loss = loss + photometric + SMOOTHNESS_WEIGHT * edge_aware_smoothness(disparity, left)
    return loss / len(full_resolution)
