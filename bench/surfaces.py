"""The surface step's A/Bs (issue 46): planes fitted region by region to `sgbm-fused`'s
map, the regions cut from a grid by the left view's own edges (OpenCV core only).

    python -m bench.surfaces [--scenes 32] [--first-scene 200] [--cells 8 16 24:occluded]
                             [--repeats 5] [--labels NPZ]

Each candidate: the grid's cell size (px) and the switch rule (SWITCH_RULES: planes_taken's;
the others' modules are named where they are imported).  `all` is the step as it shipped
before the eleventh A/B bent its planes (`bend1`, bench/surface_bends.py); `24:twoplain` is
the step as it ships since the thirteenth (stereo_cli/methods/surfaces.py).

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
higher than the fused map's, by the `photo` or the `census` cost, each at 16 and 24 px.
Rules 1 and 2 as above, against the first row, the time being what a candidate adds to the
default's own step; and because the `photo` cost measures nearly what the OAK-D photometric
error does, a gated candidate must also keep the OAK-D consistent share no lower than the
default's.  A winner changes the default and ships
with the confidence refit it needs (this session's one model ship).

The sixth A/B's rule (2026-12-22, seventh session, written before it was scored), over fresh
validation scenes 360..391 (`--first-scene 360 --baseline 16`): the `all` switch with the
share of its region a plane must hold raised from 0.5 to 0.6, 0.7 or 0.8 (`holds60` ..
`holds80`), at 16 and 24 px.  Rules 1 and 2 as above, against the first row, the time being
what a candidate adds to the default's own step.  A winner changes the default and ships with
the confidence refit it needs (this session's one model ship).

The seventh A/B's rule (2026-12-22, seventh session, written before it was scored), over
fresh validation scenes 392..423 (`--first-scene 392 --baseline 16`): the sixth's stricter
shares raised the OAK-D error, so the share lowered instead, to 0.3 or 0.4 (`holds30`,
`holds40`), at 16 and 24 px.  Rules 1 and 2 as above, against the first row, the time being
what a candidate adds to the default's own step.  A winner changes the default; with the
session's time too short for the confidence refit and its checks, it is recorded for the
next session to ship, not shipped in this one.

The eighth A/B's rule (2026-12-22, seventh session, written before it was scored), over
fresh validation scenes 424..455 (`--first-scene 424 --baseline 16`): the shipped 16 px step,
then SGBM's holes that no held 16 px region covers take the plane of a coarser grid's region
where that plane holds (`holes24`, `holes32`, `holes48`: the coarser cell, px; holes_filled),
since larger regions lowered the synthetic error and SGBM's holes are where the network
guesses.  Rules 1 and 2 as above, against the first row, the time being what a candidate
adds to the default's own step.  A winner changes the default and ships with the confidence
refit it needs (this session's one model ship).

The ninth A/B's rule (2026-12-22, seventh session, written before it was scored), over fresh
validation scenes 456..487 (`--first-scene 456 --baseline 16`): the regions are cut at the
fused map's own jumps too (neighbours more than edges.JUMP_PX apart), where a jump lies
farther than 3 or 6 px from every image edge (`jumps3`, `jumps6`: jump_cut_regions), so that
a region whose image edge is too faint for Canny is not flattened across its depth edge,
while a fattened band beside an image edge still is; at 16 and 24 px, and 32 px with 6.
Rules 1 and 2 as above, against the first row, the time being what a candidate adds to the
default's own step.  A winner changes the default and ships with the confidence refit it
needs (this session's one model ship).

The tenth A/B's rule (2026-12-22, seventh session, written before it was scored), over fresh
validation scenes 488..519 (`--first-scene 488 --baseline 16`): `quad`, a quadric instead of
a plane in each region (bench/surface_quadrics.py), at 16, 24 and 32 px, so that larger
regions can follow curved surfaces.  Rules 1 and 2 as above.  As written it takes about
100 ms at 375x1242 against the plane's 25, over the budget, so no candidate can win; the A/B
asks whether a curved surface breaks the trade-off the first nine showed (the synthetic
error against the OAK-D proxy).  One that qualifies on accuracy alone is recorded for a
faster implementation, not shipped.

The eleventh A/B's rule (2026-12-22, seventh session, written before it was scored), over
fresh validation scenes 520..551 (`--first-scene 520 --baseline 16`): `bend1`, `bend10`,
each cell's plane refitted jointly with the agreeing neighbours `merged` would join, pulled
towards meeting them at their shared border with a stiffness of 1 or 10 (a border pixel
weighs as 1 or 10 fitted pixels; bent_planes, now in stereo_cli/methods/surfaces.py), so that a surface can
bend from cell to cell where `merged` forced one plane, as SPS-Stereo's planes do; at 12, 16
and 24 px (12 and 24 with 10).  Rules 1 and 2 as above, against the first row, the time
being what a candidate adds to the default's own step.  A winner changes the default and
ships with the confidence refit it needs (this session's one model ship).
The twelfth to fourteenth A/Bs' rules: bench/surface_seams.py, bench/surface_grids.py.
"""
from __future__ import annotations

import argparse
import hashlib
import statistics

import cv2
import numpy as np

from bench.accuracy import (PROXY_SETS, VALIDATION_CROP, motorcycle, photometric_proxy,
                            pooled, proxy_cells, proxy_sets, scores)
from bench.speed import sample_pair_rgb, time_it
from bench.surface_bends import bent_surfaces_taken
from bench.surface_boundaries import merged_planes_taken, occlusions_filled
from bench.surface_gates import GATE_COSTS, gated_planes_taken
from bench.surface_grids import (GRID_COUNTS, GRID_REFITS, GRID_SHARES, TENT_RULES,
                                 grids_taken, holes_filled)
from bench.surface_quadrics import quadrics_taken
from bench.surface_seams import seams_taken, two_grids_taken
from export.data.synthetic import SceneConfig, validation_scene
from stereo_cli.methods import FusedMethod
from stereo_cli.methods.edges import JUMP_PX, snapped_to_image_edges
from stereo_cli.methods.surfaces import (HOLDS_SHARE, INLIER_PX, edge_regions,
                                         plane_disparity, plane_fits, regions_held,
                                         surfaces_taken)
from stereo_cli.methods.surfaces import surfaces_fitted as shipped_surfaces
from stereo_cli.network.session import StereoModel

BAD1_GAIN_POINTS = 0.2
PROXY_SLACK = 0.0
TIME_BUDGET = 0.10
# The second A/B's scenes: never scored before (the first A/B took 0..31, the confidence fit
# takes 32 on), so that a candidate seen to do well there is scored afresh.
FRESH_FIRST_SCENE = 200
BEND_RULES = {"bend1": 1.0, "bend10": 10.0}  # the eleventh A/B's stiffnesses
JUMP_CUTS = {"jumps3": 3, "jumps6": 6}  # the ninth A/B's: how far from an image edge, px
HOLE_CELLS = {"holes24": 24, "holes32": 32, "holes48": 48}  # the eighth A/B's coarser grids
# the sixth A/B's shares, then the seventh's
HOLDS_RULES = {"holds60": 0.6, "holds70": 0.7, "holds80": 0.8, "holds30": 0.3, "holds40": 0.4}
SWITCH_RULES = ("all", "far", "untrusted", "occluded", "merged", "allfit", "weighted",
                *GATE_COSTS, *HOLDS_RULES, *HOLE_CELLS, *JUMP_CUTS, "quad",
                *BEND_RULES, "seams", "twogrids", "twoplain", *GRID_COUNTS,
                *GRID_SHARES, "reedge", *GRID_REFITS)
HOLE_WEIGHT = 0.25  # the `weighted` fit's weight of a pixel SGBM's check did not keep


def planes_taken(labels: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                 rule: str = "all") -> np.ndarray:
    """stereo_cli.methods.surfaces' fit and switch over given regions (labels, 0: none).
    Which pixels of a region its plane holds take the plane: `all` of them (the step as it
    shipped until the bend, surfaces_taken); the `far` ones (no more than 1 px nearer than the
    fused map: a fattened foreground goes back, the background is not pulled forward); the
    `untrusted` ones (those SGBM's check did not keep); `occluded`: all, then the occluded
    runs given the background's plane (occlusions_filled).  `allfit`, `weighted`: as `all`,
    the planes fitted to every pixel, or to the kept ones at 1 and the rest at HOLE_WEIGHT;
    HOLDS_RULES: as `all` with the share a plane must hold at 0.3 .. 0.8."""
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


def surfaces_fitted(left_rgb: np.ndarray, fused_px: np.ndarray, kept: np.ndarray,
                    cell_px: int, rule: str = "all", right_rgb: np.ndarray | None = None
                    ) -> np.ndarray:
    """The fused map with each region that a plane holds replaced by the plane (its pixels
    as `rule` says, planes_taken; a GATE_COSTS rule: gated_planes_taken, with the right
    view)."""
    if rule in HOLE_CELLS:
        return holes_filled(left_rgb, fused_px, kept, cell_px, HOLE_CELLS[rule])
    if rule == "twogrids":
        return two_grids_taken(left_rgb, fused_px, kept, cell_px)
    if rule == "twoplain":  # the step as it ships
        return shipped_surfaces(left_rgb, fused_px, kept, cell_px)
    if rule in GRID_SHARES:
        return shipped_surfaces(left_rgb, fused_px, kept, cell_px, GRID_SHARES[rule])
    if rule in GRID_REFITS:
        return shipped_surfaces(left_rgb, fused_px, kept, cell_px, refits=GRID_REFITS[rule])
    if rule == "reedge":
        return snapped_to_image_edges(left_rgb,
                                      shipped_surfaces(left_rgb, fused_px, kept, cell_px))
    if rule in GRID_COUNTS:
        return grids_taken(left_rgb, fused_px, kept, cell_px, GRID_COUNTS[rule],
                           rule in TENT_RULES)
    labels = edge_regions(left_rgb, cell_px)
    if rule == "seams":
        return seams_taken(labels, fused_px, kept, cell_px)[0]
    if rule in BEND_RULES:
        return bent_surfaces_taken(labels, fused_px, kept, cell_px, BEND_RULES[rule])
    if rule == "quad":
        return quadrics_taken(labels, fused_px, kept, cell_px)
    if rule in JUMP_CUTS:
        return surfaces_taken(jump_cut_regions(labels, fused_px, cell_px, JUMP_CUTS[rule]),
                              fused_px, kept)
    if rule in GATE_COSTS:
        return gated_planes_taken(labels, fused_px, kept, left_rgb, right_rgb, rule)
    if rule == "merged":
        return merged_planes_taken(labels, fused_px, kept, cell_px)
    return planes_taken(labels, fused_px, kept, rule)


def jump_cut_regions(labels: np.ndarray, fused_px: np.ndarray, cell_px: int,
                     far_px: float) -> np.ndarray:
    """edge_regions' labels (cell_px grid) cut again at the fused map's jumps (4-neighbours
    more than edges.JUMP_PX apart, both pixels) that lie farther than far_px from every image
    edge: the cut pixels are label 0, the pieces labelled afresh."""
    image_edges = labels == 0
    image_edges[::cell_px, :] = False  # the grid's lines are not image edges
    image_edges[:, ::cell_px] = False
    jumps = np.zeros(labels.shape, bool)
    across = np.abs(np.diff(fused_px, axis=1)) > JUMP_PX
    jumps[:, 1:] |= across
    jumps[:, :-1] |= across
    down = np.abs(np.diff(fused_px, axis=0)) > JUMP_PX
    jumps[1:] |= down
    jumps[:-1] |= down
    edge_distance_px = cv2.distanceTransform((~image_edges).astype(np.uint8), cv2.DIST_L2, 3)
    free = (labels > 0) & ~(jumps & (edge_distance_px > far_px))
    _, cut = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    return cut.astype(np.int32)


def image_key(left_rgb: np.ndarray) -> str:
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
    motorcycle, each real set's (proxy_sets) left views and mirrored right views (the
    photometric proxy runs both), and the desk pair at 375x1242 (the timing)."""
    config = SceneConfig(height=VALIDATION_CROP[0], width=VALIDATION_CROP[1])
    images = {f"syn{i}": validation_scene(i, config).left for i in range(first_scene, first_scene + scene_count)}
    images["moto"] = motorcycle()[0]
    for set_name, pairs in proxy_sets().items():
        for index, (left, right) in enumerate(pairs):
            images[f"{set_name}{index}L"], images[f"{set_name}{index}R"] = left, right[:, ::-1]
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
    real_sets = proxy_sets()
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
                     **{name: photometric_proxy(pairs, method.predict) if pairs else None
                        for name, pairs in real_sets.items()},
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
        # each real set's proxy no worse (the board pairs' since the seventeenth A/B)
        proxy_ok = all(not plain.get(name) or row[name]["error"] <= plain[name]["error"]
                       * (1 + PROXY_SLACK) for name in PROXY_SETS) and (
            row["rule"] not in GATE_COSTS or not plain["oakd"]  # the fifth A/B's condition
            or row["oakd"]["consistent"] >= plain["oakd"]["consistent"])
        added_s = row["step_s"] - plain["step_s"]  # over the default's own step, if any
        return (row["synthetic"]["bad1"] <= plain["synthetic"]["bad1"] - BAD1_GAIN_POINTS
                and proxy_ok
                and added_s <= TIME_BUDGET * (row["default_s"] + plain["step_s"]))
    qualified = [row for row in rows[1:] if qualifies(row)]
    return min(qualified, key=lambda row: row["synthetic"]["bad1"]) if qualified else plain


def row_line(row: dict) -> str:
    s, m = row["synthetic"], row["motorcycle"]
    proxy = f"{proxy_cells(row['oakd'])} | {proxy_cells(row.get('boards'))}"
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
    print("| candidate | synthetic EPE | bad-1 | OAK-D error | consistent % | board error | "
          "consistent % | motorcycle EPE (reported only) | bad-2 | step time at 375x1242 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    label_sets = stored_label_sets(args.labels, images) if args.labels else None
    rows = candidate_rows(model, args.cells, args.scenes, args.repeats, label_sets,
                          args.first_scene, args.baseline)
    best = winner(rows)
    chosen = row_line(best).split(" | ")[0].lstrip("| ")
    print(f"\nthe rule's winner: {chosen}")


if __name__ == "__main__":
    main()
