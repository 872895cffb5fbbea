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


def smoothness_by_loops(disparity: list, grey: list) -> float:
    """edge_aware_smoothness by its definition, one (H, W) map and its grey image 0..1."""
    height, width = len(disparity), len(disparity[0])
    mean = sum(map(sum, disparity)) / (height * width)
    d = [[value / (mean + 1e-3) for value in row] for row in disparity]
    across = [abs(d[y][x + 1] - d[y][x]) * math.exp(-10 * abs(grey[y][x + 1] - grey[y][x]))
              for y in range(height) for x in range(width - 1)]
    down = [abs(d[y + 1][x] - d[y][x]) * math.exp(-10 * abs(grey[y + 1][x] - grey[y][x]))
            for y in range(height - 1) for x in range(width)]
    return sum(across) / len(across) + sum(down) / len(down)


def test_smoothness_against_its_definition_in_both_directions():
    from export.losses import edge_aware_smoothness

    generator = torch.Generator().manual_seed(3)
    disparity = torch.rand((1, 1, 4, 5), generator=generator, dtype=torch.float64) * 9
    image = torch.rand((1, 3, 4, 5), generator=generator, dtype=torch.float64) * 255
    grey = (image.mean(dim=1)[0] / 255).tolist()
    assert edge_aware_smoothness(disparity, image).item() == \
        pytest.approx(smoothness_by_loops(disparity[0, 0].tolist(), grey), rel=1e-9)


def ssim_distance_by_loops(x: list, y: list) -> list:
    """(1 - SSIM) / 2 of two (H, W) images 0..1 over 3x3 windows, borders reflected."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    height, width = len(x), len(x[0])

    def reflected(i: int, n: int) -> int:
        return -i if i < 0 else 2 * (n - 1) - i if i >= n else i
    out = []
    for row in range(height):
        out.append([])
        for col in range(width):
            window = [(reflected(row + dy, height), reflected(col + dx, width))
                      for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
            xs, ys = [x[r][c] for r, c in window], [y[r][c] for r, c in window]
            mx, my = sum(xs) / 9, sum(ys) / 9
            vx = sum(v * v for v in xs) / 9 - mx * mx
            vy = sum(v * v for v in ys) / 9 - my * my
            cov = sum(a * b for a, b in zip(xs, ys)) / 9 - mx * my
            ssim = (2 * mx * my + c1) * (2 * cov + c2) / ((mx * mx + my * my + c1) *
                                                          (vx + vy + c2))
            out[-1].append(min(max((1 - ssim) / 2, 0.0), 1.0))
    return out


def test_ssim_distance_against_its_definition():
    from export.losses import ssim_distance

    generator = torch.Generator().manual_seed(4)
    x = torch.rand((1, 1, 4, 6), generator=generator, dtype=torch.float64)
    y = (x + 0.2 * torch.rand((1, 1, 4, 6), generator=generator, dtype=torch.float64)) / 1.2
    expected = ssim_distance_by_loops(x[0, 0].tolist(), y[0, 0].tolist())
    assert ssim_distance(x, y)[0, 0].tolist() == \
        [pytest.approx(row, rel=1e-9, abs=1e-12) for row in expected]


def test_self_supervised_loss_is_the_mean_over_every_full_resolution_output():
    from export.losses import (SMOOTHNESS_WEIGHT, edge_aware_smoothness, photometric_error,
                               self_supervised_loss)

    generator = torch.Generator().manual_seed(5)

    def field(scale: int = 1, low: float = -2.0) -> torch.Tensor:  # some negative values
        return low + 8 * torch.rand((2, 1, 6 // scale, 8 // scale), generator=generator,
                                    dtype=torch.float64)
    left = torch.rand((2, 3, 6, 8), generator=generator, dtype=torch.float64) * 255
    right = torch.rand((2, 3, 6, 8), generator=generator, dtype=torch.float64) * 255
    outputs = {"initial": [field(), field(2)], "refined": [[field(), field(2)],
                                                           [field(), field(2)]]}
    unlabelled = torch.tensor([False, True])
    expected = []
    for prediction in (outputs["initial"][0], outputs["refined"][0][0],
                       outputs["refined"][1][0]):
        disparity = prediction[1:].clamp(min=0)
        error, inside = photometric_error(left[1:], right[1:], disparity)
        expected.append(float((error * inside).sum() / inside.sum()) +
                        SMOOTHNESS_WEIGHT * float(edge_aware_smoothness(disparity, left[1:])))
    loss = self_supervised_loss(outputs, left, right, unlabelled)
    assert loss.item() == pytest.approx(sum(expected) / 3, rel=1e-9)
