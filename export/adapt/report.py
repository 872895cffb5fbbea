"""The report: proxies of an estimate's quality without ground truth (agreement with SGBM,
photometric error, left-right consistency; EPE and bad-2 where ground truth lies beside a
pair), before and after, of the network and of sgbm-fused with it."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from export.adapt.network import estimate
from export.adapt.recipe import AGREEMENT_PX, BAD_PX, AdaptPair
from stereo_cli.consistency import disagreement, reconstruction_error


def pair_proxies(pair: AdaptPair, left_px: np.ndarray, right_px: np.ndarray) -> dict:
    """What says, without ground truth, how good a pair's estimate is: 'sgbm_agreement' (% of
    SGBM's left-right-consistent pixels within 1 px of it), 'photometric' (mean |left -
    right(x - d)| grey levels over the pixels the right view's estimate confirms within 1 px)
    and 'consistent' (% of pixels it confirms); with ground truth also 'epe' and 'bad2'."""
    labelled = np.isfinite(pair.labels)
    agreed = disagreement(left_px, right_px) <= AGREEMENT_PX
    error = reconstruction_error(pair.left.mean(axis=2), pair.right.mean(axis=2), left_px)
    found = {"sgbm_agreement": 100 * float(np.mean(np.abs(left_px - pair.labels)[labelled]
                                                    <= AGREEMENT_PX)) if labelled.any()
             else float("nan"),
             "photometric": float(error[agreed].mean()) if agreed.any() else float("nan"),
             "consistent": 100 * float(agreed.mean())}
    if pair.truth is not None:
        valid = np.isfinite(pair.truth)
        wrong = np.abs(left_px - pair.truth)[valid]
        found["epe"] = float(wrong.mean())
        found["bad2"] = 100 * float(np.mean(wrong > BAD_PX))
    return found


def mean_proxies(rows: list[dict]) -> dict:
    """Each proxy's mean over the pairs' rows (a pair without ground truth has no 'epe')."""
    names = {name for row in rows for name in row}
    return {name: float(np.nanmean([row[name] for row in rows if name in row]))
            for name in sorted(names)}


def proxies(model, pairs: list[AdaptPair], iterations: int) -> dict:
    """The pairs' proxies (pair_proxies) of the model, each the mean over the pairs; {} for
    no pairs."""
    return mean_proxies([pair_proxies(p, estimate(model, p, iterations),
                                      estimate(model, p, iterations, mirrored=True))
                         for p in pairs])


def predict_proxies(predict, pairs: list[AdaptPair]) -> dict:
    """The same of a method, `predict(left, right)` -> (H, W) px (the right view's estimate:
    the method on the mirrored pair)."""
    from stereo_cli.consistency import right_view_disparity

    return mean_proxies([pair_proxies(p, predict(p.left, p.right),
                                      right_view_disparity(predict, p.left, p.right))
                         for p in pairs])


def fused_proxies(graph: Path, pairs: list[AdaptPair]) -> dict:
    """predict_proxies of `--method sgbm-fused --model GRAPH`."""
    from stereo_cli.methods import FusedMethod
    from stereo_cli.network.session import StereoModel

    if not pairs:
        return {}
    return predict_proxies(FusedMethod(StereoModel(str(graph), runtime="onnxruntime")).predict,
                           pairs)


def starting_fused_proxies(model, checkpoint: dict, iterations: int,
                           held_out: list[AdaptPair], trained: list[AdaptPair]) -> dict:
    """fused_proxies before adapting: over the starting model's graph, exported to a
    temporary folder (a --from checkpoint need not have graphs)."""
    import tempfile

    from export.onnx_export import export_graph, graph_metadata

    with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's notes
        graph = export_graph(model.eval(), iterations, Path(folder) / "start.onnx",
                             graph_metadata(model, iterations, checkpoint))
        model.train()
        return {"held_out": fused_proxies(graph, held_out),
                "adapted_on": fused_proxies(graph, trained)}


REPORT_ROWS = (("sgbm_agreement", "agreement with SGBM's confident pixels (% within 1 px)"),
               ("photometric", "photometric error (grey levels)"),
               ("consistent", "left-right consistent (%)"),
               ("epe", "EPE (px), ground truth"), ("bad2", "bad-2 (%), ground truth"))


def report_table(report: dict) -> str:
    """The report's proxies before and after as one markdown table: the adapted model's,
    then sgbm-fused's with it (a network's report)."""
    lines = ["| | held out, before | held out, after | adapted on, before | adapted on, after |",
             "|---|---|---|---|---|"]
    parts = [(f"{report['method']}: ", report)]
    if "sgbm_fused" in report:
        parts.append(("sgbm-fused: ", report["sgbm_fused"]))
    for prefix, scores in parts:
        for name, label in REPORT_ROWS:
            cells = [scores[part][when].get(name) for part in ("held_out", "adapted_on")
                     for when in ("before", "after")]
            if all(c is None for c in cells):
                continue
            lines.append(f"| {prefix}{label} | " + " | ".join("" if c is None else f"{c:.2f}"
                                                                for c in cells) + " |")
    return "\n".join(lines)
