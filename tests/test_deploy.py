"""The deployment rewrites are the same function as the trained network."""
import pytest
import torch
import torch.nn as nn

from export.deploy import (InferenceStem, PixelShuffle, conv_share, inference_form, phase_taps,
                           subpixel_conv, subpixel_form)
from export.model import PRESETS
from export.ops import correlation_1d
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


def test_subpixel_form_has_no_transposed_convolutions_and_the_same_output():
    torch.manual_seed(0)
    model = IResNet("eighth").eval()
    deployed = subpixel_form(model)
    assert not any(isinstance(m, nn.ConvTranspose2d) for m in deployed.modules())
    assert any(isinstance(m, nn.ConvTranspose2d) for m in model.modules())  # a copy
    left = torch.rand(1, 3, 128, 192) * 255
    right = torch.roll(left, -6, dims=3)
    with torch.no_grad():
        expected = model.disparity(left, right, 2)
        actual = deployed.disparity(left, right, 2)
    assert torch.allclose(actual, expected, atol=1e-4)


@pytest.mark.parametrize("stride", [1, 2])
def test_shares_of_a_convolution_sum_to_the_convolution_of_the_concatenation(stride):
    torch.manual_seed(stride)
    layer = torch.nn.Conv2d(7, 5, 3, stride, padding=1)
    parts = [torch.randn(2, 3, 9, 12), torch.randn(2, 1, 9, 12), torch.randn(2, 3, 9, 12)]
    with torch.no_grad():
        shares = (conv_share(layer, parts[0], 0, True) + conv_share(layer, parts[1], 3, False)
                  + conv_share(layer, parts[2], 4, False))
        assert torch.allclose(shares, layer(torch.cat(parts, dim=1)), atol=1e-5)


def test_conv_share_by_hand():
    layer = torch.nn.Conv2d(2, 1, 1)
    with torch.no_grad():
        layer.weight.copy_(torch.tensor([2.0, 3.0]).view(1, 2, 1, 1))
        layer.bias.fill_(10.0)
        part = torch.full((1, 1, 1, 1), 4.0)
        assert conv_share(layer, part, 1, False).item() == 12.0  # 3 * 4
        assert conv_share(layer, part, 0, True).item() == 18.0  # 2 * 4 + 10


def test_iteration_invariants_are_the_shares_of_up_12a_and_r_corr():
    torch.manual_seed(0)
    model = inference_form(IResNet("eighth").eval())
    drs = model.drs_net
    left, right = torch.rand(1, 3, 64, 128) * 255, torch.rand(1, 3, 64, 128) * 255
    with torch.no_grad():
        stem = model.stem(model.normalise(left), model.normalise(right))
        r_conv0_share, r_corr_share = drs.invariants(stem)
        r_corr = correlation_1d(drs.c_conv1(stem["conv1a"]), drs.c_conv1(stem["conv1b"]),
                                drs.refine_corr_range)
        own = torch.rand(1, drs.r_conv1[0].out_channels, 32, 64)
        layer = drs.r_conv1_1[0]
        split = r_corr_share + conv_share(layer, own, r_corr.shape[1], False)
        assert torch.allclose(split, layer(torch.cat((r_corr, own), dim=1)), atol=1e-5)
        rest = torch.rand(1, 5, 64, 128)  # disparity / unit and the reconstruction error
        layer = drs.r_conv0[0]
        split = r_conv0_share + conv_share(layer, rest, stem["up_12a"].shape[1], False)
        assert torch.allclose(split, layer(torch.cat((stem["up_12a"], rest), dim=1)), atol=1e-5)


def test_stem_fusion_equals_the_1x1_convolution_of_concat_up_1_up_2():
    torch.manual_seed(0)
    stem = InferenceStem(PRESETS["eighth"]).eval()
    image = torch.rand(1, 3, 64, 128) - 0.5
    with torch.no_grad():
        conv1, conv2, fused = stem.side(image, stem.up_12b)
        expected = stem.up_12b(torch.cat((stem.up_1(conv1), stem.up_2(conv2)), dim=1))
    assert torch.allclose(fused, expected, atol=1e-5)


@pytest.mark.parametrize("preset", ["eighth", "eighth-drs-half", "quarter"])
def test_the_inference_form_computes_the_training_form(preset):
    """Every output, every scale, every refinement, within 1e-4 px; in training mode too."""
    torch.manual_seed(1)
    model = IResNet(preset)
    with torch.no_grad():  # a trained-looking model: not the initial, partly-zero weights
        for parameter in model.parameters():
            parameter.add_(0.02 * torch.randn_like(parameter))
    left = torch.rand(1, 3, 128, 192) * 255
    right = torch.roll(left, -6, dims=3)
    for mode in ("eval", "train"):
        getattr(model, mode)()
        fast = inference_form(model)
        assert fast.training == model.training
        with torch.no_grad():
            expected, actual = model(left, right, 3), fast(left, right, 3)
        pairs = list(zip(expected["initial"], actual["initial"]))
        pairs += [pair for e, a in zip(expected["refined"], actual["refined"])
                  for pair in zip(e, a)]
        assert len(pairs) == 7 + 3 * 3
        for e, a in pairs:
            assert e.shape == a.shape and torch.allclose(e, a, atol=1e-4), (mode, e.shape)


def test_the_inference_form_keeps_the_state_dict_keys():
    model = IResNet("eighth")
    fast = inference_form(model)
    plain_keys = set(model.state_dict())
    before_subpixel = set(fast.state_dict())  # the sub-pixel rewrite renames the deconvs only
    renamed = {k for k in plain_keys - before_subpixel}
    assert renamed and all(any(part in k for part in ("up_1", "up_2", "uconv", "up_disp",
                                                      "up_res")) for k in renamed)
    from export.deploy import InferenceIResNet
    loaded = InferenceIResNet("eighth")
    loaded.load_state_dict(model.state_dict())  # strict: the same keys


def test_the_inference_form_computes_a_masked_refiner_s_training_form():
    from export.model import SgbmRefiner

    torch.manual_seed(2)
    model = SgbmRefiner("fused-refiner-eighth").eval()  # SGBM's mask is its last input
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.add_(0.02 * torch.randn_like(parameter))
    left = torch.rand(1, 3, 64, 128) * 255
    right = torch.roll(left, -6, dims=3)
    initial = 6 + torch.rand(1, 1, 64, 128)
    kept = (torch.rand(1, 1, 64, 128) > 0.3).float()
    with torch.no_grad():
        expected = model(left, right, initial, kept, 2)["refined"]
        actual = inference_form(model)(left, right, initial, kept, 2)["refined"]
    for e, a in zip([t for step in expected for t in step], [t for step in actual for t in step]):
        assert e.shape == a.shape and torch.allclose(e, a, atol=1e-4)


def test_a_transposed_convolution_with_a_non_square_kernel_is_refused():
    with pytest.raises(ValueError, match="not exactly stride x input"):
        subpixel_conv(nn.ConvTranspose2d(2, 2, (4, 2), 2, 1))


def test_the_inference_form_runs_the_training_form_s_default_refinements():
    torch.manual_seed(3)
    model = IResNet("eighth").eval()
    left = torch.rand(1, 3, 64, 128) * 255
    with torch.no_grad():
        assert len(inference_form(model)(left, left)["refined"]) == \
            len(model(left, left)["refined"]) == 1
