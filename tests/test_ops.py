import numpy as np
import pytest
import torch
import torch.nn.functional as F

from export.ops import (correlation_1d, correlation_by_definition, correlation_tile,
                        downsample_disparity, warp_right_to_left)


@pytest.mark.parametrize("shape,max_disp", [((1, 16, 12, 80), 40), ((2, 4, 5, 67), 20),
                                            ((1, 3, 2, 7), 4), ((1, 8, 3, 200), 40),
                                            ((1, 4, 3, 64), 20), ((1, 64, 2, 90), 40)])
def test_fast_correlation_equals_the_definition(shape, max_disp):
    torch.manual_seed(1)
    left, right = torch.randn(shape), torch.randn(shape)
    assert torch.allclose(correlation_1d(left, right, max_disp),
                          correlation_by_definition(left, right, max_disp), atol=1e-5)


def test_correlation_tile_by_hand():
    assert correlation_tile(4, 20) == 16  # sqrt(4 * 40) = 12.6 -> 16 (the DRS-net's)
    assert correlation_tile(16, 40) == 48  # sqrt(16 * 80) = 35.8 -> 48 (the DES-net's)
    assert correlation_tile(64, 40) == 80  # sqrt(64 * 80) = 71.6 -> 80, the cap (span 80)
    assert correlation_tile(32, 40) == 64  # sqrt(32 * 80) = 50.6 -> 64
    assert correlation_tile(1, 4) == 16  # never below 16


def test_shift_of_k_pixels_peaks_in_channel_d_minus_k():
    torch.manual_seed(0)
    # Unit-norm features: a pixel's product with itself beats any other (Cauchy-Schwarz).
    left = torch.nn.functional.normalize(torch.randn(1, 8, 6, 40), dim=1)
    for k in (0, 3, 7):
        right = torch.zeros_like(left)
        right[..., : 40 - k] = left[..., k:]  # right(x - k) = left(x)
        corr = correlation_1d(left, right, max_disp=10)
        assert corr.shape == (1, 21, 6, 40)
        peak = corr[0, :, :, 15:].argmax(dim=0)  # columns x >= k
        assert (peak == 10 - k).all()


def test_correlation_value_is_the_channel_mean_of_products():
    left = torch.tensor([[[[1.0, 2.0]], [[3.0, 4.0]]]])  # (1, 2, 1, 2)
    right = torch.tensor([[[[5.0, 6.0]], [[7.0, 8.0]]]])
    corr = correlation_1d(left, right, max_disp=1)
    # channel 1 (shift 0) at x=0: (1*5 + 3*7) / 2 = 13; channel 2 (x+1) at x=0: (1*6+3*8)/2 = 15
    assert corr[0, 1, 0, 0].item() == 13.0
    assert corr[0, 2, 0, 0].item() == 15.0
    assert corr[0, 2, 0, 1].item() == 0.0  # x + 1 falls in the zero padding
    assert corr[0, 0, 0, 0].item() == 0.0


def test_warp_by_true_disparity_reproduces_left_away_from_borders():
    height, width, d = 8, 32, 5.0
    xs = torch.arange(width, dtype=torch.float32)
    right = torch.sin(xs / 3.0).expand(1, 1, height, width).clone()
    left = torch.sin((xs - d) / 3.0).expand(1, 1, height, width)  # left(x) = right(x - d)
    warped = warp_right_to_left(right, torch.full((1, 1, height, width), d))
    assert torch.allclose(warped[..., 6:], left[..., 6:], atol=1e-5)


def test_warp_fractional_disparity_interpolates_linearly():
    right = torch.arange(10, dtype=torch.float32).view(1, 1, 1, 10).repeat(1, 1, 3, 1)
    warped = warp_right_to_left(right, torch.full((1, 1, 3, 10), 2.5))
    assert torch.allclose(warped[0, 0, 1, 5:], torch.arange(5, dtype=torch.float32) + 2.5)


def test_samples_from_outside_the_image_are_zero():
    right = torch.ones(1, 2, 4, 16)
    warped = warp_right_to_left(right, torch.full((1, 1, 4, 16), 6.0))
    assert (warped[..., :5] == 0).all()  # x - 6 < -1: wholly outside
    assert (warped[..., 6:] == 1).all()


def test_warp_matches_grid_sample_with_zero_padding():
    generator = torch.Generator().manual_seed(0)
    right = torch.randn(2, 3, 5, 40, generator=generator, dtype=torch.float64)
    # Disparities from "off the right edge" to "off the left edge", fractional.
    disparity = torch.rand(2, 1, 5, 40, generator=generator, dtype=torch.float64) * 60 - 10
    ys, xs = torch.meshgrid(torch.arange(5.0), torch.arange(40.0), indexing="ij")
    grid_x = 2 * (xs - disparity[:, 0]) / 39 - 1
    grid_y = (2 * ys / 4 - 1).expand_as(grid_x)
    expected = F.grid_sample(right, torch.stack((grid_x, grid_y), dim=3), mode="bilinear",
                             padding_mode="zeros", align_corners=True)
    assert torch.allclose(warp_right_to_left(right, disparity), expected, atol=1e-9)


def test_warp_half_a_pixel_outside_keeps_half_the_edge_pixel():
    right = torch.full((1, 1, 1, 4), 8.0)
    warped = warp_right_to_left(right, torch.full((1, 1, 1, 4), 0.5))
    assert warped[0, 0, 0].tolist() == [4.0, 8.0, 8.0, 8.0]  # x=0 samples -0.5


def test_warp_passes_gradients_to_the_features_only():
    right = torch.rand(1, 2, 3, 8, requires_grad=True)
    disparity = torch.full((1, 1, 3, 8), 1.5, requires_grad=True)
    warp_right_to_left(right, disparity).sum().backward()
    assert right.grad is not None and right.grad.abs().sum() > 0
    assert disparity.grad is None


def test_downsample_disparity_keeps_units():
    d = torch.arange(16, dtype=torch.float32).view(1, 1, 4, 4)
    assert np.allclose(downsample_disparity(d, 2)[0, 0].numpy(), [[2.5, 4.5], [10.5, 12.5]])
