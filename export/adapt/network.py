"""The model being adapted: loaded from a checkpoint, given a refiner's inputs, and run on a
pair of any size."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from export.adapt.recipe import AdaptError, AdaptPair
from stereo_cli.errors import one_line


def load_start(path: Path):
    """(model in train mode, its checkpoint dict) of --from / --resume; AdaptError when the
    file is no checkpoint of ours."""
    import torch

    from export.model import PRESETS, build_model

    if not path.is_file():
        raise AdaptError(f"{path}: no such checkpoint")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
        preset = checkpoint["recipe"]["preset"]
        if preset not in PRESETS:
            raise KeyError(preset)
        model = build_model(preset)
        model.load_state_dict(checkpoint["model"])
    except Exception as error:  # noqa: BLE001 - a foreign file fails in a dozen ways
        raise AdaptError(f"{path}: not a checkpoint of export.train ({one_line(error)})") \
            from None
    return model, checkpoint


def is_refiner(model) -> bool:
    from export.model import SgbmRefiner
    return isinstance(model, SgbmRefiner)


@functools.lru_cache(maxsize=None)
def fused_method():
    """sgbm-fused over the shipped network, loaded once (the fused refiner's initialiser, as
    the refiner was trained on it)."""
    from stereo_cli.methods import refiner_initialiser
    from stereo_cli.network.session import StereoModel

    return refiner_initialiser(StereoModel(runtime="onnxruntime"))


def refiner_inputs(model, left: np.ndarray, right: np.ndarray) -> dict:
    """A refiner's initial estimate and mask of the pair (H, W, 3), as `--method
    sgbm-refined` makes them (its initialiser's), (H, W) float32."""
    import torch

    from export.data.classical import classical_tensors

    fused = fused_method() if model.preset.initialiser == "sgbm-fused" else None
    tensors = classical_tensors(torch.from_numpy(np.ascontiguousarray(left)).permute(2, 0, 1),
                                torch.from_numpy(np.ascontiguousarray(right)).permute(2, 0, 1),
                                fused)
    return {name: tensor[0].numpy() for name, tensor in tensors.items()}


def with_refiner_inputs(model, pair: AdaptPair) -> None:
    """The pair's refiner inputs, and those of the mirrored pair (for the right view's
    estimate), computed once."""
    pair.extra = refiner_inputs(model, pair.left, pair.right)
    pair.mirrored_extra = refiner_inputs(model, pair.right[:, ::-1], pair.left[:, ::-1])


def padded_forward(model, left, right, extra: dict, iterations: int):
    """The model on (N, C, H, W) tensors of any size (padded to its multiple, cropped back):
    outputs as model.forward gives them, each map cropped to (H, W)."""
    from export.model import refiner_size_multiple
    from export.onnx_export import padded

    multiple = refiner_size_multiple(model.preset) if is_refiner(model) else 64
    height, width = left.shape[2:]
    inputs = [padded(t, multiple) for t in (left, right, *extra.values())]
    outputs = model(*inputs, iterations)

    def crop(maps):
        return [m[:, :, :height // (2 ** s), :width // (2 ** s)] for s, m in enumerate(maps)]
    return {"initial": crop(outputs["initial"]),
            "refined": [crop(scales) for scales in outputs["refined"]]}


def estimate(model, pair: AdaptPair, iterations: int, mirrored: bool = False) -> np.ndarray:
    """The model's disparity of the pair (H, W) float32 px (eval mode, no gradients); with
    `mirrored`, the right view's (the mirrored right image matched to the mirrored left)."""
    import torch

    from export.model import final_disparity

    def tensor(image):
        image = image[:, :, None] if image.ndim == 2 else image
        return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float()
    if mirrored:
        left, right, extra = pair.right[:, ::-1], pair.left[:, ::-1], pair.mirrored_extra
    else:
        left, right, extra = pair.left, pair.right, pair.extra
    extra = {name: tensor(value) for name, value in extra.items()}
    was_training = model.training
    model.eval()
    with torch.no_grad():
        outputs = padded_forward(model, tensor(left), tensor(right), extra, iterations)
    model.train(was_training)
    result = final_disparity(outputs)[0, 0].numpy()
    return np.ascontiguousarray(result[:, ::-1] if mirrored else result).astype(np.float32)
