"""The surface step's A/Bs (issue 46): planes fitted region by region to `sgbm-fused`'s
map, the regions cut from a grid by the left view's own edges (OpenCV core only).

    python -m bench.surfaces [--scenes 32] [--first-scene 200] [--cells 8 16 24:occluded]
                             [--repeats 5] [--labels NPZ]

Each candidate: the grid's cell size (px) and the switch rule (planes_taken: all, far,
untrusted, occluded).  In each cell, the connected pieces of the
left view that no Canny edge crosses are the regions; each region gets a plane d = a x + b y +
c, fitted by least squares to its pixels that SGBM's left-right check kept, then once again
to those within 1 px of the first fit; where the plane holds at least half of the region's
fused pixels within 1 px (and the fit had at least MIN_FIT_PIXELS pixels), the whole region
takes the plane.  Edge pixels and regions that fail keep the fused map.

The rule, fixed before any candidate was scored (the motorcycle is only reported, never
used to choose).  The second A/B's (2026-12-22, fifth session), over validation scenes
200..231, which no earlier choice saw:
1. A candidate qualifies if its pooled bad-1 on the synthetic validation scenes is at least
   0.2 points below the default's, its OAK-D photometric error is no higher than the
   default's (PROXY_SLACK 0: issue 46 asks for the proxies no worse), and its step adds at
   most 10 % to the default's time at 375x1242.
2. Of those, the lowest synthetic bad-1 wins; none qualifying, the default stays as it is.
(The first A/B, over scenes 0..31, allowed the OAK-D error 1 % above the default's: its
winner, 32 px, raised it 0.8 % and was not shipped.)

The third A/B's rule (2026-12-22, fifth session, written before it was scored), over
validation scenes 264..295 (`--first-scene 264 --baseline 16`): the default is now
`sgbm-fused` with its 16 px surfaces (`--baseline 16`, the first row); the candidates are the
`merged` rule (merged_planes_taken: neighbouring regions across a grid line whose planes
agree share one plane) at 12, 16 and 24 px.  Rules 1 and 2 as above, against the first row,
the time being what a candidate adds to the default's own step, at most 10 % of the
default's time with its step.  The session's one model ship (the confidence refit that a
change of the default needs) being spent, a winner is recorded for the next session, not
shipped in this one.

The fourth A/B's rule (2026-12-22, sixth session, written before it was scored), over fresh
validation scenes 296..327 (`--first-scene 296 --baseline 16`): the candidates change which
pixels the planes are fitted to, the switch staying `all`: `allfit`, every pixel of the
fused map (the network's guesses in SGBM's holes too, as the issue's first measurement
did), and `weighted`, SGBM's kept pixels at weight 1 and the rest at HOLE_WEIGHT (a fit
weighted by the simplest confidence there is), each at 16 and 24 px.  Rules 1 and 2 as
above, against the first row (the default with its 16 px step), the time being what a
candidate adds to the default's own step.  A winner changes the default, and so ships with
the confidence refit it needs (this session's one model ship).

The fifth A/B's rule (2026-12-22, seventh session, written before it was scored), over fresh
validation scenes 328..359 (`--first-scene 328 --baseline 16`): the candidates gate the `all`
switch by a data term (bench/surface_gates.py): of a held region, the pixels its plane moves
by more than 1 px take the plane only where the plane's mean matching cost over them is no
higher than the fused map's, by the `photo` or the `census` cost, each at 16 and 24 px.  Rules 1 and 2 as above, against the first row,
the time being what a candidate adds to the default's own step; and because the `photo` cost
measures nearly what the OAK-D photometric error does, a gated candidate must also keep the
OAK-D consistent share no lower than the default's.  A winner changes the default and ships
with the confidence refit it needs (this session's one model ship).

The sixth A/B's rule (2026-12-22, seventh session, written before it was scored), over fresh
validation scenes 360..391 (`--first-scene 360 --baseline 16`): the `all` switch with the
share of its region a plane must hold raised from 0.5 to 0.6, 0.7 or 0.8 (`holds60` ..
`holds80`), at 16 and 24 px.  Rules 1 and 2 as above, against the first row, the time being
what a candidate adds to the default's own step.  A winner changes the default and ships with
the confidence refit it needs (this session's one model ship).
"""
from __future__ import annotations

import argparse
import statistics

import cv2
import numpy as np

from bench.accuracy import (VALIDATION_CROP, motorcycle, oakd_pairs, photometric_proxy,
                            pooled, scores)
from bench.speed import sample_pair_rgb, time_it
from bench.surface_gates import GATE_COSTS, gated_planes_taken
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.methods import FusedMethod
from stereo_cli.methods.surfaces import (HOLDS_SHARE, INLIER_PX, edge_regions, inlier_sums,
                                         plane_disparity, plane_fits, regions_held,
                                         solved_planes, surfaces_taken)
from stereo_cli.network.session import StereoModel

BAD1_GAIN_POINTS = 0.2
PROXY_SLACK = 0.0
TIME_BUDGET = 0.10
# The second A/B's scenes: never scored before (the first A/B took 0..31, the confidence fit
# takes 32 on), so that a candidate seen to do well there is scored afresh.
FRESH_FIRST_SCENE = 200
HOLDS_RULES = {"holds60": 0.6, "holds70": 0.7, "holds80": 0.8}  # the sixth A/B's shares
SWITCH_RULES = ("all", "far", "untrusted", "occluded", "merged", "allfit", "weighted",
                *GATE_COSTS, *HOLDS_RULES)
HOLE_WEIGHT = 0.25  # the `weighted` fit's weight of a pixel SGBM's check did not keep
MIN_BORDER_PIXELS = 4  # of a shared border across a grid line, for two regions to merge
OCCLUSION_MARGIN_PX = 2.0  # how much wider than its two sides' jump an occluded run may be


def planes_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                 rule: str = "all") -> np.ndarray:
    """stereo_cli.methods.surfaces' fit and switch over given regions (labels, 0: none).
    Which pixels of a region its plane holds take the plane: `all` of them (the step as it
    ships, surfaces_taken); the `far` ones (no more than 1 px nearer than the fused map: a
    fattened foreground goes back, the background is not pulled forward); the `untrusted`
    ones (those SGBM's check did not keep); `occluded`: all, then the occluded runs
    given the background's plane (occlusions_filled).  `allfit` and `weighted` switch as
    `all` does, with planes fitted to every pixel, or to the kept ones at weight 1 and the
    rest at HOLE_WEIGHT.  `holds60` .. `holds80` switch as `all` with the share of a region
    its plane must hold at 0.6 .. 0.8 instead of HOLDS_SHARE."""
    if rule == "all" or rule in HOLDS_RULES:
        return surfaces_taken(labels, fused_px, kept, HOLDS_RULES.get(rule, HOLDS_SHARE))
    if rule == "allfit":
        return surfaces_taken(labels, fused_px, np.isfinite(fused_px))
    if rule == "weighted":
        return surfaces_taken(labels, fused_px, np.where(kept, 1.0, HOLE_WEIGHT))
    planes, fitted = plane_fits(labels, fused_px, kept)
    plane_d = plane_disparity(labels, planes)
    held = regions_held(labels, plane_d, fitted, fused_px)[labels]
    if rule == "occluded":
        surfaced = np.where(held, np.maximum(plane_d, 0), fused_px).astype(np.float32)
        return occlusions_filled(labels, planes, held, surfaced, kept)
    switch = held & ((plane_d <= fused_px + INLIER_PX) if rule == "far" else ~kept)
    return np.where(switch, plane_d, fused_px).astype(np.float32)


def row_neighbours(taken: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) int64 each: the column of the nearest `taken` pixel at or left of each pixel
    on its row (-1: none), and at or right of it (W: none)."""
    width = taken.shape[1]
    columns = np.arange(width)
    left_x = np.maximum.accumulate(np.where(taken, columns, -1), axis=1)
    right_x = np.minimum.accumulate(np.where(taken, columns, width)[:, ::-1], axis=1)[:, ::-1]
    return left_x, right_x


def occlusions_filled(labels: np.ndarray, planes: np.ndarray, taken: np.ndarray,
                      surfaced_px: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """The `occluded` rule's second half: surfaced_px (H, W) float32 with its occluded runs
    given the background's plane, as in SPS-Stereo's occlusion boundaries: in the left view a
    surface nearer than its neighbour hides the run of the neighbour just left of it from the
    right view.  So a run of pixels on a row that SGBM did not keep and no plane took
    (`taken`: the pixels that took their region's plane), with a taken region on each side,
    is occluded where, at each of its pixels, the left side's plane is farther than the right
    side's by more than INLIER_PX and the run is no wider than that jump plus
    OCCLUSION_MARGIN_PX; it takes the left (background) side's plane."""
    height, width = labels.shape
    left_x, right_x = row_neighbours(taken)
    rows = np.arange(height)[:, None]
    x = np.arange(width, dtype=np.float32)[None, :]
    y = np.arange(height, dtype=np.float32)[:, None]

    def side_plane(side_x):
        plane = planes.astype(np.float32)[labels[rows, np.clip(side_x, 0, width - 1)]]
        return plane[..., 0] * x + plane[..., 1] * y + plane[..., 2]
    background_px, foreground_px = side_plane(left_x), side_plane(right_x)
    jump_px = foreground_px - background_px
    run_px = right_x - left_x - 1
    occluded = (~kept & ~taken & (left_x >= 0) & (right_x < width) & (jump_px > INLIER_PX)
                & (run_px <= jump_px + OCCLUSION_MARGIN_PX))
    return np.where(occluded, background_px, surfaced_px).astype(np.float32)


def border_pairs(labels: np.ndarray, cell_px: int) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(a, b, where): for each pixel of the grid's lines with a region on both sides across
    it (left and right of a column line, above and below a row line), the two labels, and
    the pixel's (rows, columns)."""
    height, width = labels.shape
    firsts, seconds, rows, columns = [], [], [], []
    for line in range(cell_px, width - 1, cell_px):
        firsts.append(labels[:, line - 1]), seconds.append(labels[:, line + 1])
        rows.append(np.arange(height)), columns.append(np.full(height, line))
    for line in range(cell_px, height - 1, cell_px):
        firsts.append(labels[line - 1]), seconds.append(labels[line + 1])
        rows.append(np.full(width, line)), columns.append(np.arange(width))
    a, b = np.concatenate(firsts), np.concatenate(seconds)
    y, x = np.concatenate(rows), np.concatenate(columns)
    both = (a > 0) & (b > 0) & (a != b) & (labels[y, x] == 0)
    return a[both], b[both], (y[both], x[both])


def merged_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(count,) int: each label's component (its smallest label) over the pairs (a, b)."""
    component = np.arange(count)
    while True:
        low = np.minimum(component[a], component[b])
        before = component.copy()
        np.minimum.at(component, a, low)
        np.minimum.at(component, b, low)
        component = component[component]
        if np.array_equal(component, before):
            return component


def merged_planes_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                        cell_px: int) -> np.ndarray:
    """The `merged` rule: the regions' planes as surfaces.plane_fits makes them; then held
    regions on the two sides of a grid line whose planes agree within INLIER_PX on at least
    HOLDS_SHARE of their shared border (MIN_BORDER_PIXELS or more) are joined, and each
    joined set gets one plane from all its members' inlier sums; a region takes the joined
    plane where that holds it (else its own), and a grid-line pixel between two members of
    one set takes the set's plane."""
    count = int(labels.max()) + 1
    sums = inlier_sums(labels, fused_px, kept)
    planes, fitted = solved_planes(sums)
    own_px = plane_disparity(labels, planes)
    held = regions_held(labels, own_px, fitted, fused_px)
    a, b, (y, x) = border_pairs(labels, cell_px)

    def at(plane_table, which, on=slice(None)):
        return (plane_table[which, 0] * x[on] + plane_table[which, 1] * y[on]
                + plane_table[which, 2])
    agree = held[a] & held[b] & (np.abs(at(planes, a) - at(planes, b)) <= INLIER_PX)
    pair = np.minimum(a, b) * count + np.maximum(a, b)
    keys, inverse = np.unique(pair, return_inverse=True)
    shared = np.bincount(inverse, minlength=len(keys))
    agreeing = np.bincount(inverse, agree, len(keys))
    joined = (shared >= MIN_BORDER_PIXELS) & (agreeing >= HOLDS_SHARE * shared)
    component = merged_components(count, keys[joined] // count, keys[joined] % count)
    joint = np.zeros_like(sums)
    np.add.at(joint, component, np.where(held[:, None], sums, 0))
    joint_planes, joint_fitted = solved_planes(joint)
    joint_px = plane_disparity(labels, joint_planes[component])
    joint_held = regions_held(labels, joint_px, joint_fitted[component], fused_px) & held
    out = np.where(held[labels], own_px, fused_px)
    out = np.where(joint_held[labels], joint_px, out)
    line = (component[a] == component[b]) & joint_held[a] & joint_held[b]
    out[y[line], x[line]] = at(joint_planes[component], a[line], line)
    return np.maximum(out, 0).astype(np.float32)


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int, rule: str = "all", right_rgb: np.ndarray | None = None
                    ) -> np.ndarray:
    """The fused map with each region that a plane holds replaced by the plane (its pixels
    as `rule` says, planes_taken; a GATE_COSTS rule: gated_planes_taken, with the right
    view)."""
    labels = edge_regions(left_rgb, cell_px)
    if rule in GATE_COSTS:
        return gated_planes_taken(labels, fused_px, kept, left_rgb, right_rgb, rule)
    if rule == "merged":
        return merged_planes_taken(labels, fused_px, kept, cell_px)
    return planes_taken(labels, fused_px, kept, rule)


def image_key(left_rgb: np.ndarray) -> str:
    import hashlib
    return hashlib.sha1(np.clip(left_rgb, 0, 255).astype(np.uint8).tobytes()).hexdigest()


class SurfaceMethod:
    """sgbm-fused, then surfaces_fitted with `cell_px` (None: the default as it is), or over
    the stored superpixels `labels` ({image_key: labels}) of a `--labels` candidate."""

    def __init__(self, network: StereoModel, cell_px: int | None, labels: dict | None = None,
                 rule: str = "all"):
        self.fused_method = FusedMethod(network, surface_cell_px=None)
        self.cell_px, self.labels = cell_px, labels
        self.rule = rule

    def predict(self, left, right):
        left, right = left.astype(np.float32), right.astype(np.float32)
        fused, classical = self.fused_method.fused(left, right)
        if self.labels is not None:
            return planes_taken(self.labels[image_key(left)], fused, classical.kept,
                                self.rule)
        if self.cell_px is None:
            return fused
        return surfaces_fitted(left, fused, classical.kept, self.cell_px, self.rule, right)


def scored_images(scene_count: int, first_scene: int = 0) -> dict[str, np.ndarray]:
    """Every left view a candidate's regions are made of, by name: the synthetic scenes, the
    motorcycle, the OAK-D pairs' left views and mirrored right views (the photometric proxy
    runs both), and the desk pair at 375x1242 (the timing)."""
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    images = {f"syn{i}": validation_scene(i, config).left for i in range(first_scene, first_scene + scene_count)}
    images["moto"] = motorcycle()[0]
    for index, (left, right) in enumerate(oakd_pairs()):
        images[f"oakd{index}L"], images[f"oakd{index}R"] = left, right[:, ::-1]
    images["desk"] = sample_pair_rgb(375, 1242)[0]
    return {name: np.ascontiguousarray(np.clip(image, 0, 255).astype(np.uint8))
            for name, image in images.items()}


def stored_label_sets(labels_path, images: dict) -> dict[str, dict]:
    """{variant: {image_key: labels}} of bench.superpixel_labels' file."""
    sets: dict[str, dict] = {}
    with np.load(labels_path) as stored:
        for entry in stored.files:
            variant, name = entry.split("/")
            sets.setdefault(variant, {})[image_key(images[name])] = stored[entry]
    return sets


def candidate_rows(model: StereoModel, cells: list[str], scene_count: int,
                   repeats: int, label_sets: dict | None = None,
                   first_scene: int = 0, baseline: str | None = None) -> list[dict]:
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    synthetic = [(s.left, s.right, s.disparity_px)
                 for s in (validation_scene(i, config) for i in range(first_scene, first_scene + scene_count))]
    moto_left, moto_right, moto_truth = motorcycle()
    pairs = oakd_pairs()
    desk_left, desk_right = sample_pair_rgb(375, 1242)
    plain = FusedMethod(model, surface_cell_px=None)
    default_s = statistics.median(time_it(lambda: plain.fused(desk_left, desk_right),
                                          repeats))
    fused, classical = plain.fused(desk_left, desk_right)
    rows = []
    first = (*cell_rule(baseline), None) if baseline else (None, "all", None)
    candidates = [first, *((*cell_rule(cell), None) for cell in cells),
                  *((name, "all", labels) for name, labels in (label_sets or {}).items())]
    for cell, rule, labels in candidates:
        method = SurfaceMethod(model, cell if labels is None else None, labels, rule)
        if labels is not None:  # the fit alone: the superpixels' time is the helper's
            desk_labels = labels[image_key(desk_left)]
            step_s = statistics.median(time_it(
                lambda: planes_taken(desk_labels, fused, classical.kept), repeats))
        else:
            step_s = statistics.median(time_it(
                lambda: surfaces_fitted(desk_left, fused, classical.kept, cell, rule,
                                        desk_right),
                repeats)) if cell else 0.0
        rows.append({"cell": cell, "rule": rule, "synthetic": pooled(synthetic, method.predict),
                     "oakd": photometric_proxy(pairs, method.predict) if pairs else None,
                     "motorcycle": scores(method.predict(moto_left, moto_right), moto_truth),
                     "default_s": default_s, "step_s": step_s})
        print(row_line(rows[-1]), flush=True)
    return rows


def cell_rule(text: str) -> tuple[int, str]:
    """--cells' "N" or "N:RULE" (a rule of SWITCH_RULES) as (N, rule)."""
    cell, _, rule = text.partition(":")
    if (rule or "all") not in SWITCH_RULES:
        raise SystemExit(f"{text}: the rules are {', '.join(SWITCH_RULES)}")
    return int(cell), rule or "all"


def winner(rows: list[dict]) -> dict:
    """The rule of this module's docstring: the default (rows[0]; its step, if it has one,
    is part of its time) unless a candidate qualifies."""
    plain = rows[0]

    def qualifies(row):
        proxy_ok = plain["oakd"] is None or (
            row["oakd"]["error"] <= plain["oakd"]["error"] * (1 + PROXY_SLACK)
            and (row["rule"] not in GATE_COSTS  # the fifth A/B's added condition
                 or row["oakd"]["consistent"] >= plain["oakd"]["consistent"]))
        added_s = row["step_s"] - plain["step_s"]  # over the default's own step, if any
        return (row["synthetic"]["bad1"] <= plain["synthetic"]["bad1"] - BAD1_GAIN_POINTS
                and proxy_ok
                and added_s <= TIME_BUDGET * (row["default_s"] + plain["step_s"]))
    qualified = [row for row in rows[1:] if qualifies(row)]
    return min(qualified, key=lambda row: row["synthetic"]["bad1"]) if qualified else plain


def row_line(row: dict) -> str:
    s, m, o = row["synthetic"], row["motorcycle"], row["oakd"]
    proxy = f"{o['error']:.3f} | {o['consistent']:.1f}" if o else "- | -"
    cell = row["cell"]
    name = "sgbm-fused as it is" if cell is None else \
        (f"cells {cell} px, {row['rule']}" if isinstance(cell, int)
         else f"{cell} (opencv-contrib)")
    return (f"| {name} | {s['epe']:.3f} | {s['bad1']:.2f} | {proxy} | {m['epe']:.3f} | "
            f"{m['bad2']:.2f} | {row['step_s'] * 1000:.0f} ms of {row['default_s']:.2f} s |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--first-scene", type=int, default=FRESH_FIRST_SCENE,
                        help="the first validation scene scored (0: the first A/B's)")
    parser.add_argument("--cells", nargs="+", default=["8", "16", "24"],
                        help="cell sizes, px, each with its switch rule: N or N:RULE")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", metavar="N[:RULE]",
                        help="the default's own surface step, the first row (default: none)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--dump-images", metavar="NPZ",
                        help="write the scored left views for bench.superpixel_labels; exit")
    parser.add_argument("--labels", metavar="NPZ",
                        help="bench.superpixel_labels' output: its variants as candidates")
    args = parser.parse_args()
    images = scored_images(args.scenes, args.first_scene) if args.dump_images or args.labels else {}
    if args.dump_images:
        np.savez(args.dump_images, **images)
        return
    cv2.setNumThreads(args.threads)
    model = StereoModel(None, threads=args.threads, runtime="onnxruntime")
    print("| candidate | synthetic EPE | bad-1 | OAK-D error | consistent % | motorcycle EPE "
          "(reported only) | bad-2 | step time at 375x1242 |")
    print("|---|---|---|---|---|---|---|---|")
    label_sets = stored_label_sets(args.labels, images) if args.labels else None
    rows = candidate_rows(model, args.cells, args.scenes, args.repeats, label_sets,
                          args.first_scene, args.baseline)
    best = winner(rows)
    chosen = row_line(best).split(" | ")[0].lstrip("| ")
    print(f"\nthe rule's winner: {chosen}")


if __name__ == "__main__":
    main()
