import math

import pytest
import torch

from export.losses import downsample_ground_truth, masked_l1, scale_weights


def test_invalid_aware_downsampling_by_hand():
    nan = float("nan")
    gt = torch.tensor([[[[1.0, 3.0, nan, nan], [5.0, nan, nan, nan]]]])
    out = downsample_ground_truth(gt, 2)
    assert out.shape == (1, 1, 1, 2)
    assert out[0, 0, 0, 0].item() == 3.0  # mean of 1, 3, 5; values are not rescaled
    assert math.isnan(out[0, 0, 0, 1].item())


def test_masked_l1_ignores_invalid():
    prediction = torch.tensor([1.0, 2.0, 100.0])
    target = torch.tensor([2.0, 4.0, float("nan")])
    assert masked_l1(prediction, target).item() == 1.5
    assert masked_l1(prediction, torch.full((3,), float("nan"))).item() == 0.0


def test_schedule_moves_weight_from_coarse_to_fine():
    start, middle, end = (scale_weights(t, 1000) for t in (0, 500, 5000))
    assert start[5] == 1.0 and start[6] == 0.5 and start[0] == 0.5 ** 5
    assert middle[0] < middle[1] < middle[2] == middle[3] and abs(middle[2] - 0.5 ** 0.5) < 1e-9
    assert end == [0.5 ** s for s in range(7)]


# --- the losses combined, on tensors small enough to sum by hand ---------------------------

def constant(value: float, size: int) -> torch.Tensor:
    return torch.full((1, 1, size, size), float(value))


def test_iresnet_loss_weighs_each_scale_and_the_refinements_by_hand():
    from export.losses import iresnet_loss

    truth = constant(10.0, 4)  # every scale's target is 10 (the pooling keeps units)
    # DES-net: 3 scales (4x4, 2x2, 1x1) off by 1, 2 and 4 px; one refinement (4x4, 2x2, 1x1)
    # off by 0.5, 1 and 3 px
    outputs = {"initial": [constant(11, 4), constant(12, 2), constant(14, 1)],
               "refined": [[constant(10.5, 4), constant(11, 2), constant(13, 1)]]}
    loss, parts = iresnet_loss(outputs, truth, step=10, curriculum_steps=10)  # focus: full
    weights = [1.0, 0.5, 0.25]  # 0.5 ** scale, the curriculum done
    expected = (weights[0] * 1 + weights[1] * 2 + weights[2] * 4) \
        + weights[0] * (1.0 * 0.5 + 0.2 * 1 + 0.2 * 3)
    assert loss.item() == pytest.approx(expected)
    assert parts == {"initial": 1.0, "refined": 0.5}


def test_iresnet_loss_is_unsigned_and_counts_only_valid_truth():
    from export.losses import iresnet_loss

    truth = constant(10.0, 2)
    truth[0, 0, 0, 0] = float("nan")
    over = {"initial": [constant(13, 2)], "refined": []}
    under = {"initial": [constant(7, 2)], "refined": []}
    assert iresnet_loss(over, truth, 1, 1)[0].item() == pytest.approx(3.0)
    assert iresnet_loss(under, truth, 1, 1)[0].item() == pytest.approx(3.0)


def test_refiner_loss_counts_only_the_reachable_pixels():
    from export.losses import refiner_loss

    truth = constant(10.0, 4)
    initial = constant(10.0, 4)
    initial[0, 0, 0, 0] = 12.0  # 2 px off: within reach
    initial[0, 0, 3, 3] = 40.0  # 30 px off: beyond the 16 px reach, never counted
    full = constant(10.5, 4)
    full[0, 0, 3, 3] = 40.0
    outputs = {"initial": [initial], "refined": [[full, constant(11, 2), constant(13, 1)]]}
    loss, parts = refiner_loss(outputs, truth, reach_px=16.0)
    assert parts == {"initial": pytest.approx(2 / 15), "refined": pytest.approx(0.5)}
    assert loss.item() == pytest.approx(1.0 * 0.5 + 0.2 * 1 + 0.2 * 3)


def test_photometric_error_is_zero_for_the_true_disparity_and_masks_the_border():
    from export.losses import photometric_error

    rng = torch.Generator().manual_seed(0)
    right = torch.rand((1, 3, 8, 16), generator=rng) * 255
    left = torch.zeros_like(right)
    left[..., 3:] = right[..., :-3]  # left(x) = right(x - 3)
    error, inside = photometric_error(left, right, torch.full((1, 1, 8, 16), 3.0))
    assert inside[0, 0, 0].tolist() == [False] * 3 + [True] * 13
    # exact away from the border (SSIM's 3x3 windows reach one pixel further)
    assert error[..., 1:-1, 5:-1].abs().max().item() < 1e-5
    wrong, _ = photometric_error(left, right, torch.full((1, 1, 8, 16), 5.0))
    assert wrong[..., 1:-1, 6:-1].mean().item() > 0.05


def test_smoothness_by_hand_and_lower_across_image_edges():
    from export.losses import edge_aware_smoothness

    disparity = torch.tensor([[[[1.0, 1.0, 3.0, 3.0]] * 2]])  # one step of 2 px, mean 2
    flat = torch.full((1, 3, 2, 4), 100.0)
    # |d / (mean + 1e-3)| steps: 2 / 2.001 once over 3 x-differences; no y-differences
    assert edge_aware_smoothness(disparity, flat).item() == \
        pytest.approx(2 / 2.001 / 3 + 0.0, rel=1e-6)
    edge = flat.clone()
    edge[..., 2:] = 200.0  # the image has an edge where the disparity steps
    weight = math.exp(-10 * 100 / 255)
    assert edge_aware_smoothness(disparity, edge).item() == \
        pytest.approx(weight * 2 / 2.001 / 3, rel=1e-6)


def test_photometric_error_mixes_ssim_and_l1_by_hand():
    from export.losses import photometric_error

    left = torch.full((1, 3, 8, 8), 0.5 * 255)
    right = torch.full((1, 3, 8, 8), 0.6 * 255)  # rebuilt as it is: disparity 0
    error, inside = photometric_error(left, right, torch.zeros((1, 1, 8, 8)))
    c1 = 0.01 ** 2  # flat images: no variance, so SSIM is its luminance term alone
    ssim = (2 * 0.5 * 0.6 + c1) / (0.5 ** 2 + 0.6 ** 2 + c1)
    expected = 0.85 * (1 - ssim) / 2 + 0.15 * 0.1
    # float32: E[x^2] - E[x]^2 leaves 1e-8 of variance against c2 = 9e-4
    assert error.flatten().tolist() == pytest.approx([expected] * 64, rel=2e-3)
    assert inside.all()
