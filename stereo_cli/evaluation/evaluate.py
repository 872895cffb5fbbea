"""Matching predictions with ground truth on disk, and scoring them per benchmark."""
from __future__ import annotations

from pathlib import Path, PurePosixPath

import numpy as np

from stereo_cli import metrics
from stereo_cli.colormap import error_image
from stereo_cli.io.files import (decode_image, kitti_codes_to_disparity, read_disparity,
                           read_file_bytes, write_rgb_png)
from stereo_cli.evaluation.kitti import read_submission
from stereo_cli.evaluation.kitti_layout import KITTI

BENCHMARKS = ("2015", "2012", "middlebury", "sceneflow")
# KITTI benchmark -> (all-pixels GT folder, non-occluded GT folder)
KITTI_GT = {name: (layout.ground_truth_all, layout.ground_truth_noc)
            for name, layout in KITTI.items()}
DISPARITY_SUFFIXES = (".png", ".pfm", ".npy")


class EvaluationError(ValueError):
    """Predictions and ground truth that cannot be matched."""


def kitti_predictions(pred: Path):
    """name -> loader of a KITTI prediction, from a folder (or its disp_0/) or a zip."""
    if pred.is_file() and pred.suffix.lower() == ".zip":
        entries = read_submission(pred)

        def load(member):
            name = f"{pred}:{member}"
            codes = decode_image(np.frombuffer(entries[member], np.uint8), name)
            return kitti_codes_to_disparity(codes, name)
        by_name: dict[str, str] = {}
        for member in entries:
            name = PurePosixPath(member).name
            if name in by_name:  # which one to score would be a guess
                raise EvaluationError(f"{pred}: {by_name[name]} and {member} are both {name}")
            by_name[name] = member
        return {name: (lambda m=member: load(m)) for name, member in by_name.items()}
    if not pred.is_dir():
        raise EvaluationError(f"{pred}: not a folder or zip of predictions")
    inner = pred / KITTI["2015"].submission_prefix  # a submission's disp_0/
    folder = inner if inner.is_dir() else pred
    return {p.name: (lambda p=p: read_disparity(p)) for p in folder.glob("*.png")}


def kitti_items(pred: Path, gt: Path, benchmark: str) -> tuple[list[str], dict]:
    """(the ground truth's image names, name -> loader of its prediction), every image's
    prediction present."""
    occ_name = KITTI_GT[benchmark][0]
    if not (gt / occ_name).is_dir():
        raise EvaluationError(f"{gt}: no {occ_name}/ folder (give the KITTI training folder)")
    names = sorted(p.name for p in (gt / occ_name).glob("*.png"))
    predictions = kitti_predictions(pred)
    missing = [n for n in names if n not in predictions]
    if missing:
        raise EvaluationError(f"{len(missing)} of {len(names)} predictions missing "
                              f"(first: {missing[0]})")
    return names, predictions


def evaluate_kitti(pred: Path, gt: Path, benchmark: str, errors_dir: Path | None) -> dict:
    """KITTI 2015 (D1, counts summed over images) or 2012 (Out/Avg, averaged per image)."""
    occ_name, noc_name = KITTI_GT[benchmark]
    names, predictions = kitti_items(pred, gt, benchmark)
    per_image = {"noc": [], "all": []}
    for name in names:
        estimate = predictions[name]()
        truth = {"all": read_disparity(gt / occ_name / name),
                 "noc": read_disparity(gt / noc_name / name)}
        if estimate.shape != truth["all"].shape:
            raise EvaluationError(f"{name}: prediction is {estimate.shape[1]}x"
                                  f"{estimate.shape[0]}, GT is {truth['all'].shape[1]}x"
                                  f"{truth['all'].shape[0]}")
        object_map = None
        object_folder = KITTI[benchmark].object_map
        if object_folder and (gt / object_folder / name).is_file():
            object_map = decode_image(read_file_bytes(gt / object_folder / name),
                                      gt / object_folder / name)
        for region in ("noc", "all"):
            if benchmark == "2015":
                per_image[region].append(metrics.kitti2015_counts(estimate, truth[region],
                                                                  object_map))
            else:
                per_image[region].append(metrics.kitti2012_image(estimate, truth[region]))
        if errors_dir is not None:
            filled = metrics.filled_estimate(estimate)
            write_rgb_png(errors_dir / name, error_image(filled, truth["all"], truth["noc"]))
    summarise = metrics.kitti2015_summary if benchmark == "2015" else metrics.kitti2012_summary
    return {region: summarise(rows) for region, rows in per_image.items()} | {
        "images": len(names)}


def find_disparity(folder: Path, stem: str) -> Path | None:
    for suffix in DISPARITY_SUFFIXES:
        if (folder / (stem + suffix)).is_file():
            return folder / (stem + suffix)
    return None


def middlebury_items(pred: Path, gt: Path) -> list[tuple[str, Path, Path, Path | None]]:
    """(name, prediction, disp0GT.pfm, mask0nocc.png or None) per scene."""
    if gt.is_file():
        if not pred.is_file():
            raise EvaluationError(f"{gt} is a file, so the prediction must be one too")
        mask = gt.parent / "mask0nocc.png"
        return [(gt.parent.name or gt.stem, pred, gt, mask if mask.is_file() else None)]
    items = []
    for truth in sorted(gt.rglob("disp0GT.pfm")):
        scene = truth.parent.relative_to(gt)
        # disp0.pfm sorts first among disp0*.pfm ('.' before letters, digits and '_')
        candidates = [*sorted((pred / scene).glob("disp0*.pfm")),
                      *sorted((pred / scene).glob("disp0*.png")), pred / f"{scene}.pfm",
                      pred / f"{scene}.png"]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise EvaluationError(f"no prediction for scene {scene} under {pred}")
        mask = truth.parent / "mask0nocc.png"
        items.append((str(scene), found, truth, mask if mask.is_file() else None))
    if not items:
        raise EvaluationError(f"{gt}: no disp0GT.pfm found")
    return items


def evaluate_middlebury(pred: Path, gt: Path, errors_dir: Path | None) -> dict:
    """bad 0.5/1/2/4, avgerr, rms, A50-A99 over all valid GT and non-occluded; scene mean."""
    rows = {"all": [], "noc": []}
    for name, prediction, truth_path, mask_path in middlebury_items(pred, gt):
        estimate, truth = read_disparity(prediction), read_disparity(truth_path)
        if estimate.shape != truth.shape:
            raise EvaluationError(f"{name}: prediction and GT sizes differ")
        rows["all"].append(metrics.middlebury_metrics(estimate, truth))
        if mask_path is not None:
            mask = decode_image(read_file_bytes(mask_path), mask_path)
            non_occluded = (mask if mask.ndim == 2 else mask[:, :, 0]) == 255
            rows["noc"].append(metrics.middlebury_metrics(
                estimate, np.where(non_occluded, truth, np.nan)))
        if errors_dir is not None:
            target = errors_dir / f"{name.replace('/', '_')}.png"
            write_rgb_png(target, error_image(metrics.filled_estimate(estimate), truth))
    result = {region: {k: float(np.mean([r[k] for r in values])) for k in values[0]}
              for region, values in rows.items() if values}
    return result | {"images": len(rows["all"])}


def sceneflow_items(pred: Path, gt: Path) -> list[tuple[str, Path, Path]]:
    """(name, prediction, ground truth .pfm) per image."""
    if gt.is_file():
        return [(gt.stem, pred, gt)]
    pairs = []
    for truth in sorted(gt.rglob("*.pfm")):
        relative = truth.relative_to(gt).with_suffix("")
        found = find_disparity(pred / relative.parent, relative.name)
        if found is None:
            raise EvaluationError(f"no prediction for {relative} under {pred}")
        pairs.append((relative.as_posix(), found, truth))
    if not pairs:
        raise EvaluationError(f"{gt}: no .pfm ground truth found")
    return pairs


def evaluate_sceneflow(pred: Path, gt: Path, errors_dir: Path | None) -> dict:
    """EPE, >1/3/5 px over every valid GT pixel of every image (pixel-weighted)."""
    pairs = sceneflow_items(pred, gt)
    estimates, truths = [], []
    for name, prediction, truth_path in pairs:
        estimate, truth = read_disparity(prediction), np.abs(read_disparity(truth_path))
        if estimate.shape != truth.shape:
            raise EvaluationError(f"{name}: prediction and GT sizes differ")
        estimates.append(metrics.filled_estimate(estimate).ravel())
        truths.append(truth.ravel())
        if errors_dir is not None:
            target = errors_dir / f"{name.replace('/', '_')}.png"
            write_rgb_png(target, error_image(metrics.filled_estimate(estimate), truth))
    return {"all": metrics.endpoint_metrics(np.concatenate(estimates), np.concatenate(truths)),
            "images": len(pairs)}


def evaluate(pred: str | Path, gt: str | Path, benchmark: str,
             errors_dir: str | Path | None = None) -> dict:
    """Score predictions against ground truth; {'noc'|'all': {metric: value}, 'images': n}."""
    pred, gt = Path(pred), Path(gt)
    for path in (pred, gt):
        if not path.exists():
            raise EvaluationError(f"{path}: no such file or folder")
    errors_dir = Path(errors_dir) if errors_dir else None
    if errors_dir is not None:
        errors_dir.mkdir(parents=True, exist_ok=True)
    if benchmark in KITTI_GT:
        return evaluate_kitti(pred, gt, benchmark, errors_dir)
    if benchmark == "middlebury":
        return evaluate_middlebury(pred, gt, errors_dir)
    return evaluate_sceneflow(pred, gt, errors_dir)


# The bad-x share whose sparsification `evaluate_confidence` reports beside the EPE's.
CONFIDENCE_BAD_PX = 2.0


def scored_items(pred: Path, gt: Path, benchmark: str):
    """(name, prediction path or None, loader of the prediction, loader of the ground truth
    over all its valid pixels) per image of the benchmark's layout."""
    if benchmark in KITTI_GT:
        occ_name = KITTI_GT[benchmark][0]
        names, predictions = kitti_items(pred, gt, benchmark)
        return [(Path(n).stem, None, predictions[n],
                 lambda n=n: read_disparity(gt / occ_name / n)) for n in names]
    if benchmark == "middlebury":
        return [(name, p, lambda p=p: read_disparity(p), lambda t=t: read_disparity(t))
                for name, p, t, _ in middlebury_items(pred, gt)]
    return [(name, p, lambda p=p: read_disparity(p), lambda t=t: np.abs(read_disparity(t)))
            for name, p, t in sceneflow_items(pred, gt)]


def confidence_file(confidence: Path, name: str, prediction: Path | None) -> Path:
    """The confidence map of the image `name` (its prediction at `prediction`): `confidence`
    itself when it is a file, else NAME_conf.* in it (or beside the prediction's own name
    there: SCENE/disp0_conf.png), as `batch --confidence` writes them."""
    from stereo_cli.io.files import CONFIDENCE_SUFFIXES

    if confidence.is_file():
        return confidence
    stems = [name] + ([f"{name}/{prediction.stem}", prediction.stem] if prediction else [])
    for stem in stems:
        for suffix in CONFIDENCE_SUFFIXES:
            if (confidence / f"{stem}_conf{suffix}").is_file():
                return confidence / f"{stem}_conf{suffix}"
    raise EvaluationError(f"no confidence map for {name} under {confidence} "
                          f"(looked for {name}_conf.png, .pfm, .npy)")


def evaluate_confidence(pred: str | Path, gt: str | Path, benchmark: str,
                        confidence: str | Path) -> dict:
    """The sparsification of the predictions' errors by their confidence maps, pooled over
    every valid ground-truth pixel of every image (estimates background-interpolated
    first, as the devkits score them): {'epe', 'bad': stereo_cli.confidence.sparsification
    results, 'shares', 'bad_px', 'images'}."""
    from stereo_cli.confidence.sparsification import SHARES, sparsification
    from stereo_cli.io.files import read_confidence

    pred, gt, confidence = Path(pred), Path(gt), Path(confidence)
    for path in (pred, gt, confidence):
        if not path.exists():
            raise EvaluationError(f"{path}: no such file or folder")
    items = scored_items(pred, gt, benchmark)
    if confidence.is_file() and len(items) != 1:
        raise EvaluationError(f"{confidence} is one file, for {len(items)} images: give "
                              "the folder of their confidence maps")
    errors, confidences = [], []
    for name, prediction, load_estimate, load_truth in items:
        estimate, truth = load_estimate(), load_truth()
        reliability = read_confidence(confidence_file(confidence, name, prediction))
        if not estimate.shape == truth.shape == reliability.shape:
            raise EvaluationError(f"{name}: prediction, ground truth and confidence sizes "
                                  "differ")
        valid = np.isfinite(truth)
        errors.append(np.abs(metrics.filled_estimate(estimate) - truth)[valid])
        confidences.append(reliability[valid])
    error, reliability = np.concatenate(errors), np.concatenate(confidences)
    if error.size == 0:
        raise EvaluationError("no pixel with ground truth to score")
    return {"epe": sparsification(error, reliability),
            "bad": sparsification((error > CONFIDENCE_BAD_PX).astype(np.float64) * 100,
                                  reliability),
            "shares": list(SHARES), "bad_px": CONFIDENCE_BAD_PX, "images": len(items)}
