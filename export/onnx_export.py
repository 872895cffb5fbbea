"""Export a checkpoint to ONNX graphs with the refinement unrolled 1, 2 and 3 times.

    python -m export.onnx_export --checkpoint models/iresnet-eighth.pt --out-dir models

Each graph takes `left`, `right`: (N, 3, H, W) float32 RGB in 0..255 (dynamic N, H, W; any
H, W >= 16) and returns `disparity`: (N, 1, H, W) float32 px >= 0.  Normalisation, padding to
a multiple of 64 and cropping back all happen inside the graph.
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
from export.model import SIZE_MULTIPLE, IResNet

OPSET = 17
INPUT_CONVENTION = ("left, right: (N, 3, H, W) float32 RGB 0..255, rectified, H, W >= 16; "
                    "disparity: (N, 1, H, W) float32, pixels of the input, >= 0")


class PaddedIResNet(nn.Module):
    """iResNet for any input size: pad right/bottom (edge values) to a multiple of 64, run
    `iterations` refinements, crop back to the input size."""

    def __init__(self, model: IResNet, iterations: int):
        super().__init__()
        self.model, self.iterations = model, iterations

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        height, width = left.shape[2], left.shape[3]
        pad_h = (SIZE_MULTIPLE - height % SIZE_MULTIPLE) % SIZE_MULTIPLE
        pad_w = (SIZE_MULTIPLE - width % SIZE_MULTIPLE) % SIZE_MULTIPLE
        left = F.pad(left, (0, pad_w, 0, pad_h), mode="replicate")
        right = F.pad(right, (0, pad_w, 0, pad_h), mode="replicate")
        disparity = self.model.disparity(left, right, self.iterations)
        return disparity[:, :, :height, :width]


def load_checkpoint(path: str | Path) -> tuple[IResNet, dict]:
    """Model (eval mode) and the checkpoint's metadata (recipe, step, validation...)."""
    checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    model = IResNet(checkpoint["recipe"]["preset"])
    model.load_state_dict(checkpoint["model"])
    model.eval()
    info = {k: v for k, v in checkpoint.items() if k not in ("model", "optimizer", "history")}
    return model, info


def graph_metadata(model: IResNet, iterations: int, info: dict) -> dict[str, str]:
    """What the CLI shows a user about a graph (stored in ONNX metadata_props)."""
    return {
        "stereo_disp.format": "1",
        "stereo_disp.network": "iResNet (Liang et al., CVPR 2018)",
        "stereo_disp.preset": model.preset.name,
        "stereo_disp.iterations": str(iterations),
        "stereo_disp.max_disparity_px": str(4 * model.preset.corr_range),
        "stereo_disp.min_size": "16",
        "stereo_disp.input": INPUT_CONVENTION,
        "stereo_disp.recipe": json.dumps(info.get("recipe", {})),
        "stereo_disp.steps": str(info.get("step", 0)),
        "stereo_disp.validation": json.dumps(info.get("validation")),
    }


def export_graph(model: IResNet, iterations: int, path: str | Path, metadata: dict[str, str],
                 opset: int = OPSET) -> Path:
    """Write one graph of the deployment form (TorchScript exporter: the parity test decided,
    docs/architecture.md)."""
    import onnx

    path = Path(path)
    wrapper = PaddedIResNet(inference_form(model), iterations).eval()
    example = torch.rand(1, 3, 64, 128) * 255
    temporary = path.with_suffix(".tmp.onnx")
    with torch.no_grad():
        torch.onnx.export(
            wrapper, (example, example.clone()), str(temporary), dynamo=False,
            opset_version=opset, input_names=["left", "right"], output_names=["disparity"],
            dynamic_axes={name: {0: "batch", 2: "height", 3: "width"}
                          for name in ("left", "right", "disparity")})
    graph = onnx.load(str(temporary))
    for key, value in metadata.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    graph.producer_name = "stereo-disp"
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
    with torch.no_grad():
        expected = PaddedIResNet(model, iterations)(left, right).numpy()
    session = ort.InferenceSession(str(graph_path), providers=["CPUExecutionProvider"])
    actual = session.run(None, {"left": left.numpy(), "right": right.numpy()})[0]
    return float(np.abs(actual - expected).max())


def main() -> None:
    parser = argparse.ArgumentParser(description="Export iResNet ONNX graphs (i1, i2, i3).")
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
        path = out_dir / f"iresnet-{model.preset.name}-i{iterations}.onnx"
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
