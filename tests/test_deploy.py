"""The deployment rewrites are the same function as the trained network."""
import pytest
import torch
import torch.nn as nn

from export.deploy import PixelShuffle, deploy_form, phase_taps, subpixel_conv
from export.model import IResNet


def test_phase_taps_by_hand():
    # 4/2/1: even outputs read inputs q-1, q; odd ones q, q+1.  8/4/2: q-1..q+1.
    assert phase_taps(4, 2, 1) == (-1, 1)
    assert phase_taps(8, 4, 2) == (-1, 1)
    assert phase_taps(2, 2, 0) == (0, 0)


@pytest.mark.parametrize("kernel, stride, padding", [(4, 2, 1), (8, 4, 2), (2, 2, 0)])
def test_subpixel_conv_equals_the_transposed_convolution(kernel, stride, padding):
    torch.manual_seed(kernel)
    layer = nn.ConvTranspose2d(3, 5, kernel, stride, padding, bias=True)
    x = torch.randn(2, 3, 7, 9)
    with torch.no_grad():
        expected = layer(x)
        actual = subpixel_conv(layer)(x)
    assert actual.shape == expected.shape == (2, 5, 7 * stride, 9 * stride)
    assert torch.allclose(actual, expected, atol=1e-5)


@pytest.mark.parametrize("channels, stride", [(1, 2), (3, 2), (2, 4)])
def test_pixel_shuffle_as_transposed_convolution_equals_torchs(channels, stride):
    x = torch.randn(2, channels * stride * stride, 5, 7)
    assert torch.equal(PixelShuffle(channels, stride)(x), nn.functional.pixel_shuffle(x, stride))


def test_activation_moves_before_the_reshuffle():
    layer = nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False)
    rewritten = subpixel_conv(layer, nn.LeakyReLU(0.1))
    assert [type(m) for m in rewritten] == [nn.Conv2d, nn.LeakyReLU, PixelShuffle]
    x = torch.randn(1, 2, 5, 6)
    with torch.no_grad():
        assert torch.allclose(rewritten(x), nn.functional.leaky_relu(layer(x), 0.1), atol=1e-5)


def test_output_size_other_than_stride_times_input_is_refused():
    with pytest.raises(ValueError):
        subpixel_conv(nn.ConvTranspose2d(2, 2, 3, 2, 1))


def test_deploy_form_has_no_transposed_convolutions_and_the_same_output():
    torch.manual_seed(0)
    model = IResNet("eighth").eval()
    deployed = deploy_form(model)
    assert not any(isinstance(m, nn.ConvTranspose2d) for m in deployed.modules())
    assert any(isinstance(m, nn.ConvTranspose2d) for m in model.modules())  # a copy
    left = torch.rand(1, 3, 128, 192) * 255
    right = torch.roll(left, -6, dims=3)
    with torch.no_grad():
        expected = model.disparity(left, right, 2)
        actual = deployed.disparity(left, right, 2)
    assert torch.allclose(actual, expected, atol=1e-4)
