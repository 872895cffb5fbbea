"""Ship a trained checkpoint into models/, light enough for every clone to carry.

    python -m export.ship runs/sgbm-refiner.pt --out-dir models [--log runs/x.csv]
    python -m export.ship models/iresnet-eighth.pt --out-dir models --graphs-only

Writes, for a checkpoint of preset P:
- P.pt (iResNet: iresnet-P.pt): the weights, recipe, step count and validation history,
  without the optimiser's state (two thirds of a checkpoint's bytes): `--resume` from it
  starts Adam's moments afresh (export/train.py), and the step count, schedule and data
  stream carry on;
- the ONNX graphs i1, i2, i3 (export/onnx_export.py), each checked against PyTorch, whose
  weights (the same tensors in all three) are stored once, in P.weights beside them, as ONNX
  external data that onnxruntime and OpenVINO read from there;
- P-train.csv: the training log thinned to every THIN-th step plus every validation row.
"""
from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path

import torch

from export.onnx_export import (export_graph, graph_metadata, graph_name, load_checkpoint,
                                max_parity_error)

LOG_THINNING = 10  # one training-log row in this many steps is shipped (validations: all)
PARITY_SIZES = ((375, 1242), (100, 203), (64, 64))
PARITY_TOLERANCE_PX = 1e-3


def slim_checkpoint(checkpoint: dict) -> dict:
    """The checkpoint without its optimiser state."""
    return {key: value for key, value in checkpoint.items() if key != "optimizer"}


def thinned_rows(rows: list[list[str]], every: int = LOG_THINNING) -> list[list[str]]:
    """The header, then each row whose step is a multiple of `every` or that holds a
    validation (its last column filled), and the last row."""
    header, body = rows[0], [row for row in rows[1:] if row]
    kept = [row for row in body if int(row[0]) % every == 0 or row[-1] != ""]
    if body and (not kept or kept[-1] is not body[-1]):
        kept.append(body[-1])
    return [header, *kept]


def share_weights(graph_paths: list[Path], weights_path: Path) -> None:
    """Rewrite the graphs so that the initialisers they all hold, byte for byte under one
    name, live once in `weights_path` (ONNX external data, located relative to the graphs,
    which must share its folder); the others stay inside each graph."""
    import onnx
    from onnx.external_data_helper import set_external_data

    graphs = [onnx.load(str(path)) for path in graph_paths]
    tables = [{t.name: t for t in graph.graph.initializer if t.raw_data} for graph in graphs]
    shared = sorted(name for name in tables[0]
                    if all(name in table and table[name].raw_data == tables[0][name].raw_data
                           for table in tables[1:]))
    offsets, offset = {}, 0
    temporary = weights_path.with_name(weights_path.name + ".tmp")
    with open(temporary, "wb") as handle:
        for name in shared:
            data = tables[0][name].raw_data
            offsets[name] = (offset, len(data))
            handle.write(data)
            offset += len(data)
    os.replace(temporary, weights_path)
    for path, graph, table in zip(graph_paths, graphs, tables):
        for name in shared:
            tensor = table[name]
            set_external_data(tensor, weights_path.name, *offsets[name])
            tensor.data_location = onnx.TensorProto.EXTERNAL
            tensor.ClearField("raw_data")
        write_atomically(path, lambda tmp, graph=graph: onnx.save(graph, str(tmp)))


def write_atomically(path: Path, write) -> None:
    """`write(temporary path)`, then rename it to `path`."""
    temporary = path.with_name(path.name + ".tmp")
    write(temporary)
    os.replace(temporary, path)


def ship_graphs(checkpoint_path: Path, out_dir: Path) -> list[Path]:
    """Write the checked graphs i1, i2, i3 of a checkpoint and their shared weights; returns
    them."""
    out_dir.mkdir(parents=True, exist_ok=True)
    model, info = load_checkpoint(checkpoint_path)
    written = []
    for iterations in (1, 2, 3):
        path = out_dir / graph_name(model, iterations)
        export_graph(model, iterations, path, graph_metadata(model, iterations, info))
        worst = max(max_parity_error(model, iterations, path, h, w) for h, w in PARITY_SIZES)
        if worst > PARITY_TOLERANCE_PX:
            raise RuntimeError(f"{path}: differs from PyTorch by {worst:.2e} px")
        written.append(path)
    weights = out_dir / (graph_name(model, 1).removesuffix("-i1.onnx") + ".weights")
    share_weights(written, weights)
    return [*written, weights]


def ship(checkpoint_path: Path, out_dir: Path, log_path: Path | None) -> list[Path]:
    """Write the slim checkpoint, the checked graphs and the thinned log; returns them."""
    written = ship_graphs(checkpoint_path, out_dir)
    stem = written[-1].stem
    checkpoint = torch.load(checkpoint_path, map_location="cpu", weights_only=False)
    target = out_dir / f"{stem}.pt"
    write_atomically(target, lambda tmp: torch.save(slim_checkpoint(checkpoint), tmp))
    written.append(target)
    log_path = log_path or checkpoint_path.with_suffix(".csv")
    if log_path.is_file():
        with open(log_path, newline="") as handle:
            rows = thinned_rows(list(csv.reader(handle)))
        target = out_dir / f"{stem}-train.csv"

        def write_log(tmp: Path) -> None:
            with open(tmp, "w", newline="") as handle:
                csv.writer(handle).writerows(rows)
        write_atomically(target, write_log)
        written.append(target)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--out-dir", type=Path, default=Path("models"))
    parser.add_argument("--log", type=Path, default=None,
                        help="the run's CSV log (default: beside the checkpoint)")
    parser.add_argument("--graphs-only", action="store_true",
                        help="write the graphs and their weights only (a new export of a "
                             "shipped checkpoint, which stays as it is)")
    args = parser.parse_args()
    written = (ship_graphs(args.checkpoint, args.out_dir) if args.graphs_only
               else ship(args.checkpoint, args.out_dir, args.log))
    for path in written:
        print(f"{path}  {path.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
