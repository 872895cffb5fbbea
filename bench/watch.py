"""The proxies a refiner's training is watched by (never the motorcycle, which only scores):

    python -m bench.watch runs/refiner-mask.pt [runs/refiner-nomask.pt ...] [--iterations 1 2]

For each checkpoint of an SGBM refiner (exported to graphs on the fly), and for `sgbm-fused`
and `sgbm` as the bars to clear: the synthetic validation EPE / >1 px / >3 px on the scenes
the refiner trains on (its recipe's disparities and view settings), and the OAK-D
photometric proxy (bench/accuracy.py) where the pairs lie beside the checkout.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch

from bench.accuracy import method_function, oakd_pairs, photometric_proxy, pooled, proxy_cells
from export.data.sources import SyntheticValidation
from export.onnx_export import export_graph, graph_metadata, graph_name, load_checkpoint
from stereo_cli.methods import ClassicalMethod, FusedMethod, RefinedMethod
from stereo_cli.methods.sgbm_refined import initial_network
from stereo_cli.network.session import StereoModel

CROP = (256, 512)


def validation_pairs(recipe: dict, count: int) -> list:
    """(left, right, truth) of the refiner's own validation scenes, as numpy arrays."""
    scenes = SyntheticValidation(count, CROP, recipe.get("max_disparity_px", 192.0),
                                 recipe.get("view_differences", True))
    def numpy(item):
        return (item["left"].permute(1, 2, 0).numpy(), item["right"].permute(1, 2, 0).numpy(),
                item["disparity"][0].numpy())
    return [numpy(scenes[i]) for i in range(count)]


def row(name: str, run, synthetic, real) -> str:
    s = pooled(synthetic, run)
    o = photometric_proxy(real, run) if real else None
    return (f"| {name} | {s['epe']:.3f} | {s['bad1']:.1f} | {s['bad3']:.1f} | "
            f"{proxy_cells(o)} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--iterations", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--count", type=int, default=32)
    parser.add_argument("--no-bars", action="store_true", help="skip the sgbm-fused and sgbm rows")
    args = parser.parse_args()
    torch.set_num_threads(1)
    recipe = torch.load(args.checkpoints[0], map_location="cpu", weights_only=False)["recipe"]
    synthetic, real = validation_pairs(recipe, args.count), oakd_pairs()
    print("| method | synth EPE | synth >1px % | synth >3px % | OAK-D photo error "
          "| OAK-D LR-consistent % |\n|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for checkpoint in args.checkpoints:
            model, info = load_checkpoint(checkpoint)
            for iterations in args.iterations:
                path = Path(folder) / graph_name(model, iterations)
                export_graph(model, iterations, path, graph_metadata(model, iterations, info))
                refiner = StereoModel(path, runtime="onnxruntime", method="sgbm-refined")
                method = RefinedMethod(refiner, initial_network(refiner, runtime="onnxruntime"))
                print(row(f"{checkpoint.name} step {info['step']}, i{iterations}",
                          method_function(method), synthetic, real), flush=True)
    if not args.no_bars:
        network = StereoModel(runtime="onnxruntime")
        print(row("sgbm-fused (shipped i2)", method_function(FusedMethod(network)),
                  synthetic, real))
        print(row("sgbm", method_function(ClassicalMethod()), synthetic, real))


if __name__ == "__main__":
    main()
