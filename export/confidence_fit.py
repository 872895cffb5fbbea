"""Fit the confidence models (stereo_cli.confidence) on scenes of our own making and store
them with what they serve: each graph's metadata `stereo_disp.confidence` (for every method
that runs it, with and without --lr-check), and models/confidence-sgbm.json.

    python -m export.confidence_fit [--models-dir models] [--scenes 24] [--crop 384 768]

For each method: run it on `fit_scenes` (procedural validation scenes from FIT_FIRST on,
whose first 32 bench/confidence.py scores at another size, and pairs made from photos),
gather every pixel's signals and error against the ground truth, and fit a logistic model of
P(|error| <= t) for each target t in TARGETS_PX; for each, leave out, one at a time, each
signal whose absence lowers the sparsification area (AUC of EPE) on SELECT_SCENES more
scenes by ELIMINATION_GAIN, and keep the target and signals of the smallest area.  Every
weight keeps the sign the signal's meaning gives it (stereo_cli.confidence.features.
DIRECTIONS).  The real pairs we evaluate on are never used.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from stereo_cli.confidence.features import DIRECTIONS
from stereo_cli.confidence.model import (METADATA_KEY, ConfidenceModel, models_from_json,
                                         variant)
from stereo_cli.confidence.sparsification import sparsification
from stereo_cli.methods import all_signals

FIT_FIRST = 32  # validation scenes 0..31 are bench/confidence.py's
SELECT_SCENES = 8
PHOTO_SEED = 25_000  # the photo scenes' mix seed (training runs use small seeds)
TARGETS_PX = (1.0, 2.0, 3.0)
PIXELS_PER_SCENE = 12000  # sampled from each scene for the fit
# A signal is left out when the selection scenes' AUC ratio is this much better without it.
ELIMINATION_GAIN = 0.005
L2_PENALTY = 1e-4  # on the standardised weights: keeps Newton's steps finite on rare signals


def fit_logistic(features: np.ndarray, labels: np.ndarray, l2: float = L2_PENALTY,
                 iterations: int = 30) -> tuple[np.ndarray, float]:
    """Logistic regression by Newton's method: (weights (K,), bias) maximising the
    likelihood of labels (N,) bool given features (N, K), with an L2 penalty on the weights
    of the standardised features; the weights returned apply to the raw features."""
    x = np.asarray(features, np.float64)
    y = np.asarray(labels, np.float64)
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    design = np.hstack([(x - mean) / scale, np.ones((len(x), 1))])
    theta = np.zeros(design.shape[1])
    penalty = np.full(design.shape[1], l2 * len(x))
    penalty[-1] = 0.0  # the bias is not penalised
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-design @ theta))
        gradient = design.T @ (p - y) + penalty * theta
        rooted = design * np.sqrt(p * (1 - p))[:, None]
        hessian = rooted.T @ rooted + np.diag(penalty)  # X^T W X as one symmetric product
        step = np.linalg.solve(hessian + 1e-9 * np.eye(len(theta)), gradient)
        theta -= step
        if np.abs(step).max() < 1e-8:
            break
    weights = theta[:-1] / scale
    return weights, float(theta[-1] - np.dot(weights, mean))


def fit_directed(features: np.ndarray, labels: np.ndarray, names: list[str],
                 directions: dict[str, int]) -> tuple[np.ndarray, float]:
    """fit_logistic keeping each weight's sign to `directions` (a weight of a label's
    positive class, +1: may only be >= 0, -1: <= 0): the signal whose weight most breaks its
    direction is dropped (weight 0) and the rest fitted again, until none does."""
    active = list(range(len(names)))
    while True:
        weights, bias = fit_logistic(features[:, active], labels)
        wrong = [(-directions.get(names[i], 0) * w, k) for k, (i, w) in
                 enumerate(zip(active, weights)) if directions.get(names[i], 0) * w < 0]
        if not wrong:
            full = np.zeros(len(names))
            full[active] = weights
            return full, bias
        active.pop(max(wrong)[1])


def fit_scenes(indices, crop_hw: tuple[int, int]) -> list:
    """Scenes with ground truth for the fit, alternately: the validation set's procedural
    scenes from FIT_FIRST on, and pairs made from real photos (the training mix's `photos`
    source, with its augmentation: gain, gamma, noise, zoom) from a seed no training run
    uses, so that the signals are seen on real textures too."""
    from export.data.sources import MixedStereo, parse_source
    from export.data.synthetic import SceneConfig, validation_scene

    config = SceneConfig(height=crop_hw[0], width=crop_hw[1])
    photos = MixedStereo([parse_source("photos")], crop_hw, seed=PHOTO_SEED)
    return [validation_scene(FIT_FIRST + i // 2, config) if i % 2 == 0 else photos.sample(i)
            for i in indices]


def scene_signals(method, scene, lr_check: bool) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """({signal: (N,) over the scene's pixels with ground truth}, |error| (N,) px) of one
    scene, with the signals exactly as the command computes them."""
    left, right = scene.left.astype(np.float32), scene.right.astype(np.float32)
    disparity, features = all_signals(method, left, right, lr_check=lr_check)
    valid = np.isfinite(scene.disparity_px)
    error = np.abs(disparity - scene.disparity_px)[valid]
    return {name: values[valid] for name, values in features.items()}, error


def gathered(method, scenes, lr_check: bool, sample: int | None, seed: int = 0
             ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(signal names, signals (N, K), |error| (N,)) over the scenes, `sample` pixels of each
    (None: all)."""
    rng = np.random.default_rng(seed)
    names, columns, errors = None, [], []
    for scene in scenes:
        features, error = scene_signals(method, scene, lr_check)
        names = names or sorted(features)
        keep = rng.choice(error.size, min(sample, error.size), replace=False) \
            if sample else np.arange(error.size)
        columns.append(np.stack([features[n][keep] for n in names], axis=1))
        errors.append(error[keep])
    return names, np.concatenate(columns), np.concatenate(errors)


def fitted_model(method, fit_scenes, select_scenes, lr_check: bool, label: str
                 ) -> tuple[ConfidenceModel, dict]:
    """The model of the best target and signals (see the module's docstring), and
    {target: AUC ratio on the selection scenes with every signal, 'signals dropped': [...],
    'ratio': the chosen model's}."""
    names, x, error = gathered(method, fit_scenes, lr_check, PIXELS_PER_SCENE)
    select_names, select_x, select_error = gathered(method, select_scenes, lr_check, None)
    assert select_names == names

    def scored(target: float, used: list[str]) -> tuple[ConfidenceModel, float]:
        columns = [names.index(n) for n in used]
        weights, bias = fit_directed(x[:, columns], error <= target, used, DIRECTIONS)
        kept = [(n, float(w)) for n, w in zip(used, weights) if w != 0]
        model = ConfidenceModel(tuple(n for n, _ in kept), tuple(w for _, w in kept), bias,
                                target, label)
        confidence = model(dict(zip(names, select_x.T)))
        return model, sparsification(select_error, confidence)["ratio"]

    report, best, ratio, used = {}, None, float("inf"), []
    for target in TARGETS_PX:
        every_signal = scored(target, names)
        report[target] = every_signal[1]
        kept, model, model_ratio = backward_elimination(
            names, lambda signals: scored(target, signals), every_signal)
        if model_ratio < ratio:
            best, ratio, used = model, model_ratio, kept
    report["signals dropped"] = [n for n in names if n not in used]
    report["ratio"] = ratio
    return best, report


def backward_elimination(names: list[str], scored, every_signal: tuple | None = None
                         ) -> tuple[list[str], object, float]:
    """One pass of backward elimination over `names` in their order: each signal is left out
    when the AUC ratio without it (`scored(signals)` -> (model, ratio), lower is better) is
    below the current one by more than ELIMINATION_GAIN of it.  `every_signal`: scored(names)
    where it is known.  (kept, model, ratio)."""
    kept, (model, ratio) = list(names), every_signal or scored(list(names))
    for name in names:
        trial, trial_ratio = scored([n for n in kept if n != name])
        if trial_ratio < ratio * (1 - ELIMINATION_GAIN):
            kept.remove(name)
            model, ratio = trial, trial_ratio
    return kept, model, ratio


def held_confidence_text(path: Path) -> str | None:
    """The confidence models a file holds, as their JSON: a graph's `stereo_disp.confidence`
    metadata (its weights not read), or SGBM's JSON file; None where there are none."""
    if not path.is_file():
        return None
    if path.suffix != ".onnx":
        return path.read_text()
    import onnx

    graph = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in graph.metadata_props}.get(METADATA_KEY) or None


def shipped_confidence_models(graph_file: str) -> str | None:
    """The `stereo_disp.confidence` metadata of the shipped graph of that name (JSON, each
    model's `fitted_on` saying that it was fitted for the shipped graph), or None."""
    from stereo_cli.network.session import bundled_models_dir

    found = held_confidence_text(bundled_models_dir() / graph_file)
    if not found:
        return None
    models = json.loads(found)
    for entry in models.values():
        entry["fitted_on"] = f"{entry.get('fitted_on', '')}; for the shipped {graph_file}"
    return json.dumps(models)


# the methods with fitted confidence models (main fits each where it belongs)
CONFIDENT_METHODS = ("sgbm", "iresnet", "sgbm-fused", "sgbm-refined")


def kept_models(path: Path, refitted: set[str]) -> dict[str, ConfidenceModel]:
    """The models a file (a graph's metadata, or SGBM's JSON) holds for methods other than
    `refitted`: what a partial refit keeps."""
    text = held_confidence_text(path)
    held = models_from_json(text, str(path)) if text else {}
    return {key: model for key, model in held.items()
            if key.split("+")[0] not in refitted}


def write_confidence_metadata(graph_path: Path, models: dict[str, ConfidenceModel]) -> None:
    """Set the graph's metadata `stereo_disp.confidence` to these models (its weights, kept
    as external data beside it, are not touched)."""
    import onnx

    from export.ship import write_atomically

    graph = onnx.load(str(graph_path), load_external_data=False)
    kept = [p for p in graph.metadata_props if p.key != METADATA_KEY]
    del graph.metadata_props[:]
    graph.metadata_props.extend(kept)
    entry = graph.metadata_props.add()
    entry.key = METADATA_KEY
    entry.value = json.dumps({key: json.loads(m.to_json()) for key, m in models.items()})
    write_atomically(graph_path, lambda tmp: onnx.save(graph, str(tmp)))


def fit_description(scenes: int, crop_hw: tuple[int, int]) -> str:
    """What a fitted model's 'fitted_on' says of its scenes."""
    return (f"synthetic validation scenes {FIT_FIRST}.. and photo scenes of seed {PHOTO_SEED}"
            f", {scenes} in all, {crop_hw[0]}x{crop_hw[1]}")


def parse_arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models-dir", type=Path, default=Path("models"))
    parser.add_argument("--scenes", type=int, default=24, help="scenes to fit on")
    parser.add_argument("--crop", type=int, nargs=2, default=(384, 768), metavar=("H", "W"))
    parser.add_argument("--methods", nargs="+", choices=CONFIDENT_METHODS,
                        default=list(CONFIDENT_METHODS),
                        help="refit only these methods' models; the others' stay as they are")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    from stereo_cli.methods import ClassicalMethod, FusedMethod, RefinedMethod
    from stereo_cli.methods.sgbm import SGBM_CONFIDENCE_FILE
    from stereo_cli.network.session import StereoModel

    args = parse_arguments(argv)
    fit = fit_scenes(range(args.scenes), tuple(args.crop))
    select = fit_scenes(range(args.scenes, args.scenes + SELECT_SCENES), tuple(args.crop))
    where = fit_description(args.scenes, tuple(args.crop))

    def fit_all(graph_path: Path, methods: dict) -> None:
        methods = {name: method for name, method in methods.items() if name in args.methods}
        if not methods:
            return
        models = kept_models(graph_path, set(methods))
        for name, method in methods.items():
            for lr_check in (False, True):
                if name == "sgbm" and lr_check:
                    continue  # SGBM checks both views itself
                models[variant(name, lr_check)], report = fitted_model(
                    method, fit, select, lr_check, where)
                print(f"{graph_path.name:30s} {variant(name, lr_check):16s} " +
                      "  ".join(f"t={t:g}: {report[t]:.2f}x" for t in TARGETS_PX) +
                      f"  -> {report['ratio']:.2f}x without {report['signals dropped']}")
        if graph_path.suffix == ".onnx":
            write_confidence_metadata(graph_path, models)
        else:
            from stereo_cli.io.atomic import write_bytes
            write_bytes(graph_path, json.dumps({k: json.loads(m.to_json())
                                                for k, m in models.items()}, indent=1).encode())

    wanted = set(args.methods)  # only the graphs of the methods refitted are loaded
    if "sgbm" in wanted:
        fit_all(args.models_dir / SGBM_CONFIDENCE_FILE, {"sgbm": ClassicalMethod()})
    for iterations in (1, 2, 3) if wanted & {"iresnet", "sgbm-fused"} else ():
        path = args.models_dir / f"iresnet-eighth-i{iterations}.onnx"
        network = StereoModel(path, iterations, runtime="onnxruntime")
        fit_all(path, {"iresnet": network, "sgbm-fused": FusedMethod(network)})
    if "sgbm-refined" not in wanted:
        return 0
    initial = StereoModel(args.models_dir / "iresnet-eighth-i2.onnx", 2, runtime="onnxruntime")
    for iterations in (1, 2, 3):
        path = args.models_dir / f"fused-refiner-eighth-i{iterations}.onnx"
        refiner = StereoModel(path, iterations, runtime="onnxruntime", method="sgbm-refined")
        fit_all(path, {"sgbm-refined": RefinedMethod(refiner, initial)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
