import math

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
