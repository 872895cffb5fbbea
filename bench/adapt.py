"""What `python -m export.adapt` gains, beside SGBM:

    python -m bench.adapt [--minutes 10] [--only motorcycle|oakd] [--threads N]

(a) The Middlebury motorcycle (scikit-image), adapted on its own two images (its ground truth
    only scores): EPE and bad-2 before and after, for `iresnet` and the default method with
    the adapted network, against SGBM.
(b) The OAK-D pairs beside the checkout: adapted on the first 8 by name, the other 4 scored
    with the proxies (agreement with SGBM's confident pixels, photometric error, left-right
    consistent share), before and after, against SGBM's own.
(c) Our synthetic validation scenes (bench.accuracy's) before and after: what is forgotten.
Each adaptation runs the command itself (its default recipe) into a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.accuracy import VALIDATION_CROP, motorcycle, pooled, scores
from bench.variants import REAL_CALIBRATION
from export.adapt import AdaptPair, predict_proxies, sgbm_labels
from stereo_cli.methods import ClassicalMethod, FusedMethod
from stereo_cli.runs.pairs import find_pairs
from stereo_cli.network.session import StereoModel, bundled_model_path

ROOT = Path(__file__).resolve().parent.parent
OAKD_ADAPTED = 8  # the first 8 OAK-D pairs by name are adapted on, the other 4 scored


def run_adapt(input_path: Path, out_dir: Path, minutes: float, holdout: int,
              threads: int | None) -> dict:
    """The command on `input_path`; its report."""
    command = [sys.executable, "-m", "export.adapt", str(input_path), "-o", str(out_dir),
               "--minutes", str(minutes), "--holdout", str(holdout), "--no-progress"]
    if threads:
        command += ["--threads", str(threads)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if result.returncode:
        raise SystemExit(f"export.adapt failed:\n{result.stderr[-3000:]}")
    return json.loads((out_dir / "report.json").read_text())


def methods_of(graph: Path | None) -> dict:
    """{'iresnet': ..., 'sgbm-fused': ...} (left, right) -> disparity functions of a graph
    (the shipped i2 for None)."""
    model = StereoModel(str(graph) if graph else str(bundled_model_path(2)),
                        runtime="onnxruntime")
    fused = FusedMethod(model)
    return {"iresnet": lambda l, r: model.predict(l, r),
            "sgbm-fused": lambda l, r: fused.predict(l, r)}


def sgbm(left, right):
    return ClassicalMethod().predict(left, right)


def motorcycle_rows(work: Path, minutes: float, threads: int | None) -> tuple[list, dict]:
    import cv2

    left, right, truth = motorcycle()
    scene = work / "motorcycle"
    scene.mkdir()
    for name, image in (("im0.png", left), ("im1.png", right)):
        cv2.imwrite(str(scene / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    report = run_adapt(scene, work / "moto-adapted", minutes, 0, threads)
    graph = work / "moto-adapted" / "iresnet-eighth-i2.onnx"
    left, right = left.astype(np.float32), right.astype(np.float32)
    rows = []
    for name, run in (("before", methods_of(None)), ("after", methods_of(graph))):
        for method, predict in run.items():
            rows.append((f"{method}, {name}", scores(predict(left, right), truth)))
    rows.append(("sgbm", scores(sgbm(left, right), truth)))
    return rows, report


def oakd_rows(work: Path, minutes: float, threads: int | None) -> tuple[list, dict] | None:
    if not REAL_CALIBRATION.is_dir():
        return None
    pairs = find_pairs(REAL_CALIBRATION)
    listing = work / "oakd.txt"
    listing.write_text("".join(f"{p.left} {p.right}\n" for p in pairs))
    report = run_adapt(listing, work / "oakd-adapted", minutes, len(pairs) - OAKD_ADAPTED,
                       threads)
    from stereo_cli.io.files import read_image_rgb
    held_out = []
    for pair in pairs[OAKD_ADAPTED:]:
        left, right = read_image_rgb(pair.left), read_image_rgb(pair.right)
        held_out.append(AdaptPair(pair.key, left, right, labels=sgbm_labels(left, right)))
    graph = work / "oakd-adapted" / "iresnet-eighth-i2.onnx"
    rows = []
    runs = [(f"{m}, {when}", f) for when, graph_path in (("before", None), ("after", graph))
            for m, f in methods_of(graph_path).items()] + [("sgbm", sgbm)]
    for name, predict in runs:
        rows.append((name, predict_proxies(predict, held_out)))
    return rows, report


def synthetic_scores(graph: Path | None, count: int = 32) -> dict:
    from export.data.synthetic import SceneConfig, validation_scene

    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    scenes = [validation_scene(i, config) for i in range(count)]
    return pooled([(s.left, s.right, s.disparity_px) for s in scenes],
                  methods_of(graph)["iresnet"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--only", choices=("motorcycle", "oakd"))
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        adapted = {}
        if args.only in (None, "motorcycle"):
            rows, report = motorcycle_rows(work, args.minutes, args.threads)
            adapted["motorcycle"] = (work / "moto-adapted" / "iresnet-eighth-i2.onnx", report)
            print(f"(a) motorcycle, adapted on its own pair: {report['steps']} steps, "
                  f"{report['minutes']:.1f} min\n")
            print("| run | EPE (px) | bad-2 (%) |\n|---|---|---|")
            for name, found in rows:
                print(f"| {name} | {found['epe']:.2f} | {found['bad2']:.1f} |")
            print()
        if args.only in (None, "oakd"):
            found = oakd_rows(work, args.minutes, args.threads)
            if found is None:
                print("(b) OAK-D: the pairs are not beside the checkout\n")
            else:
                rows, report = found
                adapted["OAK-D"] = (work / "oakd-adapted" / "iresnet-eighth-i2.onnx", report)
                print(f"(b) OAK-D, adapted on {OAKD_ADAPTED} pairs, the other "
                      f"{len(report['held_out_pairs'])} scored: {report['steps']} steps, "
                      f"{report['minutes']:.1f} min\n")
                print("| run | agreement with SGBM (% within 1 px) | photometric error | "
                      "left-right consistent (%) |\n|---|---|---|---|")
                for name, proxy in rows:
                    print(f"| {name} | {proxy['sgbm_agreement']:.1f} | "
                          f"{proxy['photometric']:.2f} | {proxy['consistent']:.1f} |")
                print()
        print("(c) synthetic validation (iresnet i2, 32 scenes)\n")
        print("| model | EPE (px) | >1 px (%) | >3 px (%) |\n|---|---|---|---|")
        for name, graph in [("shipped", None)] + [(f"adapted on the {k}", v[0])
                                                   for k, v in adapted.items()]:
            found = synthetic_scores(graph)
            print(f"| {name} | {found['epe']:.3f} | {found['bad1']:.1f} | {found['bad3']:.1f} |")


if __name__ == "__main__":
    main()
