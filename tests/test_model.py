import json
import subprocess
import sys

import pytest
import torch

from export.model import PRESETS, IResNet, conv_share, count_parameters
from export.ops import correlation_1d
from tests.conftest import REPO


def test_paper_parameter_counts_match_the_paper():
    out = subprocess.run([sys.executable, "-m", "export.model", "--preset", "paper", "--json"],
                         capture_output=True, text=True, check=True, cwd=REPO)
    counts = json.loads(out.stdout)
    assert abs(counts["des_net"] - 42.76e6) / 42.76e6 < 0.0005
    assert abs(counts["total"] - 43.35e6) / 43.35e6 < 0.0005


def test_narrow_presets_shrink_with_width():
    totals = [count_parameters(IResNet(p))["total"] for p in ("half", "quarter", "eighth")]
    assert totals[0] > totals[1] > totals[2]
    # Correlation ranges are fixed: the conv3 input keeps its 81 correlation channels.
    assert IResNet("eighth").des_net.conv3[0].in_channels == 81 + PRESETS["eighth"].channels(64)


def test_a_wider_drs_net_keeps_the_stem_and_des_net_and_reads_the_stem_widths():
    narrow, wide = IResNet("eighth"), IResNet("eighth-drs-half")
    assert count_parameters(wide)["des_net"] == count_parameters(narrow)["des_net"]
    # DRS-net layers at half the paper's width: r_conv0 has 32 / 2 = 16 outputs, fed by the
    # eighth stem's features (2 x 4 channels of up_12a and its reconstruction error + 1).
    assert wide.drs_net.r_conv0[0].out_channels == 16
    assert wide.drs_net.r_conv0[0].in_channels == 2 * 4 + 1
    assert wide.drs_net.c_conv1[0].in_channels == 8  # the stem's conv1a
    assert wide.drs_net.r_conv2[0].out_channels == 64


@pytest.mark.parametrize("preset", ["half", "quarter", "eighth", "eighth-drs-half"])
def test_every_scale_has_the_input_size_over_its_stride(preset):
    model = IResNet(preset).eval()
    left = torch.rand(1, 3, 128, 192) * 255
    with torch.no_grad():
        out = model(left, left.clone(), iterations=2)
    for scale, disparity in enumerate(out["initial"]):
        assert disparity.shape == (1, 1, 128 // 2 ** scale, 192 // 2 ** scale)
    assert len(out["refined"]) == 2
    for iteration in out["refined"]:
        for scale, disparity in enumerate(iteration):
            assert disparity.shape == (1, 1, 128 // 2 ** scale, 192 // 2 ** scale)
    assert (out["refined"][-1][0] >= 0).all()


def test_drs_weights_are_shared_across_iterations():
    model = IResNet("eighth")
    before = count_parameters(model)["total"]
    with torch.no_grad():
        model(torch.rand(1, 3, 64, 64) * 255, torch.rand(1, 3, 64, 64) * 255, iterations=3)
    assert count_parameters(model)["total"] == before


def has_leaky(module):
    return isinstance(module, torch.nn.Sequential) and isinstance(module[-1], torch.nn.LeakyReLU) \
        and module[-1].negative_slope == 0.1


def test_activations_sit_where_the_layer_table_puts_them():
    model = IResNet("eighth")
    stem, des, drs = model.stem, model.des_net, model.drs_net
    for layer in (stem.conv1, stem.conv2, stem.up_1, stem.up_2, stem.up_12a, stem.up_12b,
                  des.conv_redir, des.conv3, des.conv3_1, des.conv6_1, *des.uconv,
                  drs.c_conv1, drs.r_conv0, drs.r_conv1, drs.r_conv1_1, drs.r_conv2,
                  drs.r_conv2_1, drs.r_uconv1, drs.r_uconv0):
        assert has_leaky(layer)
    for layer in (*des.iconv, *des.disp, des.disp6, drs.r_iconv1, drs.r_iconv0, drs.r_res2,
                  drs.r_res1, drs.r_res0, *des.up_disp, drs.up_res2, drs.up_res1):
        assert isinstance(layer, (torch.nn.Conv2d, torch.nn.ConvTranspose2d))
    assert des.conv3[0].kernel_size == (5, 5) and des.conv3[0].stride == (2, 2)
    assert all(u[0].bias is None for u in des.uconv)  # decoder deconvs have no bias
    assert all(u.bias is None and u.weight.shape == (1, 1, 4, 4) for u in des.up_disp)
    # The final 1x1 fusion is the only part of the stem with separate weights per side.
    assert stem.up_12a[0].weight.data_ptr() != stem.up_12b[0].weight.data_ptr()


def test_left_and_right_share_the_stem_but_not_the_fusion():
    torch.manual_seed(0)
    model = IResNet("eighth").eval()
    image = torch.rand(1, 3, 64, 64) * 255
    with torch.no_grad():
        stem = model.stem(model.normalise(image), model.normalise(image))
    assert torch.equal(stem["conv2a"], stem["conv2b"]) and torch.equal(stem["conv1a"], stem["conv1b"])
    assert not torch.equal(stem["up_12a"], stem["up_12b"])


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
    model = IResNet("eighth").eval()
    drs = model.drs_net
    left, right = torch.rand(1, 3, 64, 128) * 255, torch.rand(1, 3, 64, 128) * 255
    with torch.no_grad():
        stem = model.stem(model.normalise(left), model.normalise(right))
        r_conv0_share, r_corr_share = drs.iteration_invariants(stem)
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
    stem = IResNet("eighth").eval().stem
    image = torch.rand(1, 3, 64, 128) - 0.5
    with torch.no_grad():
        conv1, conv2, fused = stem.side(image, stem.up_12b)
        expected = stem.up_12b(torch.cat((stem.up_1(conv1), stem.up_2(conv2)), dim=1))
    assert torch.allclose(fused, expected, atol=1e-5)

