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


@pytest.mark.parametrize("preset", ["half", "quarter", "eighth"])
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
