"""Photometric training on pairs without ground truth: the loss terms and the source."""
import cv2
import numpy as np
import pytest
import torch

from export.data.sources import parse_source, make_source
from export.data.synthetic import SceneConfig, render_scene
from export.losses import (edge_aware_smoothness, photometric_error, self_supervised_loss,
                           ssim_distance)
from export.train import train


def nchw(image):
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None]


def test_ssim_distance_is_zero_for_identical_images_and_grows_with_noise():
    image = torch.rand(1, 3, 16, 16)
    assert ssim_distance(image, image).abs().max() < 1e-5
    noisy = (image + 0.2 * torch.randn_like(image)).clamp(0, 1)
    assert ssim_distance(image, noisy).mean() > 0.05


def test_photometric_error_is_lowest_at_the_true_disparity():
    scene = render_scene(3, SceneConfig(height=64, width=160))
    left, right = nchw(scene.left), nchw(scene.right)
    truth = torch.from_numpy(np.nan_to_num(scene.disparity_px))[None, None]
    errors = []
    for offset in (-3.0, 0.0, 3.0):
        error, inside = photometric_error(left, right, truth + offset)
        errors.append(float(error[inside & torch.from_numpy(scene.non_occluded)].mean()))
    assert errors[1] < errors[0] and errors[1] < errors[2]


def test_photometric_gradient_reaches_the_disparity():
    left = torch.rand(1, 3, 8, 32) * 255
    disparity = torch.full((1, 1, 8, 32), 4.5, requires_grad=True)
    error, inside = photometric_error(left, torch.roll(left, -4, dims=3), disparity)
    error[inside].mean().backward()
    assert disparity.grad is not None and disparity.grad.abs().sum() > 0


def test_smoothness_is_zero_for_a_constant_map_and_positive_otherwise():
    left = torch.rand(1, 3, 8, 8) * 255
    assert edge_aware_smoothness(torch.full((1, 1, 8, 8), 7.0), left) == 0
    assert edge_aware_smoothness(torch.rand(1, 1, 8, 8) * 10, left) > 0


def test_self_supervised_loss_only_counts_flagged_samples():
    left = torch.rand(2, 3, 8, 16) * 255
    outputs = {"initial": [torch.rand(2, 1, 8, 16, requires_grad=True)], "refined": []}
    none = self_supervised_loss(outputs, left, left, torch.tensor([False, False]))
    assert none.item() == 0
    one = self_supervised_loss(outputs, left, left, torch.tensor([True, False]))
    one.backward()
    grad = outputs["initial"][0].grad
    assert one.item() > 0 and grad[0].abs().sum() > 0 and grad[1].abs().sum() == 0


def write_pairs(folder, count=2):
    rng = np.random.default_rng(0)
    for index in range(count):
        left = rng.integers(0, 255, (96, 200), dtype=np.uint8)
        cv2.imwrite(str(folder / f"p{index}_left.png"), left)
        cv2.imwrite(str(folder / f"p{index}_right.png"), np.roll(left, -3, axis=1))


def test_unlabelled_source_gives_crops_without_ground_truth(tmp_path):
    write_pairs(tmp_path)
    source = make_source(parse_source(f"unlabelled:{tmp_path}"), (64, 128))
    sample = source.sample(np.random.default_rng(1))
    assert sample.left.shape == sample.right.shape == (64, 128, 3)
    assert np.isnan(sample.disparity_px).all()
    with pytest.raises(ValueError):
        parse_source("unlabelled")  # needs a folder


def test_training_on_unlabelled_pairs_adds_the_photometric_loss(tmp_path):
    import csv

    write_pairs(tmp_path)
    first_losses = {}
    for weight in ("0", "5"):
        run = tmp_path / f"run{weight}.pt"
        state = train(["--preset", "eighth", "--crop", "64", "128", "--batch", "4",
                       "--workers", "0", "--val-count", "2", "--no-progress", "--seed", "2",
                       "--steps", "1", "--val-every", "100", "--data", "synthetic@1",
                       f"unlabelled:{tmp_path}@1", "--photometric-weight", weight,
                       "--checkpoint", str(run)])
        assert state["step"] == 1
        assert torch.load(run, weights_only=False)["recipe"]["photometric_weight"] == float(weight)
        with open(run.with_suffix(".csv")) as handle:
            first_losses[weight] = float(next(csv.DictReader(handle))["loss"])
    # Same seed, weights and batch: the difference is the photometric term alone.
    assert first_losses["5"] > first_losses["0"] > 0
