"""The surface step's first A/B (issue 46): planes fitted region by region to `sgbm-fused`'s
map, the regions cut from a grid by the left view's own edges (OpenCV core only).

    python -m bench.surfaces [--scenes 32] [--cells 8 16 24] [--repeats 5]

Each candidate: the grid's cell size (px).  In each cell, the connected pieces of the
left view that no Canny edge crosses are the regions; each region gets a plane d = a x + b y +
c, fitted by least squares to its pixels that SGBM's left-right check kept, then once again
to those within 1 px of the first fit; where the plane holds at least half of the region's
fused pixels within 1 px (and the fit had at least MIN_FIT_PIXELS pixels), the whole region
takes the plane.  Edge pixels and regions that fail keep the fused map.

The rule, fixed before any candidate was scored (the motorcycle is only reported, never
used to choose):
1. A candidate qualifies if its pooled bad-1 on the synthetic validation scenes is at least
   0.2 points below the default's, its OAK-D photometric error is no more than 1 % above the
   default's, and its step adds at most 10 % to the default's time at 375x1242.
2. Of those, the lowest synthetic bad-1 wins; none qualifying, the default stays as it is.
"""
from __future__ import annotations

import argparse
import statistics

import cv2
import numpy as np

from bench.accuracy import (VALIDATION_CROP, motorcycle, oakd_pairs, photometric_proxy,
                            pooled, scores)
from bench.speed import sample_pair_rgb, time_it
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.methods import FusedMethod
from stereo_cli.network.session import StereoModel

MIN_FIT_PIXELS = 12
INLIER_PX = 1.0
HOLDS_SHARE = 0.5
BAD1_GAIN_POINTS = 0.2
PROXY_SLACK = 0.01
TIME_BUDGET = 0.10


def edge_regions(left_rgb: np.ndarray, cell_px: int) -> np.ndarray:
    """(H, W) int32 labels: 0 on the left view's Canny edges and the grid's lines, else the
    index of the connected piece of a cell the pixel lies in."""
    grey = cv2.cvtColor(np.clip(left_rgb, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    free = cv2.Canny(cv2.GaussianBlur(grey, (3, 3), 0), 40, 120) == 0
    free[::cell_px, :] = False
    free[:, ::cell_px] = False
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    return labels.astype(np.int32)


def region_planes(labels: np.ndarray, disparity_px: np.ndarray, trusted: np.ndarray,
                  rounds: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(planes (R, 3): a, b, c of d = a x + b y + c per label, fit pixel counts (R,)) by least
    squares over the trusted pixels, refitted on those within INLIER_PX."""
    count = int(labels.max()) + 1
    height, width = labels.shape
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    use = trusted & (labels > 0) & np.isfinite(disparity_px)
    planes = np.zeros((count, 3))
    fitted = np.zeros(count)
    for _ in range(rounds):
        label, xs, ys, ds = labels[use], x[use], y[use], disparity_px[use]
        sums = {name: np.bincount(label, weights, count) for name, weights in
                (("1", np.ones_like(xs)), ("x", xs), ("y", ys), ("xx", xs * xs),
                 ("xy", xs * ys), ("yy", ys * ys), ("d", ds), ("xd", xs * ds),
                 ("yd", ys * ds))}
        normal = np.stack([np.stack([sums["xx"], sums["xy"], sums["x"]], -1),
                           np.stack([sums["xy"], sums["yy"], sums["y"]], -1),
                           np.stack([sums["x"], sums["y"], sums["1"]], -1)], -2)
        right = np.stack([sums["xd"], sums["yd"], sums["d"]], -1)
        solvable = (sums["1"] >= MIN_FIT_PIXELS) & (np.abs(np.linalg.det(normal)) > 1e-6)
        planes[:] = 0
        planes[solvable] = np.linalg.solve(normal[solvable], right[solvable][..., None])[..., 0]
        fitted = np.where(solvable, sums["1"], 0)
        plane = planes.astype(np.float32)[labels]
        plane_d = plane[..., 0] * x + plane[..., 1] * y + plane[..., 2]
        use = use & (np.abs(plane_d - disparity_px) <= INLIER_PX)
    return planes, fitted


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int) -> np.ndarray:
    """The fused map with each region that a plane holds replaced by the plane."""
    labels = edge_regions(left_rgb, cell_px)
    planes, fitted = region_planes(labels, fused_px, kept)
    height, width = labels.shape
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    plane = planes.astype(np.float32)[labels]
    plane_d = plane[..., 0] * x + plane[..., 1] * y + plane[..., 2]
    holds = np.abs(plane_d - fused_px) <= INLIER_PX
    count = len(planes)
    share = np.bincount(labels.ravel(), holds.ravel(), count) / \
        np.maximum(np.bincount(labels.ravel(), None, count), 1)
    takes = (fitted >= MIN_FIT_PIXELS) & (share >= HOLDS_SHARE)
    takes[0] = False
    return np.where(takes[labels], plane_d, fused_px).astype(np.float32)


class SurfaceMethod:
    """sgbm-fused, then surfaces_fitted with `cell_px` (None: the default as it is)."""

    def __init__(self, network: StereoModel, cell_px: int | None):
        self.fused_method, self.cell_px = FusedMethod(network), cell_px

    def predict(self, left, right):
        left, right = left.astype(np.float32), right.astype(np.float32)
        fused, classical = self.fused_method.fused(left, right)
        if self.cell_px is None:
            return fused
        return surfaces_fitted(left, fused, classical.kept, self.cell_px)


def candidate_rows(model: StereoModel, cells: list[int], scene_count: int,
                   repeats: int) -> list[dict]:
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    synthetic = [(s.left, s.right, s.disparity_px)
                 for s in (validation_scene(i, config) for i in range(scene_count))]
    moto_left, moto_right, moto_truth = motorcycle()
    pairs = oakd_pairs()
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    plain = FusedMethod(model)
    default_s = statistics.median(time_it(lambda: plain.fused(desk_left, desk_right),
                                          repeats))
    fused, classical = plain.fused(desk_left, desk_right)
    rows = []
    for cell in [None, *cells]:
        method = SurfaceMethod(model, cell)
        step_s = statistics.median(time_it(
            lambda: surfaces_fitted(desk_left, fused, classical.kept, cell), repeats)) \
            if cell else 0.0
        rows.append({"cell": cell, "synthetic": pooled(synthetic, method.predict),
                     "oakd": photometric_proxy(pairs, method.predict) if pairs else None,
                     "motorcycle": scores(method.predict(moto_left, moto_right), moto_truth),
                     "default_s": default_s, "step_s": step_s})
        print(row_line(rows[-1]), flush=True)
    return rows


def winner(rows: list[dict]) -> dict:
    """The rule of this module's docstring: the default unless a candidate qualifies."""
    plain = rows[0]

    def qualifies(row):
        proxy_ok = plain["oakd"] is None or \
            row["oakd"]["error"] <= plain["oakd"]["error"] * (1 + PROXY_SLACK)
        return (row["synthetic"]["bad1"] <= plain["synthetic"]["bad1"] - BAD1_GAIN_POINTS
                and proxy_ok and row["step_s"] <= TIME_BUDGET * row["default_s"])
    qualified = [row for row in rows[1:] if qualifies(row)]
    return min(qualified, key=lambda row: row["synthetic"]["bad1"]) if qualified else plain


def row_line(row: dict) -> str:
    s, m, o = row["synthetic"], row["motorcycle"], row["oakd"]
    proxy = f"{o['error']:.3f} | {o['consistent']:.1f}" if o else "- | -"
    name = f"cells {row['cell']} px" if row["cell"] else "sgbm-fused as it is"
    return (f"| {name} | {s['epe']:.3f} | {s['bad1']:.2f} | {proxy} | {m['epe']:.3f} | "
            f"{m['bad2']:.2f} | {row['step_s'] * 1000:.0f} ms of {row['default_s']:.2f} s |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--cells", type=int, nargs="+", default=[8, 16, 24])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    model = StereoModel(None, threads=args.threads, runtime="onnxruntime")
    print("| candidate | synthetic EPE | bad-1 | OAK-D error | consistent % | motorcycle EPE "
          "(reported only) | bad-2 | step time at 375x1242 |")
    print("|---|---|---|---|---|---|---|---|")
    rows = candidate_rows(model, args.cells, args.scenes, args.repeats)
    best = winner(rows)
    chosen = f"cells of {best['cell']} px" if best["cell"] else "none (the default as it is)"
    print(f"\nthe rule's winner: {chosen}")


if __name__ == "__main__":
    main()
