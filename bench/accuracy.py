"""Accuracy table: every method (`--method`) and the shipped graphs against OpenCV SGBM.

    python -m bench.accuracy [--models models/*.onnx] [--no-int8] [--scales 1 1.5] [--lr-check]
                             [--runtimes onnxruntime] [--json] [--errors DIR]

Rows: each shipped graph as `iresnet` (with --scales, also run on the pair resized by each
factor; with --lr-check, also with the left-right consistency check), INT8 versions of them
made on the fly (`bench/variants.py`), `sgbm-fused` over each fp32 graph (i1, i2, i3),
`sgbm` (the product's
SGBM, its range from a coarse pass), and the issues' reference SGBM (80 disparities, holes
filled as the KITTI devkit fills them), and "SGBM at its best": each motorcycle metric at its
lowest over bench.sgbm's grid of settings, picked by the motorcycle's own ground truth (an
oracle).  Columns: synthetic validation set (the training
loop's fixed scenes, 192x384)
EPE, >1 px, >3 px; scikit-image's Middlebury motorcycle pair (evaluation only) EPE, bad-1, bad-2,
bad-3 over its valid ground truth; where the OAK-D pairs lie beside the checkout
(shared/data/oakd, real pairs without ground truth), the photometric proxy over them: the mean
|left - right warped by the prediction| (grey levels) over the pixels that pass the method's own
left-right check (1 px), and the share of pixels that pass.  The motorcycle pair is never used
for training or tuning.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from bench.sgbm import reference_kept, sgbm_filled
from bench.variants import (BOARD_PAIRS, REAL_CALIBRATION, graph_runtimes, served_method,
                            installed_runtimes, int8_graphs, shipped_graphs)
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.consistency import (disagreement, left_right_checked,
                                    reconstruction_error, right_view_disparity)
from stereo_cli.metrics import endpoint_metrics
from stereo_cli.methods import DEFAULT_ITERATIONS_OF, ClassicalMethod, FusedMethod, RefinedMethod
from stereo_cli.methods.sgbm_refined import initial_network
from stereo_cli.network.runtimes import RUNTIMES
from stereo_cli.network.session import StereoModel

VALIDATION_CROP = (192, 384)  # the training recipe's crop: the same scenes as its validation


@lru_cache(maxsize=1)
def motorcycle():
    """(left RGB uint8, right RGB uint8, GT px with NaN = invalid) from scikit-image."""
    import skimage.data

    left, right, disparity = skimage.data.stereo_motorcycle()
    disparity = np.where(np.isfinite(disparity), disparity, np.nan).astype(np.float32)
    return left, right, disparity


@lru_cache(maxsize=1)
def oakd_pairs() -> tuple:
    """The OAK-D pairs beside the checkout as (left, right) RGB float32, () when absent."""
    return folder_pairs(REAL_CALIBRATION)


@lru_cache(maxsize=1)
def board_pairs() -> tuple:
    """bench.board_pairs' rectified OpenCV board pairs (runs/boards) as (left, right) RGB
    float32, () until it has made them."""
    return folder_pairs(BOARD_PAIRS)


# The real sets without ground truth that the selection rules score by photometric_proxy,
# by the key of their rows' column: the OAK-D pairs, then bench.board_pairs'.
PROXY_SETS = ("oakd", "boards")


def proxy_sets() -> dict[str, tuple]:
    """{PROXY_SETS' key: its pairs (oakd_pairs, board_pairs; () where absent)}."""
    return {"oakd": oakd_pairs(), "boards": board_pairs()}


def folder_pairs(folder) -> tuple:
    """Every pair in `folder` as (left, right) RGB float32; () when it is absent."""
    if not folder.is_dir():
        return ()
    from stereo_cli.io.files import read_image_rgb
    from stereo_cli.runs.pairs import find_pairs

    return tuple((read_image_rgb(p.left), read_image_rgb(p.right))
                 for p in find_pairs(folder))


def photometric_proxy(pairs, method, tolerance_px: float = 1.0) -> dict[str, float]:
    """Over pairs without ground truth: {'error': mean |left - right(x - d)| in grey levels
    over the left pixels whose disparity the right view's confirms within tolerance_px,
    'consistent': % of pixels that do}."""
    errors, consistent, total = [], 0, 0
    for left, right in pairs:
        left_px = method(left, right)
        right_px = right_view_disparity(method, left, right)
        agreed = disagreement(left_px, right_px) <= tolerance_px
        error = reconstruction_error(left.mean(axis=2), right.mean(axis=2), left_px)
        errors.append(error[agreed])
        consistent += int(agreed.sum())
        total += agreed.size
    return {"error": float(np.concatenate(errors).mean()), "consistent": 100 * consistent / total}


def proxy_cells(oakd: dict | None, digits: int = 3) -> str:
    """A table's two OAK-D cells, photometric error and consistent share ('- | -' without the
    pairs)."""
    return f"{oakd['error']:.{digits}f} | {oakd['consistent']:.1f}" if oakd else "- | -"


def real_cells(row: dict) -> str:
    """A candidate row's four real-pair cells: the motorcycle's EPE and bad-2, then the
    OAK-D proxy's (proxy_cells)."""
    moto = row["motorcycle"]
    return f"{moto['epe']:.3f} | {moto['bad2']:.2f} | {proxy_cells(row['oakd'])}"


BAD2_TIE_POINTS = 0.2  # docs/methods.md, rule 3
CHANGE_TIME_BUDGET = 0.10  # of the default's own time: what one change may add (rule 2)


def fastest_near_best(rows: list[dict], seconds) -> dict:
    """docs/methods.md's rule 3 over candidate rows (each with a 'motorcycle' score): the
    lowest bad-2 wins; within BAD2_TIE_POINTS of it, the fastest by seconds(row)."""
    best = min(r["motorcycle"]["bad2"] for r in rows)
    return min((r for r in rows if r["motorcycle"]["bad2"] <= best + BAD2_TIE_POINTS),
               key=seconds)


def scores(estimate: np.ndarray, truth: np.ndarray, thresholds=(1, 2, 3)) -> dict[str, float]:
    return endpoint_metrics(estimate, truth, thresholds)


def pooled(pairs, method) -> dict[str, float]:
    """Scores over every valid pixel of several (left, right, truth) pairs."""
    estimates, truths = zip(*[(method(l, r).ravel(), t.ravel()) for l, r, t in pairs])
    return scores(np.concatenate(estimates), np.concatenate(truths), (1, 3))


def graph_method(model: StereoModel, scale: float = 1.0, checked: bool = False):
    """The graph as a (left, right) -> disparity function: the pair resized by `scale`, and
    left-right checked when `checked`."""
    def match(left, right):
        return model.predict_at_scale(left.astype(np.float32), right.astype(np.float32), scale)
    if not checked:
        return match
    return lambda left, right: left_right_checked(match, left, right)


def method_function(method):
    """A stereo_cli.methods object as a (left, right) -> disparity function."""
    return lambda left, right: method.predict(left.astype(np.float32), right.astype(np.float32))


def accuracy_rows(model_paths: list[str], validation_count: int = 32,
                  scales: tuple[float, ...] = (1.0,), lr_check: bool = False,
                  runtimes: tuple[str, ...] = ("auto",)) -> list[dict]:
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    scenes = [validation_scene(i, config) for i in range(validation_count)]
    synthetic = [(s.left, s.right, s.disparity_px) for s in scenes]
    moto_left, moto_right, moto_truth = motorcycle()
    real = oakd_pairs()
    rows = []

    def add_row(run, method: str, label: str) -> None:
        moto = run(moto_left, moto_right)
        rows.append({"method": method, "synthetic": pooled(synthetic, run),
                     "motorcycle": scores(moto, moto_truth), "moto_estimate": moto,
                     "oakd": photometric_proxy(real, run) if real else None, "label": label})
    for path, runtime in graph_runtimes(model_paths, list(runtimes)):
        engine = "" if runtime == runtimes[0] else f"_{runtime}"  # first engine: plain names
        if served_method(path) == "sgbm-refined":
            refiner = StereoModel(path, runtime=runtime, method="sgbm-refined")
            method = RefinedMethod(refiner, initial_network(refiner, runtime=runtime))
            add_row(method_function(method),
                    f"sgbm-refined: {Path(path).name} ({refiner.runtime})",
                    ("sgbm-refined" if refiner.iterations == DEFAULT_ITERATIONS_OF["sgbm-refined"]
                     else Path(path).stem) + engine)
            continue
        model = StereoModel(path, runtime=runtime)
        variants = [(scale, False) for scale in scales] + ([(1.0, True)] if lr_check else [])
        for scale, checked in variants:
            run = graph_method(model, scale, checked)
            suffix = (f" at scale {scale:g}" if scale != 1 else "") + \
                (", left-right checked" if checked else "")
            label = Path(path).stem + (f"_x{scale:g}" if scale != 1 else "") + \
                ("_lr" if checked else "") + \
                ("" if runtime == runtimes[0] else f"_{runtime}")  # first engine: plain names
            add_row(run, f"iresnet: {Path(path).name} ({model.runtime}){suffix}", label)
        if model.precision == "fp32":  # the fusion over each refinement count
            default = model.iterations == DEFAULT_ITERATIONS_OF["sgbm-fused"]
            add_row(method_function(FusedMethod(model)),
                    f"sgbm-fused: {Path(path).name} ({model.runtime})",
                    ("sgbm-fused" if default else f"sgbm-fused_i{model.iterations}")
                    + ("" if runtime == runtimes[0] else f"_{runtime}"))
    add_row(method_function(ClassicalMethod()), "sgbm (its range from a coarse pass)", "sgbm")

    add_row(sgbm_filled, "reference: OpenCV SGBM (3-way, 80 disp)", "sgbm-reference")
    rows.append(sgbm_at_its_best(moto_left, moto_right, moto_truth))
    return rows


def sgbm_at_its_best(left, right, truth) -> dict:
    """The row 'SGBM at its best': each motorcycle metric at its lowest over bench.sgbm's
    grid (block, mode, P1/P2, uniqueness, speckle filter), each picked by the pair's own
    ground truth: an oracle-tuned SGBM, the anchor a method must beat."""
    from bench.sgbm import best_of_grid, grid_scores

    grid = grid_scores(left, right, truth)
    best, chosen = best_of_grid(grid)
    by_bad2 = next(estimate for setting, _, estimate in grid if setting == chosen["bad2"])
    return {"method": "SGBM at its best (oracle over bench.sgbm's grid, each motorcycle "
                      f"metric picked on its own; bad-2 by {chosen['bad2'].describe()}, "
                      f"EPE by {chosen['epe'].describe()})",
            "synthetic": None, "motorcycle": best, "moto_estimate": by_bad2, "oakd": None,
            "label": "sgbm-at-its-best"}


def region_masks(left_rgb: np.ndarray, truth: np.ndarray,
                 sgbm_kept: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Where stereo is hard, over the valid ground truth: 'depth edges' (within 3 px of a
    jump of more than 2 px between neighbouring GT values), 'low texture' (the rest, where
    the 7x7 standard deviation of the left grey image is under 4 of 255), 'textured' (the
    rest); with sgbm_kept, also 'kept by SGBM' and 'SGBM holes' (overlapping the others)."""
    import cv2

    valid = np.isfinite(truth)
    filled = np.where(valid, truth, 0).astype(np.float32)
    jump = np.zeros(truth.shape, bool)
    jump[:, 1:] |= np.abs(np.diff(filled, axis=1)) > 2
    jump[1:, :] |= np.abs(np.diff(filled, axis=0)) > 2
    edges = cv2.dilate(jump.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    grey = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    mean = cv2.blur(grey, (7, 7))
    std = np.sqrt(np.maximum(cv2.blur(grey * grey, (7, 7)) - mean * mean, 0))
    low = (std < 4) & ~edges
    regions = {"depth edges": valid & edges, "low texture": valid & low,
               "textured": valid & ~edges & ~low}
    if sgbm_kept is not None:
        regions.update({"kept by SGBM": valid & sgbm_kept, "SGBM holes": valid & ~sgbm_kept})
    return regions


def error_report(name: str, estimate: np.ndarray, truth: np.ndarray,
                 regions: dict[str, np.ndarray], folder: Path) -> list[str]:
    """Write <name>_disparity.png and <name>_errors.png (devkit colours) of the motorcycle
    pair; return markdown rows: per region (`region_masks`), share of pixels, EPE, bad-2 and
    mean signed error (estimate - truth)."""
    from stereo_cli.colormap import colorize, error_image
    from stereo_cli.io.files import write_rgb_png

    folder.mkdir(parents=True, exist_ok=True)
    top = float(np.nanmax(truth))
    write_rgb_png(folder / f"{name}_disparity.png", colorize(estimate, "turbo", (0.0, top)))
    write_rgb_png(folder / f"{name}_errors.png", error_image(estimate, truth))
    rows = []
    valid = np.isfinite(truth)
    for region, mask in {"all": valid, **regions}.items():
        error = estimate[mask] - truth[mask]
        rows.append(f"| {name} | {region} | {100 * mask.sum() / valid.sum():.1f} "
                    f"| {np.abs(error).mean():.2f} | {100 * (np.abs(error) > 2).mean():.1f} "
                    f"| {error.mean():+.2f} |")
    return rows


def side_by_side(truth: np.ndarray, estimates: dict[str, np.ndarray], path: Path,
                 width_px: int = 370) -> None:
    """One PNG: the ground truth, then each labelled estimate, in turbo and one colour scale
    (0 to the truth's maximum), each shrunk to width_px, two per row, the scale's legend
    under them."""
    import cv2

    from stereo_cli.colormap import colorize, legend_bar
    from stereo_cli.io.files import write_rgb_png

    top = float(np.nanmax(truth))
    tiles = []
    for label, disparity in {"ground truth": truth, **estimates}.items():
        colour = colorize(disparity, "turbo", (0.0, top))
        height = int(round(colour.shape[0] * width_px / colour.shape[1]))
        tile = cv2.resize(colour, (width_px, height), interpolation=cv2.INTER_AREA)
        tile = np.ascontiguousarray(tile)
        cv2.rectangle(tile, (0, 0), (10 * len(label) + 10, 22), (255, 255, 255), -1)
        cv2.putText(tile, label, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                    cv2.LINE_AA)
        tiles.append(tile)
    if len(tiles) % 2:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.hstack(tiles[i:i + 2]) for i in range(0, len(tiles), 2)]
    rows.append(legend_bar(rows[0].shape[1], "turbo", (0.0, top)))
    write_rgb_png(path, np.vstack(rows))


def markdown(rows: list[dict]) -> str:
    lines = ["| method | synth EPE | synth >1px % | synth >3px % | moto EPE | moto bad-1 % "
             "| moto bad-2 % | moto bad-3 % | OAK-D photo error | OAK-D LR-consistent % |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        s, m, o = row["synthetic"], row["motorcycle"], row["oakd"]
        real = proxy_cells(o, digits=2)
        synthetic = f"{s['epe']:.2f} | {s['bad1']:.1f} | {s['bad3']:.1f}" if s else "- | - | -"
        lines.append(f"| {row['method']} | {synthetic} "
                     f"| {m['epe']:.2f} | {m['bad1']:.1f} | {m['bad2']:.1f} | {m['bad3']:.1f} "
                     f"| {real} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="*", default=None,
                        help="graphs to score (default: models/iresnet-*.onnx plus INT8 "
                             "versions)")
    parser.add_argument("--no-int8", action="store_true", help="skip making INT8 graphs")
    parser.add_argument("--validation-count", type=int, default=32)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--errors", default=None, metavar="DIR",
                        help="write the motorcycle disparity and error images of each method "
                             "to DIR and print errors by region")
    parser.add_argument("--picture", default=None, metavar="PNG",
                        help="write the motorcycle's ground truth and each method's estimate "
                             "side by side, in one colour scale")
    parser.add_argument("--scales", nargs="+", type=float, default=[1.0],
                        help="also run each graph on the pair resized by these factors "
                             "(a test-time lever; the default runs the pair as it is)")
    parser.add_argument("--lr-check", action="store_true",
                        help="also run each graph with the left-right consistency check")
    parser.add_argument("--runtimes", nargs="+", choices=RUNTIMES[1:], default=None,
                        help="engines for the graphs (default: onnxruntime, and OpenVINO where "
                             "installed; INT8 graphs run in onnxruntime only)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        paths = args.models if args.models is not None else shipped_graphs()
        if args.models is None and not args.no_int8:
            paths = paths + int8_graphs(paths, folder)
        rows = accuracy_rows(paths, args.validation_count, tuple(args.scales), args.lr_check,
                             tuple(args.runtimes or installed_runtimes()))
    estimates = {row.pop("label"): row.pop("moto_estimate") for row in rows}
    print(json.dumps(rows, indent=2) if args.json else markdown(rows))
    if args.picture:
        names = {"sgbm-reference": "OpenCV SGBM", "iresnet-eighth-i2": "iresnet (i2)",
                 "sgbm-fused": "sgbm-fused", "sgbm-refined": "sgbm-refined"}
        side_by_side(motorcycle()[2], {name: estimates[label] for label, name in names.items()
                                       if label in estimates}, Path(args.picture))
    if args.errors:
        left, right, truth = motorcycle()
        regions = region_masks(left, truth, reference_kept(left, right))
        print("\n| method | motorcycle region | % of GT pixels | EPE | bad-2 % | mean signed "
              "error px |\n|---|---|---|---|---|---|")
        for label, estimate in estimates.items():
            print("\n".join(error_report(label, estimate, truth, regions, Path(args.errors))))


if __name__ == "__main__":
    main()
