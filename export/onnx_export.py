"""Export a checkpoint to ONNX graphs with the refinement unrolled 1, 2 and 3 times.

    python -m export.onnx_export --checkpoint models/iresnet-eighth.pt --out-dir models
    python -m export.onnx_export --checkpoint models/sgbm-refiner-eighth.pt --out-dir models

Each iResNet graph takes `left`, `right`: (N, 3, H, W) float32 RGB in 0..255 (dynamic N, H, W;
any H, W >= 16) and returns `disparity`: (N, 1, H, W) float32 px >= 0.  An SGBM refiner's
(`sgbm-refiner-*-iN.onnx`, for `--method sgbm-refined`) also takes `initial` and `kept`
(N, 1, H, W): SGBM's filled disparity and its left-right mask.  Normalisation, padding
and cropping back all happen inside the graph; metadata_props say which method a graph
serves and what it needs as its initial estimate.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from export.deploy import inference_form
from export.model import (SIZE_MULTIPLE, IResNet, SgbmRefiner, build_model, final_disparity,
                          refiner_size_multiple)
from export.onnx_stamp import stamped
from export.ops import downsample_disparity, warp_right_to_left
from stereo_cli.network.graph_versions import GRAPH_OPSET

OPSET = GRAPH_OPSET
INPUT_CONVENTION = ("left, right: (N, 3, H, W) float32 RGB 0..255, rectified, H, W >= 16; "
                    "disparity: (N, 1, H, W) float32, pixels of the input, >= 0")
REFINER_INPUT_CONVENTION = INPUT_CONVENTION + (
    "; initial: (N, 1, H, W) float32 px, SGBM's disparity with its holes filled from the "
    "background (stereo_cli.methods.classical.classical_estimate); kept: (N, 1, H, W) "
    "float32, 1 where SGBM's left-right check kept a match, else 0")
REFINER_INPUTS = ["left", "right", "initial", "kept"]


def padded(tensor: torch.Tensor, multiple: int) -> torch.Tensor:
    """`tensor` (N, C, H, W) padded right and bottom with edge values to multiples of
    `multiple`."""
    height, width = tensor.shape[2], tensor.shape[3]
    pad_h = (multiple - height % multiple) % multiple
    pad_w = (multiple - width % multiple) % multiple
    return F.pad(tensor, (0, pad_w, 0, pad_h), mode="replicate")


# What a graph gives beside its disparity, per pixel of the input: output `signals`
# (N, 3, H, W), its channels in this order (stereo_cli.confidence reads them by name).
SIGNALS = ("refinement_change_px", "feature_error", "correlation")
SIGNALS_CONVENTION = (
    "signals: (N, 3, H, W) float32: refinement_change_px = |the last refinement's output - "
    "its input| px; feature_error = mean over channels of |left features - right features "
    "warped by the disparity| (DRS-net's reconstruction error at the final estimate); "
    "correlation = the cosine of DRS-net's 1/2-scale left and warped right features at it")


def confidence_signals(model: nn.Module, outputs: dict) -> torch.Tensor:
    """The feature-constancy signals at the final estimate (SIGNALS), from what the network
    computed for it (`outputs` of its forward, stem included): (N, 3, H, W)."""
    stem, refined = outputs["stem"], outputs["refined"]
    final = final_disparity(outputs)
    before = refined[-2][0] if len(refined) > 1 else torch.clamp(outputs["initial"][0], min=0.0)
    feature_error = torch.abs(stem["up_12a"] - warp_right_to_left(stem["up_12b"], final))
    half_left = model.drs_net.c_conv1(stem["conv1a"])
    half_right = warp_right_to_left(model.drs_net.c_conv1(stem["conv1b"]),
                                    downsample_disparity(final, 2) / 2)
    cosine = (half_left * half_right).sum(1, keepdim=True) / torch.sqrt(
        (half_left ** 2).sum(1, keepdim=True) * (half_right ** 2).sum(1, keepdim=True) + 1e-6)
    correlation = F.interpolate(cosine, size=final.shape[2:], mode="bilinear",
                                align_corners=False)
    return torch.cat((torch.abs(final - before), feature_error.mean(1, keepdim=True),
                      correlation), dim=1)


class PaddedIResNet(nn.Module):
    """iResNet for any input size: pad right/bottom (edge values) to a multiple of 64, run
    `iterations` refinements, crop back to the input size; with `signals`, the output is
    (disparity, confidence_signals)."""

    def __init__(self, model: IResNet, iterations: int, signals: bool = False):
        super().__init__()
        self.model, self.iterations, self.signals = model, iterations, signals

    def forward(self, left: torch.Tensor, right: torch.Tensor):
        height, width = left.shape[2], left.shape[3]
        outputs = self.model(padded(left, SIZE_MULTIPLE), padded(right, SIZE_MULTIPLE),
                             self.iterations)
        return cropped(self.model, outputs, self.signals, height, width)


class PaddedRefiner(nn.Module):
    """An SGBM refiner for any input size: its four inputs padded (edge values) to a multiple
    of refiner_size_multiple, `iterations` refinements, the result cropped back (with
    `signals`, as PaddedIResNet's)."""

    def __init__(self, model: SgbmRefiner, iterations: int, signals: bool = False):
        super().__init__()
        self.model, self.iterations, self.signals = model, iterations, signals

    def forward(self, left: torch.Tensor, right: torch.Tensor, initial: torch.Tensor,
                kept: torch.Tensor):
        height, width = left.shape[2], left.shape[3]
        multiple = refiner_size_multiple(self.model.preset)
        inputs = [padded(t, multiple) for t in (left, right, initial, kept)]
        outputs = self.model(*inputs, self.iterations)
        return cropped(self.model, outputs, self.signals, height, width)


def cropped(model: nn.Module, outputs: dict, signals: bool, height: int, width: int):
    """The final disparity (and with `signals`, confidence_signals) cropped to height x width."""
    disparity = final_disparity(outputs)[:, :, :height, :width]
    if not signals:
        return disparity
    return disparity, confidence_signals(model, outputs)[:, :, :height, :width]


def graph_name(model: nn.Module, iterations: int) -> str:
    """iresnet-eighth-i2.onnx; sgbm-refiner-eighth-i2.onnx."""
    preset = model.preset.name
    return (f"{preset}" if isinstance(model, SgbmRefiner) else f"iresnet-{preset}") + \
        f"-i{iterations}.onnx"


def load_checkpoint(path: str | Path) -> tuple[nn.Module, dict]:
    """Model (IResNet or SgbmRefiner, eval mode) and the checkpoint's metadata (recipe, step,
    validation...)."""
    checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    model = build_model(checkpoint["recipe"]["preset"])
    model.load_state_dict(checkpoint["model"])
    model.eval()
    info = {k: v for k, v in checkpoint.items() if k not in ("model", "optimizer", "history")}
    return model, info


def graph_metadata(model: nn.Module, iterations: int, info: dict) -> dict[str, str]:
    """What the CLI shows a user about a graph (stored in ONNX metadata_props), and which
    method it serves with which initial estimate."""
    refiner = isinstance(model, SgbmRefiner)
    return {
        "stereo_disp.format": "1",
        "stereo_disp.network": ("the stem and DRS-net of iResNet over SGBM" if refiner else
                                "iResNet") + " (Liang et al., CVPR 2018)",
        "stereo_disp.method": "sgbm-refined" if refiner else "iresnet",
        "stereo_disp.initialiser": model.preset.initialiser,
        "stereo_disp.preset": model.preset.name,
        "stereo_disp.iterations": str(iterations),
        "stereo_disp.max_disparity_px": str(4 * model.preset.corr_range),
        "stereo_disp.min_size": "16",
        "stereo_disp.input": (REFINER_INPUT_CONVENTION if refiner else INPUT_CONVENTION) +
        "; " + SIGNALS_CONVENTION,
        "stereo_disp.signals": ",".join(SIGNALS),
        "stereo_disp.recipe": json.dumps(info.get("recipe", {})),
        "stereo_disp.steps": str(info.get("step", 0)),
        "stereo_disp.validation": json.dumps(info.get("validation")),
    }


def export_graph(model: nn.Module, iterations: int, path: str | Path, metadata: dict[str, str],
                 opset: int = OPSET) -> Path:
    """Write one graph of the deployment form (TorchScript exporter: the parity test decided,
    docs/architecture.md)."""
    import onnx

    path = Path(path)
    example = torch.rand(1, 3, 64, 128) * 255
    if isinstance(model, SgbmRefiner):
        wrapper = PaddedRefiner(inference_form(model), iterations, signals=True).eval()
        examples = (example, example.clone(), torch.rand(1, 1, 64, 128) * 20,
                    (torch.rand(1, 1, 64, 128) > 0.2).float())
        names = REFINER_INPUTS
    else:
        wrapper = PaddedIResNet(inference_form(model), iterations, signals=True).eval()
        examples, names = (example, example.clone()), ["left", "right"]
    temporary = path.with_suffix(".tmp.onnx")
    with torch.no_grad():
        torch.onnx.export(
            wrapper, examples, str(temporary), dynamo=False,
            opset_version=opset, input_names=names, output_names=["disparity", "signals"],
            dynamic_axes={name: {0: "batch", 2: "height", 3: "width"}
                          for name in (*names, "disparity", "signals")})
    graph = onnx.load(str(temporary))
    for key, value in metadata.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    graph.producer_name = "stereo-disp"
    if opset == GRAPH_OPSET:
        stamped(graph)
    onnx.checker.check_model(graph)
    onnx.save(graph, str(path))
    temporary.unlink()
    return path


def max_parity_error(model: IResNet, iterations: int, graph_path: str | Path,
                     height: int, width: int, seed: int = 0) -> float:
    """max |ORT - PyTorch| in px on a random pair of the given size (PyTorch: the trained
    form, so the deployment rewrites are checked too)."""
    import onnxruntime as ort

    generator = torch.Generator().manual_seed(seed)
    left = torch.rand(1, 3, height, width, generator=generator) * 255
    right = torch.roll(left, shifts=-8, dims=3)
    inputs = {"left": left, "right": right}
    if isinstance(model, SgbmRefiner):
        inputs["initial"] = 8 + torch.rand(1, 1, height, width, generator=generator)
        inputs["kept"] = (torch.rand(1, 1, height, width, generator=generator) > 0.2).float()
        wrapper = PaddedRefiner(model, iterations)
    else:
        wrapper = PaddedIResNet(model, iterations)
    with torch.no_grad():
        expected = wrapper(*inputs.values()).numpy()
    session = ort.InferenceSession(str(graph_path), providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]  # a refiner without the mask has no kept
    actual = session.run(None, {name: inputs[name].numpy() for name in names})[0]
    return float(np.abs(actual - expected).max())


def main() -> None:
    parser = argparse.ArgumentParser(description="Export iResNet or SGBM-refiner ONNX graphs "
                                                 "(i1, i2, i3).")
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--out-dir", default="models")
    parser.add_argument("--iterations", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--opset", type=int, default=OPSET)
    parser.add_argument("--check", action="store_true",
                        help="compare each graph with PyTorch at 375x1242, 100x203 and 64x64")
    args = parser.parse_args()
    model, info = load_checkpoint(args.checkpoint)
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for iterations in args.iterations:
        path = out_dir / graph_name(model, iterations)
        export_graph(model, iterations, path, graph_metadata(model, iterations, info),
                     args.opset)
        line = f"{path}  {path.stat().st_size / 1e6:.2f} MB"
        if args.check:
            errors = [max_parity_error(model, iterations, path, h, w)
                      for h, w in ((375, 1242), (100, 203), (64, 64))]
            line += "  max|ORT-torch| " + " ".join(f"{e:.2e}" for e in errors)
        print(line)


if __name__ == "__main__":
    main()
