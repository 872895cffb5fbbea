"""A training set rendered to disk once (export/data/render.py makes it), so that training
gets both cores: its files, and the source `rendered:DIR` that reads them.

Scene i is stored as `NNNNNNN_left.jpg`, `_right.jpg` (JPEG quality 95) and
`_disp.png` (KITTI's 16-bit disparity PNG, `stereo_cli.io.files`; written last, so a scene
counts only once it is whole).  Training reads it as the source `rendered:DIR`, with random zoomed
crops and the chromatic augmentation on the fly.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from export.data.sample import StereoSample
from stereo_cli.io.files import decode_kitti_png, encode_kitti_png

JPEG_QUALITY = 95


def scene_paths(folder: Path, index: int) -> tuple[Path, Path, Path]:
    stem = folder / f"{index:07d}"
    return (stem.with_name(stem.name + "_left.jpg"), stem.with_name(stem.name + "_right.jpg"),
            stem.with_name(stem.name + "_disp.png"))


def write_scene(folder: Path, index: int, sample: StereoSample) -> None:
    """Both views and the disparity of one scene, each file written whole under a temporary
    name and renamed; the disparity goes last, so a scene counts only once it is complete."""
    left_path, right_path, disp_path = scene_paths(folder, index)
    views = [(path, ".jpg", cv2.cvtColor(np.clip(np.rint(image), 0, 255).astype(np.uint8),
                                          cv2.COLOR_RGB2BGR))
             for path, image in ((left_path, sample.left), (right_path, sample.right))]
    for path, suffix, image in [*views, (disp_path, ".png",
                                         encode_kitti_png(sample.disparity_px))]:
        params = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY] if suffix == ".jpg" else []
        temporary = path.with_name(f".{path.stem}.{os.getpid()}{suffix}")
        cv2.imwrite(str(temporary), image, params)
        os.replace(temporary, path)


def read_scene(folder: Path, index: int) -> StereoSample:
    left_path, right_path, disp_path = scene_paths(folder, index)
    left, right = (cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                   .astype(np.float32) for p in (left_path, right_path))
    codes = cv2.imread(str(disp_path), cv2.IMREAD_UNCHANGED)
    return StereoSample(left, right, decode_kitti_png(codes))


def rendered_indices(folder: str | Path) -> list[int]:
    """Indices of the complete scenes in `folder`, sorted."""
    return sorted(int(p.name[:7]) for p in Path(folder).glob("*_disp.png")
                  if p.name[:7].isdigit())


# Zoom range of the crops: scenes are rendered larger than the crops (256x512 for 128x320),
# so the paper's 0.82-1.82 would carry them to 1.3x their rendered disparities on average
# (12 % of pixels above 100 px, 3 % beyond the network's 160 px range, measured on 60 crops);
# from 0.625, the least zoom that covers the crop's width, the scenes keep their own spread.
RENDERED_ZOOM = (0.625, 1.25)


class RenderedSource:
    """Scenes rendered to disk by this module, zoom-cropped at random (RENDERED_ZOOM)."""

    def __init__(self, folder: str, crop_hw: tuple[int, int]):
        self.folder, self.crop_hw = Path(folder), crop_hw
        self.indices = rendered_indices(folder)
        if not self.indices:
            raise FileNotFoundError(f"no rendered scenes under {folder}: make them with "
                                    "python -m export.data.render")

    def sample(self, rng: np.random.Generator) -> StereoSample:
        from export.data.augment import AugmentConfig, random_crop_zoom

        index = self.indices[int(rng.integers(len(self.indices)))]
        return random_crop_zoom(read_scene(self.folder, index), self.crop_hw, rng,
                                AugmentConfig(zoom=RENDERED_ZOOM))
