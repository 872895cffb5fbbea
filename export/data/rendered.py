"""A training set rendered to disk once, so that training gets both cores.

    python -m export.data.rendered DIR --count 20000 --size 256 512 \
        --data synthetic:runs/corpus@3 photos:runs/corpus/photos@1 [--jobs 2]

Scene i is item i of the source mix (deterministic from the seed and i), rendered at --size
without augmentation and stored as `NNNNNNN_left.jpg`, `_right.jpg` (JPEG quality 95) and
`_disp.png` (KITTI's 16-bit disparity PNG, `stereo_cli.io.files`; written last, so a scene
counts only once it is whole).  A second run renders only what is missing: the job can be
stopped and resumed at any time.  Training reads it as the source `rendered:DIR`, with random zoomed
crops and the chromatic augmentation on the fly.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from multiprocessing import Pool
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
                                    "python -m export.data.rendered")

    def sample(self, rng: np.random.Generator) -> StereoSample:
        from export.data.augment import AugmentConfig, random_crop_zoom

        index = self.indices[int(rng.integers(len(self.indices)))]
        return random_crop_zoom(read_scene(self.folder, index), self.crop_hw, rng,
                                AugmentConfig(zoom=RENDERED_ZOOM))


_mix = None  # the worker process's source mix


def _start_worker(data: list[str], size: tuple[int, int], seed: int) -> None:
    global _mix
    from export.data.sources import MixedStereo, parse_source

    _mix = MixedStereo([parse_source(s) for s in data], size, seed, augment=None)


def _render(job: tuple[str, int]) -> int:
    folder, index = job
    write_scene(Path(folder), index, _mix.sample(index))
    return index


def render_set(folder: str | Path, count: int, size: tuple[int, int], data: list[str],
               seed: int = 0, jobs: int = 1) -> int:
    """Render the scenes 0..count-1 that `folder` lacks; returns how many were rendered."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    record = {"size": list(size), "data": data, "seed": seed}
    info = folder / "rendered.json"
    if info.exists() and json.loads(info.read_text()) != record:
        raise ValueError(f"{folder} holds scenes of another recipe ({info.read_text().strip()})")
    info.write_text(json.dumps(record) + "\n")
    done = set(rendered_indices(folder))
    todo = [(str(folder), i) for i in range(count) if i not in done]
    with Pool(jobs, _start_worker, (data, size, seed)) as pool:
        for finished, _ in enumerate(pool.imap_unordered(_render, todo, chunksize=8), 1):
            if finished % 500 == 0:
                print(f"{finished}/{len(todo)} scenes", flush=True)
    return len(todo)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder")
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--size", type=int, nargs=2, metavar=("H", "W"), default=(256, 512))
    parser.add_argument("--data", nargs="+", default=["synthetic"],
                        help="sources KIND[:PATH][@WEIGHT] as export.train takes them")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1, help="rendering processes")
    args = parser.parse_args(argv)
    try:
        made = render_set(args.folder, args.count, tuple(args.size), args.data, args.seed,
                          args.jobs)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"{made} scenes rendered; {len(rendered_indices(args.folder))} in {args.folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
