import subprocess
import sys

import pytest
import torch
from torch import nn

from export.model import IResNet, count_parameters
from export.train import load_matching
from export.widen import split_inputs, tile_outputs, widen, wiring
from tests.conftest import REPO


def test_tile_outputs_repeats_the_filters_in_order():
    weight = torch.tensor([[1.0], [2.0]])
    assert tile_outputs(weight, 2, 0).tolist() == [[1.0], [2.0], [1.0], [2.0]]


def test_split_inputs_halves_each_weight_over_its_copies():
    weight = torch.tensor([[2.0, 4.0]])
    generator = torch.Generator().manual_seed(0)
    assert split_inputs(weight, 2, 1, 0.0, generator).tolist() == [[1.0, 2.0, 1.0, 2.0]]
    noisy = split_inputs(weight, 3, 1, 0.5, generator)
    assert noisy.shape == (1, 6)
    assert not torch.allclose(noisy[:, :2], noisy[:, 2:4])  # the copies differ...
    assert torch.allclose(noisy[:, :2] + noisy[:, 2:4] + noisy[:, 4:], weight)  # ...and sum up


def outputs(model: IResNet, left: torch.Tensor, right: torch.Tensor) -> list[torch.Tensor]:
    with torch.no_grad():
        out = model.eval()(left, right, iterations=2)
    return out["initial"] + [d for scales in out["refined"] for d in scales]


@pytest.mark.parametrize("narrow_preset, wide_preset",
                         [("eighth", "quarter"), ("eighth", "eighth-drs-half")])
def test_the_widened_model_computes_the_same_disparities(narrow_preset, wide_preset):
    torch.manual_seed(0)
    narrow = IResNet(narrow_preset)
    wide = widen(narrow, wide_preset)
    assert count_parameters(wide)["total"] == count_parameters(IResNet(wide_preset))["total"]
    assert count_parameters(wide)["total"] > count_parameters(narrow)["total"]
    left = torch.rand(1, 3, 128, 192) * 255
    right = torch.roll(left, -6, dims=3)
    for a, b, fresh in zip(outputs(narrow, left, right), outputs(wide, left, right),
                           outputs(IResNet(wide_preset), left, right)):
        assert (a - b).abs().max() < 1e-4
        assert (a - fresh).abs().max() > 1e-2  # a wide model of its own computes otherwise


def test_the_split_noise_lets_the_copies_learn_apart():
    torch.manual_seed(0)
    narrow = IResNet("eighth")
    left = torch.rand(1, 3, 64, 128) * 255
    right = torch.roll(left, -4, dims=3)
    target = torch.full((1, 1, 64, 128), 4.0)
    spread = {}
    for noise in (0.0, 0.2):
        wide = widen(narrow, "quarter", noise=noise)
        optimizer = torch.optim.SGD(wide.parameters(), lr=1e-3)
        loss = (wide(left, right, 1)["refined"][0][0] - target).abs().mean()
        loss.backward()
        optimizer.step()
        filters = wide.stem.conv1[0].weight  # 16 = the eighth's 8 filters, twice
        spread[noise] = float((filters[:8] - filters[8:]).abs().max())
    assert spread[0.0] == 0.0  # an even split: the copies get equal gradients forever
    assert spread[0.2] > 1e-6


def test_narrowing_and_a_changed_model_are_refused():
    with pytest.raises(ValueError, match="not a multiple"):
        widen(IResNet("quarter"), "eighth")
    changed = IResNet("eighth")
    changed.drs_net.r_extra = nn.Conv2d(1, 1, 1)
    with pytest.raises(ValueError, match=r"missing \['drs_net.r_extra'\]"):
        wiring(changed)


def test_the_command_writes_a_checkpoint_that_train_init_loads_whole(tmp_path):
    torch.manual_seed(0)
    narrow = IResNet("eighth")
    source = tmp_path / "eighth.pt"
    torch.save({"model": narrow.state_dict(), "recipe": {"preset": "eighth"}, "step": 7}, source)
    out = tmp_path / "quarter.pt"
    subprocess.run([sys.executable, "-m", "export.widen", str(source), "--preset", "quarter",
                    "--out", str(out)], check=True, cwd=REPO, capture_output=True)
    checkpoint = torch.load(out, map_location="cpu", weights_only=False)
    assert checkpoint["recipe"]["preset"] == "quarter"
    assert checkpoint["widened_from"]["preset"] == "eighth"
    assert load_matching(IResNet("quarter"), checkpoint["model"]) == []
