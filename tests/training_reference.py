"""The training step's reference: two steps of export.train's own code path (the data
stream, the model, the loss, the optimiser) in float64 from a fixed seed, summed up per
parameter, and the data stream's first scenes of each kind we render, summed up per array,
for tests/test_training_step.py.

    python -m tests.training_reference     # writes tests/golden/training_steps.json and
                                           # tests/golden/data_stream.json

Run it only when a change to the losses, the model or the data path is meant (the test
says so when it fails); the commit that changes them then carries the new reference.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).resolve().parent / "golden" / "training_steps.json"
DATA_REFERENCE = Path(__file__).resolve().parent / "golden" / "data_stream.json"
CROP_HW = (64, 128)
BATCH = 2
STEPS = 2
# the rendered kinds of the data stream and how many of each: enough that every texture kind,
# silhouette kind and photometric difference is drawn
DATA_SOURCES = ("synthetic", "photos")
DATA_SCENES = 24


def fingerprint(tensor) -> list[float]:
    """[sum, sum of squares, dot with a fixed random sign pattern] of a gradient: any change
    to it moves at least one of the three."""
    return values_fingerprint(tensor.detach().double().flatten().numpy())


def values_fingerprint(values: np.ndarray) -> list[float]:
    """fingerprint of a flat float64 array."""
    signs = np.random.default_rng(values.size).choice([-1.0, 1.0], values.size)
    return [float(values.sum()), float((values * values).sum()), float(values @ signs)]


def array_fingerprint(array: np.ndarray) -> list[float]:
    """fingerprint of an array, its NaNs counted and read as -1."""
    values = np.asarray(array, np.float64).ravel()
    invalid = np.isnan(values)
    return [float(invalid.sum())] + values_fingerprint(np.where(invalid, -1.0, values))


def data_stream() -> dict:
    """{source: [{'left', 'right', 'disparity_px': fingerprint}, ...]}: the first DATA_SCENES
    items export.train draws from each rendered source (augmentation included), at CROP_HW."""
    from export.data.sources import MixedStereo, parse_source
    from export.recipe import Recipe

    seed = Recipe().seed
    out = {}
    for source in DATA_SOURCES:
        dataset = MixedStereo([parse_source(source)], CROP_HW, seed)
        samples = (dataset.sample(index) for index in range(DATA_SCENES))
        out[source] = [{name: array_fingerprint(getattr(sample, name))
                        for name in ("left", "right", "disparity_px")} for sample in samples]
    return out


def training_steps() -> dict:
    """{'losses': [...], 'parts': [...], 'gradients': [{name: fingerprint}, ...]} of STEPS
    steps of export.train on a fixed batch of its synthetic data stream, in float64."""
    import torch
    from torch.utils.data import default_collate

    from export.data.sources import MixedStereo, parse_source
    from export.model import IResNet
    from export.recipe import Recipe
    from export.train import make_optimizer, training_loss

    recipe = Recipe(preset="eighth", data=["synthetic"], crop=CROP_HW, batch=BATCH,
                    curriculum_steps=1)
    dataset = MixedStereo([parse_source(s) for s in recipe.data], recipe.crop, recipe.seed)
    batch = {k: v.double() for k, v in default_collate([dataset[i] for i in range(BATCH)]).items()}
    torch.manual_seed(recipe.seed)
    model = IResNet(recipe.preset).double().train()
    optimizer = make_optimizer(model, recipe)
    result = {"losses": [], "parts": [], "gradients": []}
    for step in range(STEPS):
        loss, parts = training_loss(model, batch, torch.device("cpu"), recipe, step)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        result["losses"].append(float(loss.detach()))
        result["parts"].append({k: float(v) for k, v in parts.items()})
        result["gradients"].append({name: fingerprint(p.grad)
                                    for name, p in model.named_parameters()
                                    if p.grad is not None})
        optimizer.step()
    return result


def main() -> None:
    REFERENCE.write_text(json.dumps(training_steps(), indent=1) + "\n")
    DATA_REFERENCE.write_text(json.dumps(data_stream(), indent=1) + "\n")
    print(REFERENCE, DATA_REFERENCE)


if __name__ == "__main__":
    main()
