"""KITTI stereo 2012 and 2015 training sets: colour pairs and 16-bit disparity PNGs."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from export.data.sample import StereoSample
from stereo_cli.io.files import read_image_rgb, read_kitti_png
from stereo_cli.evaluation.kitti_layout import KITTI


def kitti_pairs(training_dir: str | Path, benchmark: str = "2015") -> list[tuple[Path, ...]]:
    """(left, right, disp_occ, disp_noc) paths of every `_10` frame with ground truth."""
    layout = KITTI[benchmark]
    (left_dir, right_dir), occ_dir, noc_dir = (layout.views[0], layout.ground_truth_all,
                                               layout.ground_truth_noc)
    root = Path(training_dir)
    rows = []
    for left in sorted((root / left_dir).glob("*_10.png")):
        paths = (left, root / right_dir / left.name, root / occ_dir / left.name,
                 root / noc_dir / left.name)
        if all(p.is_file() for p in paths):
            rows.append(paths)
    return rows


def read_kitti(left: Path, right: Path, disp_occ: Path, disp_noc: Path) -> StereoSample:
    """One KITTI training pair: sparse GT (NaN = none) and its non-occluded mask."""
    disparity_px = read_kitti_png(disp_occ)
    non_occluded = np.isfinite(read_kitti_png(disp_noc))
    return StereoSample(read_image_rgb(left), read_image_rgb(right), disparity_px, non_occluded)
