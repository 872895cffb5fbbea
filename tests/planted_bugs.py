"""Planted bugs of the kind that train a worse model without an error (issue 37): each one
patched in turn into one worktree of HEAD, the tests named beside it run there (PYTHONPATH at
the worktree, tests.mutation_sample's way); killed when they fail.

    python -m tests.planted_bugs            # one line per bug, then the JSON of all

Each bug names its file, the exact text it replaces (found once) and the tests that must
catch it; docs/development.md has the last run's table.
"""
import json
from pathlib import Path

from tests.mutation_sample import head_worktree, tests_fail

# (name, file, the text replaced, the bug, the tests that must catch it)
BUGS = [
    ('signed L1',
     'export/losses.py',
     'return (prediction[valid] - target[valid]).abs().mean()',
     'return (prediction[valid] - target[valid]).mean()',
     'tests/test_losses.py tests/test_training_step.py'),
    ('mask always true',
     'export/losses.py',
     'valid = torch.isfinite(target)\n',
     'valid = torch.ones_like(target, dtype=torch.bool)\n',
     'tests/test_losses.py tests/test_training_step.py'),
    ('pooling ignores invalid',
     'export/losses.py',
     'return torch.where(count > 0, total / count.clamp(min=1e-6), torch.nan)',
     'return torch.where(count > 0, total, torch.nan)',
     'tests/test_losses.py tests/test_training_step.py'),
    ('refined weight',
     'export/losses.py',
     'REFINED_WEIGHTS = (1.0, 0.2, 0.2)',
     'REFINED_WEIGHTS = (1.0, 0.2, 0.3)',
     'tests/test_losses.py tests/test_training_step.py'),
    ('curriculum reversed',
     'export/losses.py',
     'focus = (scales - 2) * (1.0 - min(step / max(curriculum_steps, 1), 1.0))',
     'focus = (scales - 2) * min(step / max(curriculum_steps, 1), 1.0)',
     'tests/test_losses.py tests/test_training_step.py'),
    ('reach inverted',
     'export/losses.py',
     '((initial - disparity_px).abs() <= reach_px)',
     '((initial - disparity_px).abs() >= reach_px)',
     'tests/test_losses.py tests/test_training_step.py'),
    ('zoom not applied to disparity',
     'export/data/augment.py',
     'disparity_px=resize(sample.disparity_px, True) * np.float32(zoom_x),',
     'disparity_px=resize(sample.disparity_px, True),',
     'tests/test_augment.py tests/test_training_step.py'),
    ('zoom by y',
     'export/data/augment.py',
     'disparity_px=resize(sample.disparity_px, True) * np.float32(zoom_x),',
     'disparity_px=resize(sample.disparity_px, True) * np.float32(zoom_y),',
     'tests/test_augment.py tests/test_training_step.py'),
    ('warp sign',
     'export/ops.py',
     'x_src = xs - disparity_px',
     'x_src = xs + disparity_px',
     'tests/test_ops.py tests/test_training_step.py'),
    ('smoothness edge weight',
     'export/losses.py',
     'wx = torch.exp(-10 * (grey[..., :, 1:] - grey[..., :, :-1]).abs())',
     'wx = torch.exp(-1 * (grey[..., :, 1:] - grey[..., :, :-1]).abs())',
     'tests/test_losses.py tests/test_self_supervised.py'),
    ('ssim share',
     'export/losses.py',
     'SSIM_SHARE = 0.85',
     'SSIM_SHARE = 0.5',
     'tests/test_losses.py tests/test_self_supervised.py'),
    ('fusion hole rule nearer',
     'stereo_cli/methods/fusion.py',
     'return np.fmin(np.asarray(network_px, np.float64), background).astype(np.float32)',
     'return np.fmax(np.asarray(network_px, np.float64), background).astype(np.float32)',
     'tests/test_fusion.py'),
    ('sbs halves swapped',
     'stereo_cli/cameras/frames.py',
     'halves = frame[:, : width // 2], frame[:, width // 2:]',
     'halves = frame[:, width // 2:], frame[:, : width // 2]',
     'tests/test_frames.py'),
    ('range margin',
     'stereo_cli/methods/classical.py',
     'RANGE_MARGIN = 1.1',
     'RANGE_MARGIN = 1.5',
     'tests/test_classical.py'),
    ('confirmation off',
     'stereo_cli/methods/classical.py',
     '    if coarser_px is None:\n        return coarse_px\n    scale_ratio',
     '    return coarse_px\n    scale_ratio',
     'tests/test_classical.py'),
    ('rectify zero disparity flag',
     'stereo_cli/cameras/rectify.py',
     'flags=cv2.CALIB_ZERO_DISPARITY',
     'flags=0',
     'tests/test_rectify.py tests/test_rig_calibration.py'),
    ('outlier factor',
     'stereo_cli/cameras/rig_calibration.py',
     'OUTLIER_FACTOR = 3.0',
     'OUTLIER_FACTOR = 30.0',
     'tests/test_rig_calibration.py'),
    ('canonical order off',
     'stereo_cli/cameras/boards.py',
     '    return corners_px[::-1].copy() if flip else corners_px',
     '    return corners_px',
     'tests/test_rig_calibration.py'),
    ('edge step moves the wrong side',
     'stereo_cli/methods/edges.py',
     'to_far = decidable & foreground & (far_score + SWITCH_MARGIN < near_score)',
     'to_far = decidable & ~foreground & (far_score + SWITCH_MARGIN < near_score)',
     'tests/test_edges.py tests/test_methods.py'),
    ('edge step without its variance floor',
     'stereo_cli/methods/edges.py',
     '        variance += variance_floor\n',
     '        variance += 1e-6\n',
     'tests/test_edges.py tests/test_methods.py'),
    ('edge step gives the other side\'s disparity',
     'stereo_cli/methods/edges.py',
     'far_disparity[to_far], near_disparity[to_near]',
     'near_disparity[to_far], far_disparity[to_near]',
     'tests/test_edges.py tests/test_methods.py'),
    ('robust range percentile',
     'stereo_cli/colormap.py',
     'ROBUST_PERCENTILE = 99.0',
     'ROBUST_PERCENTILE = 100.0',
     'tests/test_colormap.py tests/test_colour_options.py'),
]
def caught(tree: Path, path: str, old: str, new: str, tests: str) -> str:
    """'killed', 'survived' or 'n/a' (the text is not found exactly once) for one bug,
    patched into the worktree and taken out again after its tests."""
    original = (tree / path).read_text()
    if original.count(old) != 1:
        return "n/a"
    (tree / path).write_text(original.replace(old, new))
    try:
        return "survived" if tests_fail(tree, tests) is False else "killed"
    finally:
        (tree / path).write_text(original)


def main() -> None:
    results = []
    with head_worktree() as tree:
        for name, path, old, new, tests in BUGS:
            results.append((name, caught(tree, path, old, new, tests)))
            print(f"{name}: {results[-1][1]}", flush=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
