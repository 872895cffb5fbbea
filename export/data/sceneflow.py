"""Scene Flow (FlyingThings3D, Driving, Monkaa): frames_*pass/**/left|right/NNNN.png with
disparity/**/left/NNNN.pfm (positive, left view)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from export.data.sample import StereoSample
from stereo_cli.io.files import read_image_rgb, read_pfm


def sceneflow_pairs(root: str | Path, passname: str = "frames_cleanpass",
                    split: str | None = None) -> list[tuple[Path, Path, Path]]:
    """(left image, right image, left disparity) paths under `root`, sorted.

    split: 'TRAIN' or 'TEST' keeps only FlyingThings3D paths containing that folder.
    """
    root = Path(root)
    triples = []
    for left in sorted((root / passname).rglob("left/*.png")):
        relative = left.relative_to(root / passname)
        if split and split not in relative.parts:
            continue
        right = left.parent.parent / "right" / left.name
        disparity = root / "disparity" / relative.with_suffix(".pfm")
        if right.is_file() and disparity.is_file():
            triples.append((left, right, disparity))
    return triples


def read_sceneflow(left: Path, right: Path, disparity: Path) -> StereoSample:
    """One Scene Flow pair; its ground truth is dense (occluded pixels included)."""
    disparity_px = np.abs(read_pfm(disparity))  # some releases store it negated
    return StereoSample(read_image_rgb(left), read_image_rgb(right), disparity_px)
