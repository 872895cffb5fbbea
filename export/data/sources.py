"""Training sources as torch datasets, and their weighted mix.

A source is named on the command line as `KIND[:PATH][@WEIGHT]`, e.g. `synthetic@3`,
`photos:/data/my_photos@1` (pairs made from single photos), `synthetic:runs/corpus` (the
synthetic world with the image corpus's objects and textures, `export/data/corpus.py`),
`rendered:runs/scenes` (scenes rendered to disk, `export/data/rendered.py`),
`unlabelled:/data/my_pairs@1` (rectified pairs without ground truth, for the photometric loss),
`sceneflow:/data/sceneflow@1`, `kitti2015:/data/kitti15/training`.  Every item is a crop of
the training size; item i of the mix is a deterministic function of (seed, i).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from export.data.augment import AugmentConfig, chromatic, random_crop_zoom
from export.data.kitti import kitti_pairs, read_kitti
from export.data.middlebury import middlebury_scenes, read_middlebury
from export.data.corpus_scenes import render_corpus_scene
from export.data.photo_scenes import render_photo_scene
from export.data.rendered import RenderedSource
from export.data.sample import StereoSample
from export.data.sceneflow import read_sceneflow, sceneflow_pairs
from export.data.synthetic import (TRAINING_SEED_LIMIT, SceneConfig, render_scene,
                                   validation_scene)

KINDS = ("synthetic", "photos", "rendered", "unlabelled", "sceneflow", "kitti2015", "kitti2012",
         "middlebury")


@dataclass(frozen=True)
class SourceSpec:
    kind: str
    path: str | None
    weight: float


def parse_source(text: str) -> SourceSpec:
    """'kind[:path][@weight]' -> SourceSpec; raises ValueError on an unknown kind."""
    body, _, weight = text.partition("@")
    kind, _, path = body.partition(":")
    if kind not in KINDS:
        raise ValueError(f"unknown data source {kind!r}; choose from {', '.join(KINDS)}")
    if kind not in ("synthetic", "photos") and not path:
        raise ValueError(f"data source {kind} needs a path: {kind}:/path/to/data")
    return SourceSpec(kind, path or None, float(weight) if weight else 1.0)


class FileSource:
    """A list of real samples on disk, read and zoom-cropped at random."""

    def __init__(self, spec: SourceSpec, crop_hw: tuple[int, int]):
        self.crop_hw = crop_hw
        if spec.kind == "sceneflow":
            # FlyingThings3D's TRAIN split where present; Driving and Monkaa have no split.
            self.items = sceneflow_pairs(spec.path, split="TRAIN") or sceneflow_pairs(spec.path)
            self.read = read_sceneflow
        elif spec.kind in ("kitti2015", "kitti2012"):
            self.items, self.read = kitti_pairs(spec.path, spec.kind[-4:]), read_kitti
        else:
            self.items = [(scene,) for scene in middlebury_scenes(spec.path)]
            self.read = read_middlebury
        if not self.items:
            raise FileNotFoundError(f"no {spec.kind} pairs found under {spec.path}")

    def sample(self, rng: np.random.Generator) -> StereoSample:
        item = self.items[int(rng.integers(len(self.items)))]
        return random_crop_zoom(self.read(*item), self.crop_hw, rng)


class UnlabelledSource:
    """Rectified real pairs without ground truth (any layout `stereo-disp batch` reads),
    zoom-cropped at random; their disparity is all NaN, so only the photometric loss uses
    them."""

    def __init__(self, folder: str, crop_hw: tuple[int, int]):
        from stereo_cli.runs.pairs import find_pairs

        self.crop_hw = crop_hw
        self.pairs = find_pairs(folder)
        if not self.pairs:
            raise FileNotFoundError(f"no stereo pairs found under {folder}")
        self.cache: dict[int, StereoSample] = {}

    def sample(self, rng: np.random.Generator) -> StereoSample:
        from stereo_cli.io.files import read_image_rgb

        index = int(rng.integers(len(self.pairs)))
        if index not in self.cache:
            left, right = (read_image_rgb(p) for p in (self.pairs[index].left,
                                                        self.pairs[index].right))
            self.cache[index] = StereoSample(left, right, np.full(left.shape[:2], np.nan,
                                                                  np.float32))
        return random_crop_zoom(self.cache[index], self.crop_hw, rng)


class PhotoSceneSource:
    """Pairs made from single photos (scikit-image's, plus those under the given folders,
    separated by commas), rendered straight at the crop size."""

    def __init__(self, crop_hw: tuple[int, int], folders: str | None = None,
                 max_disparity_px: float = 192.0, photometric: bool = True):
        self.folders = tuple(f for f in (folders or "").split(",") if f)
        self.config = SceneConfig(height=crop_hw[0], width=crop_hw[1],
                                  max_disparity_px=max_disparity_px, photometric=photometric)

    def sample(self, rng: np.random.Generator) -> StereoSample:
        seed = int(rng.integers(TRAINING_SEED_LIMIT))
        return render_photo_scene(seed, self.config, self.folders)


class SyntheticSource:
    """Scenes of our synthetic world rendered straight at the crop size; with a corpus folder,
    the corpus's world (`corpus_scenes.py`: more objects, cut-outs, ground planes)."""

    def __init__(self, crop_hw: tuple[int, int], max_disparity_px: float = 192.0,
                 corpus: str | None = None, photometric: bool = True):
        self.corpus = corpus
        objects = dict(min_objects=6, max_objects=16) if corpus else {}
        self.config = SceneConfig(height=crop_hw[0], width=crop_hw[1],
                                  max_disparity_px=max_disparity_px, photometric=photometric,
                                  **objects)

    def sample(self, rng: np.random.Generator) -> StereoSample:
        seed = int(rng.integers(TRAINING_SEED_LIMIT))
        if self.corpus:
            return render_corpus_scene(seed, self.config, self.corpus)
        return render_scene(seed, self.config)


def make_source(spec: SourceSpec, crop_hw: tuple[int, int], max_disparity_px: float = 192.0,
                photometric: bool = True):
    """The source object for one spec (the scenes we render reach max_disparity_px, their
    views differ in gain, gamma, blur and noise when `photometric`)."""
    if spec.kind == "synthetic":
        return SyntheticSource(crop_hw, max_disparity_px, corpus=spec.path,
                               photometric=photometric)
    if spec.kind == "rendered":
        return RenderedSource(spec.path, crop_hw)
    if spec.kind == "photos":
        return PhotoSceneSource(crop_hw, spec.path, max_disparity_px, photometric)
    if spec.kind == "unlabelled":
        return UnlabelledSource(spec.path, crop_hw)
    return FileSource(spec, crop_hw)


def sample_to_tensors(sample: StereoSample) -> dict[str, torch.Tensor]:
    """StereoSample -> {'left', 'right': (3, H, W), 'disparity': (1, H, W) NaN = invalid}."""
    def chw(image: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))
    return {"left": chw(sample.left), "right": chw(sample.right),
            "disparity": torch.from_numpy(np.ascontiguousarray(sample.disparity_px))[None]}


class MixedStereo(Dataset):
    """Weighted mix of sources; item i draws its source and content from seed + i."""

    def __init__(self, specs: list[SourceSpec], crop_hw: tuple[int, int], seed: int = 0,
                 length: int = 10 ** 9, augment: AugmentConfig | None = AugmentConfig(),
                 max_disparity_px: float = 192.0, photometric: bool = True):
        self.sources = [make_source(s, crop_hw, max_disparity_px, photometric) for s in specs]
        weights = np.array([s.weight for s in specs], dtype=np.float64)
        self.probabilities = weights / weights.sum()
        self.seed, self.length, self.augment = seed, length, augment

    def __len__(self) -> int:
        return self.length

    def pick(self, index: int) -> tuple[int, np.random.Generator]:
        """Which source item `index` comes from, and the generator that draws its content."""
        rng = np.random.default_rng([self.seed, index])
        return int(rng.choice(len(self.sources), p=self.probabilities)), rng

    def sample(self, index: int, augment: bool = True) -> StereoSample:
        """Item `index` as a StereoSample, with the chromatic augmentation when the mix has
        one and `augment`."""
        source_index, rng = self.pick(index)
        sample = self.sources[source_index].sample(rng)
        if self.augment is not None and augment:
            sample = chromatic(sample, rng, self.augment)
        return sample

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return sample_to_tensors(self.sample(index))


class SyntheticValidation(Dataset):
    """A fixed synthetic validation set: scenes from seeds no training draw uses."""

    def __init__(self, count: int, crop_hw: tuple[int, int], max_disparity_px: float = 192.0,
                 photometric: bool = True):
        self.count = count
        self.config = SceneConfig(height=crop_hw[0], width=crop_hw[1],
                                  max_disparity_px=max_disparity_px, photometric=photometric)

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return sample_to_tensors(validation_scene(index, self.config))
