"""Confidence table: how well each method's `--confidence` sorts its pixels from right to
wrong (sparsification: the error of the most confident share), against the optimal order
(the pixels sorted by their true error), the left-right difference alone, SGBM's own mask,
no confidence at all (the pixels in random order), and two oracles that know exactly which
pixels err by more than 1 px (or 2 px) and nothing more: what a perfect detector of the
wrong pixels reaches, the rest of the way to the optimal being the order of the sub-pixel
errors among the right ones.

    python -m bench.confidence [--scenes 32] [--figures docs] [--json]

Rows: `iresnet` (i2), `sgbm-fused` (the default) and `sgbm`, each with those confidences.
Columns: our synthetic validation scenes 0..31 (192x384, pooled; the fit of
export/confidence_fit.py never sees them) and scikit-image's Middlebury motorcycle (used to
evaluate only): the area under the sparsification curve of EPE over kept shares 5..100 %
(AUC, px) and its ratio to the optimal one, the same for bad-2 (%), and on the motorcycle
the bad-2 of the 80 % most confident pixels against the whole map's.  With --figures, the
motorcycle's curves (default method) and its confidence map beside its disparity, as PNGs.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from bench.accuracy import VALIDATION_CROP, motorcycle
from stereo_cli.confidence.features import lr_difference
from stereo_cli.confidence.sparsification import SHARES, sparsification, threshold_oracle
from stereo_cli.consistency import right_view_disparity
from stereo_cli.methods import predict_with_confidence
from stereo_cli.methods.options import ModelOptions
from stereo_cli.methods.classical import classical_estimate

METHODS = ("iresnet", "sgbm-fused", "sgbm")
BAD_PX = 2.0
KEPT_SHARE = 0.8  # --min-confidence at the value that keeps this share of the pixels
# The oracles, by name: they know which pixels err by more than this many px.
ORACLES = {f"knows which err > {t:g} px": t for t in (1.0, 2.0)}
CONFIDENCES = ("ours", "left-right difference", "SGBM's mask", "none", *ORACLES)


def confidences(method, left: np.ndarray, right: np.ndarray, rng: np.random.Generator):
    """(disparity, {confidence name: (H, W) map}) of one pair: ours, the left-right
    difference alone (the method on the mirrored views too), SGBM's own mask, none.  The
    mask's ties (and none's) are broken at random, not in raster order, by adding noise
    smaller than any difference between its values."""
    disparity, ours = predict_with_confidence(method, left, right)
    right_px = right_view_disparity(lambda a, b: method.predict(a, b), left, right)
    noise = rng.uniform(0, 1e-3, ours.shape).astype(np.float32)
    return disparity, {
        "ours": ours,
        "left-right difference": -lr_difference(disparity, right_px),
        "SGBM's mask": classical_estimate(left, right).kept.astype(np.float32) + noise,
        "none": noise}


def scores(error: np.ndarray, confidence: np.ndarray) -> dict:
    """AUC and ratio for EPE and bad-2, and bad-2 of the KEPT_SHARE most confident."""
    epe = sparsification(error, confidence)
    bad = sparsification((error > BAD_PX) * 100.0, confidence)
    order = np.argsort(-confidence, kind="stable")[:int(np.ceil(KEPT_SHARE * error.size))]
    return {"auc": epe["auc"], "optimal": epe["optimal_auc"], "ratio": epe["ratio"],
            "bad_auc": bad["auc"], "bad_ratio": bad["ratio"], "curve": epe["curve"],
            "optimal_curve": epe["optimal"], "bad_kept": float((error[order] > BAD_PX).mean() * 100),
            "bad_all": float((error > BAD_PX).mean() * 100)}


def pooled(method, pairs) -> dict:
    """{confidence name: scores} over every valid pixel of the (left, right, truth) pairs."""
    errors, maps = [], {}
    rng = np.random.default_rng(0)
    for left, right, truth in pairs:
        disparity, found = confidences(method, left, right, rng)
        valid = np.isfinite(truth)
        errors.append(np.abs(disparity - truth)[valid])
        for name, confidence in found.items():
            maps.setdefault(name, []).append(confidence[valid])
    error = np.concatenate(errors)
    for name, threshold in ORACLES.items():
        maps[name] = [threshold_oracle(error, threshold, rng)]
    return {name: scores(error, np.concatenate(values)) for name, values in maps.items()}


def plot_curves(rows: dict, path: Path, size=(640, 400)) -> None:
    """The motorcycle's sparsification curves of the default method as a PNG (OpenCV
    drawing: no plotting library needed)."""
    width, height = size
    image = np.full((height, width, 3), 255, np.uint8)
    left, right, top, bottom = 60, 20, 20, 50
    curves = {"optimal": (rows["ours"]["optimal_curve"], (0, 0, 0)),
              "ours": (rows["ours"]["curve"], (200, 60, 0)),
              "left-right difference": (rows["left-right difference"]["curve"], (0, 140, 0)),
              "SGBM's mask": (rows["SGBM's mask"]["curve"], (0, 100, 220)),
              "none": (rows["none"]["curve"], (150, 150, 150))}
    top_px = max(float(np.max(c)) for c, _ in curves.values()) * 1.5  # room for the legend

    def point(share: float, value: float) -> tuple[int, int]:
        x = left + (share - SHARES[0]) / (SHARES[-1] - SHARES[0]) * (width - left - right)
        y = height - bottom - value / top_px * (height - top - bottom)
        return int(round(x)), int(round(y))
    cv2.line(image, point(SHARES[0], 0), point(SHARES[-1], 0), (0, 0, 0), 1)
    cv2.line(image, point(SHARES[0], 0), point(SHARES[0], top_px), (0, 0, 0), 1)
    for share in (0.05, 0.25, 0.5, 0.75, 1.0):
        x, y = point(share, 0)
        cv2.putText(image, f"{100 * share:.0f}%", (x - 14, y + 18), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for value in np.linspace(0, top_px / 1.5, 5):
        x, y = point(SHARES[0], value)
        cv2.putText(image, f"{value:.1f}", (x - 40, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, "share of pixels kept, most confident first", (left + 120, height - 10),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, "EPE px", (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    for index, (name, (curve, colour)) in enumerate(curves.items()):
        points = np.array([point(s, v) for s, v in zip(SHARES, curve)], np.int32)
        cv2.polylines(image, [points], False, colour, 2, cv2.LINE_AA)
        column, row = divmod(index, 3)
        cv2.putText(image, name, (left + 15 + 230 * column, top + 18 + 20 * row),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.imwrite(str(path), image[:, :, ::-1])


def plot_maps(method, path: Path) -> None:
    """The motorcycle's disparity (turbo) beside its confidence (dark = unsure), at half size,
    each with its scale under it."""
    from stereo_cli.colormap import colorize, legend_bar, robust_range

    left, right, _ = motorcycle()
    disparity, confidence = predict_with_confidence(method, left.astype(np.float32),
                                                    right.astype(np.float32))
    scale = robust_range(disparity)
    grey = np.repeat(np.rint(confidence * 255).astype(np.uint8)[:, :, None], 3, axis=2)
    halves = [cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2),
                         interpolation=cv2.INTER_AREA)
              for image in (colorize(disparity, "turbo", scale), grey)]
    width = halves[0].shape[1]
    both = np.hstack([np.vstack([halves[0], legend_bar(width, "turbo", scale)]),
                      np.vstack([halves[1], legend_bar(width, "gray", (0.0, 1.0), unit="")])])
    cv2.imwrite(str(path), both[:, :, ::-1])


def main() -> None:
    from export.data.synthetic import SceneConfig, validation_scene

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--figures", type=Path, help="write the two PNGs into this folder")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    synthetic = [(s.left.astype(np.float32), s.right.astype(np.float32), s.disparity_px)
                 for s in (validation_scene(i, config) for i in range(args.scenes))]
    moto_left, moto_right, moto_truth = motorcycle()
    moto = [(moto_left.astype(np.float32), moto_right.astype(np.float32), moto_truth)]
    results = {}
    for name in METHODS:
        method = ModelOptions(method=name, runtime="onnxruntime").load()
        results[name] = {"synthetic": pooled(method, synthetic), "motorcycle": pooled(method, moto)}
        if args.figures and name == "sgbm-fused":
            plot_curves(results[name]["motorcycle"], args.figures / "confidence_curves.png")
            plot_maps(method, args.figures / "confidence_motorcycle.png")
    if args.json:
        print(json.dumps({m: {where: {c: {k: v for k, v in s.items() if "curve" not in k}
                                      for c, s in rows.items()} for where, rows in r.items()}
                          for m, r in results.items()}, indent=1))
        return
    print(f"| method | confidence | synthetic AUC EPE (x optimal) | synthetic AUC bad-2 "
          f"(x optimal) | motorcycle AUC EPE (x optimal) | motorcycle AUC bad-2 (x optimal) "
          f"| motorcycle bad-2 of the {100 * KEPT_SHARE:.0f} % kept / all |")
    print("|---|---|---|---|---|---|---|")
    for name, result in results.items():
        for confidence in CONFIDENCES:
            s, m = result["synthetic"][confidence], result["motorcycle"][confidence]
            print(f"| {name} | {confidence} | {s['auc']:.3f} ({s['ratio']:.2f}x) "
                  f"| {s['bad_auc']:.2f} ({s['bad_ratio']:.2f}x) | {m['auc']:.3f} "
                  f"({m['ratio']:.2f}x) | {m['bad_auc']:.2f} ({m['bad_ratio']:.2f}x) "
                  f"| {m['bad_kept']:.1f} / {m['bad_all']:.1f} % |")
        s, m = result["synthetic"]["ours"], result["motorcycle"]["ours"]
        print(f"| {name} | optimal | {s['optimal']:.3f} | | {m['optimal']:.3f} | | |")


if __name__ == "__main__":
    main()
