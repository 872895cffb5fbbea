"""The KITTI stereo benchmarks' folder layouts, in one place (their metrics' thresholds are
in stereo_cli/metrics.py).

KITTI 2015 and KITTI 2012 as their devkits and the submission server define them: the views
of each frame, the ground-truth folders of the training set, the submission's layout.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KittiLayout:
    benchmark: str
    test_frames: int  # _10 frames of the testing set, hence entries of a submission
    submission_prefix: str  # folder of the disparity PNGs inside the submission zip
    views: tuple[tuple[str, str], ...]  # (left, right) view folders, the preferred first
    ground_truth_all: str  # disparity of all pixels (occluded ones included)
    ground_truth_noc: str  # non-occluded pixels only
    object_map: str | None = None  # 2015: foreground (cars) / background per pixel


KITTI = {
    "2015": KittiLayout("2015", 200, "disp_0/", (("image_2", "image_3"),),
                        "disp_occ_0", "disp_noc_0", "obj_map"),
    "2012": KittiLayout("2012", 195, "", (("colored_0", "colored_1"), ("image_0", "image_1")),
                        "disp_occ", "disp_noc"),
}
