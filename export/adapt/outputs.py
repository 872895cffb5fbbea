"""What an adaptation writes: its checkpoint (export.train's layout) and its graphs i1, i2, i3
with the adaptation in their metadata."""
from __future__ import annotations

import json
import warnings
from dataclasses import asdict
from pathlib import Path

from export.adapt.recipe import AdaptRecipe
from stereo_cli.confidence.model import METADATA_KEY
from stereo_cli.io.atomic import atomic_write


def graph_metadata_of(model, iterations: int, checkpoint: dict, adaptation: dict) -> dict:
    """The graph's metadata (export.onnx_export.graph_metadata), the adaptation's, and the
    confidence models of the shipped graph it was adapted from (stereo_cli.confidence)."""
    from export.onnx_export import graph_metadata

    from export.confidence_fit import shipped_confidence_models
    from export.onnx_export import graph_name

    metadata = graph_metadata(model, iterations, checkpoint)
    metadata.update({f"stereo_disp.adapted_{k}": json.dumps(v) if not isinstance(v, str) else v
                     for k, v in adaptation.items()})
    # --confidence keeps working: the shipped graph's fit, whose signals mean the same here
    confidence = shipped_confidence_models(graph_name(model, iterations))
    if confidence:
        metadata[METADATA_KEY] = confidence
    return metadata


def write_graphs(model, out_dir: Path, checkpoint: dict, adaptation: dict) -> list[Path]:
    """Graphs i1, i2, i3 of the model in OUT_DIR, each written atomically (an interrupted
    export leaves the previous graphs whole)."""
    from export.onnx_export import export_graph, graph_name

    model.eval()
    written = []
    for iterations in (1, 2, 3):
        path = out_dir / graph_name(model, iterations)
        with atomic_write(path) as temporary:
            try:
                with warnings.catch_warnings():  # the TorchScript exporter's notes
                    warnings.simplefilter("ignore")
                    export_graph(model, iterations, temporary,
                                 graph_metadata_of(model, iterations, checkpoint, adaptation))
            finally:  # export_graph's own temporary, left where it was interrupted
                temporary.with_suffix(".tmp.onnx").unlink(missing_ok=True)
        written.append(path)
    model.train()
    return written


def save(path: Path, model, optimizer, recipe: AdaptRecipe, start_checkpoint: dict,
         state: dict) -> dict:
    """The adapted checkpoint (atomically): export.train's layout, so that export.onnx_export,
    export.ship and export.train --resume read it; returns what was saved (no tensors)."""
    import torch

    checkpoint = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                  "recipe": start_checkpoint["recipe"], "step": start_checkpoint.get("step", 0),
                  "wall_seconds": start_checkpoint.get("wall_seconds", 0.0),
                  "validation": start_checkpoint.get("validation"), "history": [],
                  "adaptation": {**state, "recipe": asdict(recipe)}}
    with atomic_write(path) as temporary:
        torch.save(checkpoint, temporary)
    return {k: v for k, v in checkpoint.items() if k not in ("model", "optimizer")}
