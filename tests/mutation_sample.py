"""A seeded sample of mutants per module, each scored by the tests named for it (issue 37).

mutmut's first step instruments the whole suite (about ten minutes on two cores) and its forked
workers lose the engines' thread pools; this makes mutants of mutmut's kinds straight from a
module's syntax tree instead, samples them with a fixed seed, and runs each in one worktree of
HEAD per module (the mutant's expression written in place of the original's span, PYTHONPATH at
the worktree, the module's tests with -x in a new process; the original put back after).

    python -m tests.mutation_sample [--per-module 20] [--seed 37] [--only PATTERN] OUT.jsonl

One line per mutant goes to OUT.jsonl (module, line, what changed, "killed" / "survived" /
"timeout"); mutants already there are skipped, so a stopped run resumes.  Lines marked
`# pragma: no mutate` are left alone.  docs/development.md has the last run's table.
"""
from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_S = 600
TRAINING = "tests/test_training_step.py"
# module -> the tests that must catch its bugs (fastest first: -x stops at the first failure)
MODULES = {
    "export/losses.py": f"tests/test_losses.py tests/test_self_supervised.py {TRAINING}",
    "export/ops.py": f"tests/test_ops.py {TRAINING}",
    "export/data/augment.py": f"tests/test_augment.py {TRAINING}",
    "export/data/synthetic.py": f"tests/test_synthetic.py tests/test_photo_scenes.py "
                                f"tests/test_self_supervised.py {TRAINING}",
    "export/data/classical.py": "tests/test_refiner.py",
    "export/deploy.py": "tests/test_deploy.py",
    "export/onnx_export.py": "tests/test_onnx_export.py tests/test_refiner.py",
    "export/adapt/command.py": "tests/test_adapt.py",
    "export/adapt/labels.py": "tests/test_adapt.py",
    "export/adapt/network.py": "tests/test_adapt.py",
    "export/adapt/outputs.py": "tests/test_adapt.py",
    "export/adapt/recipe.py": "tests/test_adapt.py",
    "export/adapt/report.py": "tests/test_adapt.py",
    "export/adapt/rounds.py": "tests/test_adapt.py",
    "export/confidence_fit.py": "tests/test_confidence_fit.py tests/test_confidence.py",
    "export/ship.py": "tests/test_ship.py",
    "stereo_cli/methods/classical.py": "tests/test_classical.py tests/test_methods.py",
    "stereo_cli/methods/fusion.py": "tests/test_fusion.py tests/test_methods.py",
    "stereo_cli/methods/edges.py": "tests/test_edges.py tests/test_methods.py",
    "stereo_cli/methods/__init__.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/methods/sgbm.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/methods/sgbm_fused.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/methods/sgbm_refined.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/methods/signals.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/methods/options.py": "tests/test_methods.py tests/test_confidence_cli.py",
    "stereo_cli/cameras/boards.py": "tests/test_rig_calibration.py",
    "stereo_cli/cameras/rig_calibration.py": "tests/test_rig_calibration.py",
    "stereo_cli/runs/calibration_inputs.py": "tests/test_calibrate_command.py",
    "stereo_cli/cameras/rig_files.py": "tests/test_rig_calibration.py "
                                       "tests/test_calibrate_command.py",
    "stereo_cli/cameras/rectify.py": "tests/test_rectify.py tests/test_rig.py",
    "stereo_cli/cameras/rig.py": "tests/test_rig.py tests/test_rectify.py",
    "stereo_cli/cameras/calibration.py": "tests/test_calibration.py tests/test_rig.py",
    "stereo_cli/cameras/file_storage.py": "tests/test_rig.py tests/test_rig_calibration.py",
    "stereo_cli/cameras/frames.py": "tests/test_frames.py",
    "stereo_cli/cameras/video.py": "tests/test_video.py",
    "stereo_cli/confidence/features.py": "tests/test_confidence.py",
    "stereo_cli/confidence/model.py": "tests/test_confidence.py",
    "stereo_cli/confidence/sparsification.py": "tests/test_confidence.py",
    "stereo_cli/methods/surfaces.py": "tests/test_surfaces.py tests/test_surface_seams.py "
                                      "tests/test_methods.py",
    "stereo_cli/methods/quality.py": "tests/test_quality.py tests/test_options.py",
    "stereo_cli/viewer/layout.py": "tests/test_viewer.py",
    "stereo_cli/viewer/recording.py": "tests/test_viewer.py",
}
# the cameras' modules are sampled at 10 mutants (their tests render and calibrate rigs)
SAMPLE_SIZES = {module: 10 for module in MODULES if module.startswith("stereo_cli/cameras/")}
SWAPPED_OPERATORS = {
    ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
    ast.FloorDiv: ast.Div, ast.Pow: ast.Mult, ast.Mod: ast.FloorDiv,
    ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
    ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is,
    ast.In: ast.NotIn, ast.NotIn: ast.In, ast.And: ast.Or, ast.Or: ast.And,
}
# functions and methods whose counterpart computes the other extreme
SWAPPED_NAMES = {"min": "max", "max": "min", "fmin": "fmax", "fmax": "fmin",
                 "minimum": "maximum", "maximum": "minimum", "any": "all", "all": "any",
                 "floor": "ceil", "ceil": "floor", "argmin": "argmax", "argmax": "argmin"}


@dataclass(frozen=True)
class Mutant:
    """One changed expression: its span in the file and the text put there, the function or
    class it lies in (its qualified name, '' at the module's level), and how many mutants
    of the same text to the same replacement come before it there."""
    module: str
    line: int
    col: int
    end_line: int
    end_col: int
    original: str
    replacement: str
    scope: str = ""
    occurrence: int = 0

    @property
    def key(self) -> str:
        """Where the mutant is by what it changes, not by its line: code moved within its
        module, or lines added above it, leave the key (and EQUIVALENT's) as it was."""
        original = " ".join(self.original.split())
        return (f"{self.module}:{self.scope or '<module>'}:{original}->{self.replacement}"
                f"#{self.occurrence}")


def variants(node: ast.AST) -> list[ast.AST]:
    """The mutants of one expression node (a copy each): an operator swapped, a number plus
    one, a boolean flipped, a `not` or a unary minus dropped, a minimum for a maximum."""
    out = []
    if isinstance(node, (ast.BinOp, ast.BoolOp)) and type(node.op) in SWAPPED_OPERATORS:
        mutant = copy.deepcopy(node)
        mutant.op = SWAPPED_OPERATORS[type(node.op)]()
        out.append(mutant)
    elif isinstance(node, ast.Compare) and len(node.ops) == 1 and \
            type(node.ops[0]) in SWAPPED_OPERATORS:
        mutant = copy.deepcopy(node)
        mutant.ops = [SWAPPED_OPERATORS[type(node.ops[0])]()]
        out.append(mutant)
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
        out.append(copy.deepcopy(node.operand))
    elif isinstance(node, ast.Constant) and isinstance(node.value, bool):
        out.append(ast.Constant(not node.value))
    elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
        out.append(ast.Constant(node.value + 1))
    elif isinstance(node, ast.Attribute) and node.attr in SWAPPED_NAMES:
        mutant = copy.deepcopy(node)
        mutant.attr = SWAPPED_NAMES[node.attr]
        out.append(mutant)
    elif isinstance(node, ast.Name) and node.id in SWAPPED_NAMES and \
            isinstance(node.ctx, ast.Load):
        out.append(ast.Name(SWAPPED_NAMES[node.id], ast.Load()))
    return out


def skipped_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes no mutant is made in: annotations and f-strings' pieces."""
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            skipped.update(id(n) for n in ast.walk(node))
        for field in ("annotation", "returns"):
            if getattr(node, field, None) is not None:
                skipped.update(id(n) for n in ast.walk(getattr(node, field)))
    return skipped


def scopes(tree: ast.AST) -> dict[int, str]:
    """id(node) -> the qualified name of the function or class the node lies in ('' at the
    module's level; a def's decorators and defaults lie in it)."""
    found: dict[int, str] = {}

    def visit(node: ast.AST, name: str) -> None:
        for child in ast.iter_child_nodes(node):
            inner = name
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = f"{name}.{child.name}" if name else child.name
            found[id(child)] = inner
            visit(child, inner)
    visit(tree, "")
    return found


def mutants_of(module: str, root: Path = ROOT) -> list[Mutant]:
    """Every mutant of a file (as it is under root), in the file's order."""
    text = (root / module).read_text()
    lines = text.split("\n")
    tree = ast.parse(text)
    skipped = skipped_nodes(tree)
    scope = scopes(tree)
    spans = []
    for node in ast.walk(tree):
        if id(node) in skipped or not hasattr(node, "lineno"):
            continue
        if "pragma: no mutate" in lines[node.lineno - 1]:
            continue
        for mutant in variants(node):
            spans.append((node.lineno, node.col_offset, node.end_lineno, node.end_col_offset,
                          ast.get_source_segment(text, node), f"({ast.unparse(mutant)})",
                          scope.get(id(node), "")))
    out, seen = [], {}
    for line, col, end_line, end_col, original, replacement, where in sorted(
            spans, key=lambda span: (span[0], span[1], span[5])):
        occurrence = seen.get((where, original, replacement), 0)
        seen[(where, original, replacement)] = occurrence + 1
        out.append(Mutant(module, line, col, end_line, end_col, original, replacement, where,
                          occurrence))
    return out


def mutated_text(text: str, mutant: Mutant) -> str:
    """The file's text with the mutant's span replaced."""
    lines = text.split("\n")
    offsets = [0]
    for line in lines:
        offsets.append(offsets[-1] + len(line.encode()) + 1)
    encoded = text.encode()
    start = offsets[mutant.line - 1] + mutant.col
    end = offsets[mutant.end_line - 1] + mutant.end_col
    return (encoded[:start] + mutant.replacement.encode() + encoded[end:]).decode()


def sample(module: str, per_module: int, seed: int, root: Path = ROOT
           ) -> tuple[list[Mutant], int]:
    """(the sampled mutants: per_module of them, or the module's SAMPLE_SIZES; how many the
    module has)."""
    everything = mutants_of(module, root)
    size = SAMPLE_SIZES.get(module, per_module)
    chosen = random.Random(f"{seed}:{module}").sample(everything, min(size, len(everything)))
    return sorted(chosen, key=lambda m: (m.line, m.col)), len(everything)


@contextmanager
def head_worktree():
    """A worktree of HEAD (models/ included) in a temporary folder, removed after."""
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=ROOT, check=True).stdout.strip()
    work = Path(tempfile.mkdtemp())
    tree = work / "tree"
    subprocess.run(["git", "worktree", "add", "-q", "--detach", str(tree), head], cwd=ROOT,
                   check=True)
    try:
        yield tree
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
        shutil.rmtree(work, ignore_errors=True)


def tests_fail(tree: Path, tests: str) -> bool | None:
    """Whether the tests fail in the worktree as it is (None: they ran past TIMEOUT_S)."""
    try:
        run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p",
                              "no:cacheprovider", *tests.split()], cwd=tree,
                             env={**os.environ, "PYTHONPATH": str(tree)},
                             capture_output=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None
    return run.returncode != 0


def score(tree: Path, mutant: Mutant, tests: str) -> str:
    """'killed', 'survived', 'timeout' or 'invalid' (not Python) for one mutant in the
    worktree."""
    path = tree / mutant.module
    original = path.read_text()
    text = mutated_text(original, mutant)
    try:
        compile(text, str(path), "exec")
    except SyntaxError:
        return "invalid"
    path.write_text(text)
    try:
        failed = tests_fail(tree, tests)
    finally:
        path.write_text(original)
    return "timeout" if failed is None else "killed" if failed else "survived"


# Survivors that compute the same thing as the original (key: the reason).
BOX_ONLY = ("the box only bounds where the layer is evaluated: any box that holds the "
            "layer's pixels renders the same")
NOT_BELOW_ZERO = "disparities are clipped at 0, so x_l >= x >= 0 and x - d <= W - 1"
STACKED_1D = "np.stack of 1-D arrays: axis -1 is axis 1"
EVEN_CANNY = ("Canny's L1 magnitude of a 3x3 Sobel on 8-bit pixels is always even (its "
              "corner terms cancel mod 2), so > 40 is > 41 and > 120 is > 121")
# module -> {where a mutant is (its Mutant.key after the module's path): why it is
# equivalent}
EQUIVALENT_BY_MODULE: dict[str, dict[str, str]] = {
    "stereo_cli/viewer/layout.py": {
        "PairView:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
    },
    "stereo_cli/viewer/recording.py": {
        "RecordingTarget:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
        "Recording.__init__:True->(False)#0":
            "the temporary was just made: it is there to unlink",
    },
    "stereo_cli/methods/surfaces.py": {
        "normal_sums:-1->(1)#0":
            STACKED_1D,
        "solved_planes:-1->(1)#0":
            STACKED_1D,
        "solved_planes:-1->(1)#1":
            STACKED_1D,
        "solved_planes:-1->(1)#2":
            STACKED_1D,
        "solved_planes:-1->(1)#3":
            STACKED_1D,
        "<module>:40->(41)#0":
            EVEN_CANNY,
        "<module>:120->(121)#0":
            EVEN_CANNY,
        "inlier_sums:np.abs(fitted_px - ds) > INLIER_PX->(np.abs(fitted_px - ds) >= INLIER_PX)#0":
            "a pixel exactly INLIER_PX from a plane solved in float64 has probability 0",
        "regions_held:1->(2)#0":
            ("a region of fewer than 2 pixels has fewer than MIN_FIT_PIXELS fitted: never "
             "held"),
    },
    "export/data/augment.py": {
        "AugmentConfig:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
    },
    "export/data/synthetic.py": {
        "photo_texture:scale < 1.0->(scale <= 1.0)#0":
            "a scale of exactly 1.0 has probability 0",
        "Layer.bounding_box:self.mask == self.label->(self.mask != self.label)#0":
            BOX_ONLY,
        "Layer.bounding_box:self.mask > 0->(self.mask >= 0)#0":
            BOX_ONLY,
        "Layer.disparity_bounds:3.0->(4.0)#0":
            BOX_ONLY,
        "layer_window:x1 > x0 and y1 > y0->(x1 > x0 or y1 > y0)#0":
            "an empty window has no pixel to win",
        "render_views:x_source >= -0.5->(x_source > -0.5)#0":
            NOT_BELOW_ZERO,
        "render_views:0.5->(1.5)#0":
            NOT_BELOW_ZERO,
        "visible_in_right:width - 1->(width + 1)#0":
            NOT_BELOW_ZERO,
    },
    "export/data/classical.py": {
        "WithClassicalEstimate.__getitem__:1->(2)#0":
            "the network's thread count changes only its speed",
    },
    "export/onnx_export.py": {
        "export_graph:1->(2)#0":
            "the example only traces the graph, whose axes are dynamic",
        "export_graph:255->(256)#0":
            "the example's values only trace the graph",
        "max_parity_error:8 + torch.rand(1, 1, height, width, generator=generator)->(8 - torch.rand(1, 1, height, width, generator=generator))#0":
            "a parity check's input: any initial estimate compares the two forms alike",
        "main:64->(65)#1":
            "the sizes --check compares at: any size checks it",
    },
    "export/confidence_fit.py": {
        "backward_elimination:trial_ratio < ratio * (1 - ELIMINATION_GAIN)->(trial_ratio <= ratio * (1 - ELIMINATION_GAIN))#0":
            "a ratio exactly at the threshold has probability 0",
        "fitted_model:model_ratio < ratio->(model_ratio <= ratio)#0":
            "two targets' ratios tie with probability 0",
        "fit_logistic:1e-9->(1.000000001)#0":
            ("the ridge only guards the solve: Newton's steps reach the same optimum "
             "(gradient 0)"),
    },
    "stereo_cli/confidence/features.py": {
        "census:1->(2)#3":
            ("a wider right border is never read: the neighbours' slices start at the top "
             "left"),
    },
    "stereo_cli/confidence/model.py": {
        "ConfidenceModel:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
        "ConfidenceModel.__call__:0->(1)#1":
            "the confidence is set to 0 there after",
    },
    "export/ship.py": {
        "share_weights:0->(1)#0":
            "the first graph's table compared with itself changes nothing",
        "<module>:64->(65)#1":
            "a size of the parity check: any size checks the graph",
        "<module>:375->(376)#0":
            "a size of the parity check: any size checks the graph",
    },
    "stereo_cli/cameras/boards.py": {
        "Board:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
        "find_chessboard:2->(3)#1":
            "reshaped to the board's grid at once: the same values in the same order",
    },
    "stereo_cli/cameras/rig_calibration.py": {
        "StereoSolution:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
    },
    "stereo_cli/runs/calibration_inputs.py": {
        "CalibrationInput:True->(False)#0":
            "frozen only forbids assignment; nothing assigns",
    },
    "export/adapt/rounds.py": {
        "training_step:True->(False)#1":
            "the gradients are zero before the next step either way",
    },
    "export/adapt/command.py": {
        "finish:2->(3)#1":
            "the report's JSON indentation: the same values",
    },
    "stereo_cli/methods/classical.py": {
        "to_sgbm_image:0->(1)#1":
            "equality is transitive: channels 0 = 1 = 2 either way",
        "disparity_range:0.0->(1.0)#1":
            "a top under 1 px gives the 16 px floor either way (1 x 1.1 + 4 px)",
        "shrunk_matches:1->(2)#1":
            "a side under 2 px is under the 7 px a block needs either way: no coarse pass",
    },
    "stereo_cli/cameras/rig_files.py": {
        "ros_camera_info_text:1->(2)#1":
            "numpy reads any negative size as the unknown one",
    },
    "stereo_cli/methods/sgbm.py": {
        "ClassicalMethod.estimate:False->(True)#0":
            "SGBM's estimate does not read lr_check",
    },
    "stereo_cli/methods/sgbm_fused.py": {
        "FusedMethod.estimate:False->(True)#0":
            "every caller passes lr_check",
    },
    "stereo_cli/methods/sgbm_refined.py": {
        "RefinedMethod.confidence_model:False->(True)#0":
            "every caller passes lr_check (export.adapt's call without it is SGBM's)",
    },
    "stereo_cli/methods/signals.py": {
        "all_signals:False->(True)#0":
            ("every caller passes lr_check but export.adapt, whose method (SGBM) does not "
             "read it"),
    },
    "stereo_cli/methods/edges.py": {
        "side_model:1e-3->(1.001)#0":
            "a count under MIN_SIDE_PIXELS is never decided on: the floor only avoids 1/0",
        "snapped_to_image_edges:2->(3)#2":
            "the pool's size changes only the speed",
        "snapped_to_image_edges:near_score + SWITCH_MARGIN < far_score->(near_score + SWITCH_MARGIN <= far_score)#0":
            "float scores exactly a margin apart have probability 0",
    },
}
EQUIVALENT: dict[str, str] = {f"{module}:{where}": why
                              for module, mutants in EQUIVALENT_BY_MODULE.items()
                              for where, why in mutants.items()}


def latest_rows(path: Path) -> dict[str, dict]:
    """{mutant key: its latest row} of an OUT.jsonl ({} when there is none)."""
    if not path.exists():
        return {}
    rows = [json.loads(line) for line in path.read_text().splitlines() if line]
    return {row["key"]: row for row in rows}


def table(rows: dict[str, dict], per_module: int, seed: int, root: Path = ROOT) -> str:
    """The markdown table of docs/development.md: per module, its mutants, the sample (as
    the module is under root now: rows of mutants it no longer draws are left out), and the
    share of the non-equivalent sampled mutants that its tests kill."""
    lines = ["| module | mutants | sampled | killed | equivalent | survived | score |",
             "|---|---|---|---|---|---|---|"]
    for module in MODULES:
        chosen, total = sample(module, per_module, seed, root)
        drawn = {mutant.key for mutant in chosen}
        scored = [r for r in rows.values() if r["key"] in drawn and
                  r["status"] in ("killed", "survived", "timeout")]
        if not scored:
            continue
        killed = sum(r["status"] != "survived" for r in scored)  # a timeout is caught too
        equivalent = sum(r["status"] == "survived" and r["key"] in EQUIVALENT for r in scored)
        survived = len(scored) - killed - equivalent
        score = 100 * killed / max(killed + survived, 1)
        lines.append(f"| {module} | {total} | {len(scored)} | "
                     f"{killed} | {equivalent} | {survived} | {score:.0f} % |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--per-module", type=int, default=20)
    parser.add_argument("--seed", type=int, default=37)
    parser.add_argument("--only", default="",
                        help="modules whose path contains one of these (comma-separated)")
    parser.add_argument("--rescore", action="store_true",
                        help="score the survivors not listed as equivalent again (after "
                             "tests were added), and no mutant not scored before")
    parser.add_argument("--table", action="store_true",
                        help="print OUT.jsonl's table (docs/development.md) and stop")
    args = parser.parse_args()
    rows = latest_rows(args.out)
    if args.table:
        print(table(rows, args.per_module, args.seed))
        current = {m.key for module in MODULES for m in mutants_of(module)}
        for key in sorted(set(EQUIVALENT) - current):
            print(f"EQUIVALENT names a mutant the code no longer has (moved?): {key}",
                  file=sys.stderr)
        return
    done = {key for key, row in rows.items()
            if not (args.rescore and row["status"] == "survived" and key not in EQUIVALENT)}
    with head_worktree() as tree:
        for module, tests in MODULES.items():
            if not any(part in module for part in args.only.split(",")):
                continue
            chosen, total = sample(module, args.per_module, args.seed, tree)
            to_score = [mutant for mutant in chosen if mutant.key not in done and
                        (mutant.key in rows or not args.rescore)]
            if not to_score:
                continue
            if tests_fail(tree, tests) is not False:
                print(f"{module}: its tests fail unmutated ({tests}): skipped", flush=True)
                continue
            for mutant in to_score:
                status = score(tree, mutant, tests)
                row = {"key": mutant.key, "module": module, "line": mutant.line,
                       "original": mutant.original, "replacement": mutant.replacement,
                       "status": status, "mutants_in_module": total, "seed": args.seed,
                       "per_module": args.per_module}
                with args.out.open("a") as out:
                    out.write(json.dumps(row) + "\n")
                print(f"{module}:{mutant.line} {mutant.original!r} -> "
                      f"{mutant.replacement!r}: {status}", flush=True)


if __name__ == "__main__":
    main()
