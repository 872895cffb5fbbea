import json
import subprocess
import sys

import pytest
import torch

from export.model import PRESETS, IResNet, count_parameters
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
    """One DRS-net module; the second pass is that module applied to the first's output."""
    from export.model import DRSNet

    torch.manual_seed(0)
    model = IResNet("eighth").eval()
    assert sum(isinstance(m, DRSNet) for m in model.modules()) == 1
    left = torch.rand(1, 3, 64, 128) * 255
    right = torch.roll(left, -4, dims=3)
    with torch.no_grad():
        out = model(left, right, iterations=3)
        stem = model.stem(model.normalise(left), model.normalise(right))
        for first, second in zip(out["refined"], out["refined"][1:]):
            again = model.drs_net(stem, first[0])
            assert torch.allclose(again[0], second[0], atol=1e-5)
        assert not torch.allclose(out["refined"][0][0], out["refined"][1][0])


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


