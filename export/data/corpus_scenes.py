"""Scenes of the image corpus (`export/data/corpus.py`): many textured objects flying in front
of one another, as FlyingThings3D has them, and street- or room-like layouts.

The objects are the corpus's cut-outs, each with its own alpha silhouette and colours (thin
parts, holes, natural outlines), and the synthetic world's shapes with corpus textures: wall,
metal, wood and stone materials tiled at random scales, and photographs.  Some scenes stand
on a ground plane whose disparity grows from the horizon to the bottom of the image, with
objects standing on it (constant disparity from their foot up) and others flying, in front
of a far background.  Rendering and ground truth are `synthetic.py`'s: exact, with a z-buffer.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from export.data.corpus import corpus_files, fit_within
from export.data.sample import StereoSample
from export.data.synthetic import (Layer, SceneConfig, Surface, background_layer,
                                   finish_sample, photo_texture, procedural_texture,
                                   random_silhouette, random_surface, render_views, scene_range)

PHOTO_MAX_SIDE = 768  # px; the corpus keeps 1024, training crops are far smaller
OBJECT_MAX_SIDE = 320
GROUND_CHANCE = 0.4  # share of scenes on a ground plane
STANDING_CHANCE = 0.6  # on a ground plane, share of objects standing on it
CUTOUT_CHANCE = 0.6  # share of objects that are corpus cut-outs (the rest: our shapes)
# Images darker or flatter than this (grey levels) are left out as textures: night skies,
# glows and one-colour stamps carry nothing to match.  Flat cut-outs keep their outline only.
MIN_MEAN, MIN_STD = 25.0, 12.0


@dataclass(frozen=True)
class CorpusImages:
    photos: tuple[np.ndarray, ...]  # (h, w, 3) float32 RGB 0..1
    materials: tuple[np.ndarray, ...]  # (h, w, 3) uint8 RGB, tileable
    cutouts: tuple[np.ndarray, ...]  # (h, w, 4) uint8 RGBA, colour bled under the alpha
    cutout_textured: tuple[bool, ...]  # whether the cut-out's own colours have texture


def has_texture(rgb: np.ndarray, mask: np.ndarray | None = None) -> bool:
    """Whether an image (uint8 RGB, or float 0..1) is bright and varied enough to match."""
    grey = rgb.astype(np.float32).mean(axis=2) * (255.0 if rgb.dtype != np.uint8 else 1.0)
    values = grey[mask] if mask is not None else grey
    return values.size > 0 and values.mean() >= MIN_MEAN and values.std() >= MIN_STD


def bleed_colour(rgba: np.ndarray) -> np.ndarray:
    """RGBA with the colour of transparent pixels replaced by their opaque neighbours' (a
    normalised blur), so that sampling across the silhouette never mixes in a stray colour."""
    alpha = (rgba[:, :, 3:4] > 127).astype(np.float32)
    rgb = rgba[:, :, :3].astype(np.float32)
    spread = cv2.GaussianBlur(rgb * alpha, (0, 0), 3)
    weight = cv2.GaussianBlur(alpha, (0, 0), 3)[:, :, None]
    filled = np.where(alpha > 0, rgb, spread / np.maximum(weight, 1e-3))
    return np.dstack([np.clip(filled, 0, 255).astype(np.uint8), rgba[:, :, 3]])


@lru_cache(maxsize=2)
def load_corpus(folder: str) -> CorpusImages:
    """The corpus's images in memory; FileNotFoundError when a role has none."""
    def read(path: Path, flags: int) -> np.ndarray | None:
        return cv2.imread(str(path), flags)

    photos, materials, cutouts, textured = [], [], [], []
    for path in corpus_files(folder, "photos"):
        image = read(path, cv2.IMREAD_COLOR)
        if image is not None:
            image = fit_within(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), PHOTO_MAX_SIDE)
            if has_texture(image):
                photos.append(image.astype(np.float32) / 255.0)
    for path in corpus_files(folder, "textures"):
        image = read(path, cv2.IMREAD_COLOR)
        if image is not None and has_texture(image):
            materials.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    for path in corpus_files(folder, "objects"):
        image = read(path, cv2.IMREAD_UNCHANGED)
        if image is not None and image.ndim == 3 and image.shape[2] == 4:
            rgba = cv2.cvtColor(fit_within(image, OBJECT_MAX_SIDE), cv2.COLOR_BGRA2RGBA)
            cutouts.append(bleed_colour(rgba))
            textured.append(has_texture(rgba[:, :, :3], rgba[:, :, 3] > 127))
    if not (photos and materials and cutouts):
        raise FileNotFoundError(f"{folder}: no corpus here (photos/, textures/, objects/); "
                                "build it with python -m export.data.corpus")
    return CorpusImages(tuple(photos), tuple(materials), tuple(cutouts), tuple(textured))


def material_texture(rng: np.random.Generator, material: np.ndarray, height: int, width: int
                     ) -> np.ndarray:
    """A tileable material repeated over (height, width, 3) float32 0..1 at a random scale
    and a small rotation."""
    scale = float(np.exp(rng.uniform(np.log(0.35), np.log(2.0))))
    matrix = cv2.getRotationMatrix2D((0, 0), float(rng.uniform(-15, 15)), scale)
    matrix[:, 2] = rng.uniform(0, material.shape[1]), rng.uniform(0, material.shape[0])
    tiled = cv2.warpAffine(material, matrix, (width, height), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_WRAP)
    return tiled.astype(np.float32) / 255.0


def corpus_texture(rng: np.random.Generator, corpus: CorpusImages, height: int, width: int
                   ) -> np.ndarray:
    """A material (40 %), a photograph (35 %) or a procedural texture (weak texture, stripes,
    flat areas), slightly blurred as a lens would."""
    draw = rng.random()
    if draw < 0.4:
        material = corpus.materials[int(rng.integers(len(corpus.materials)))]
        texture = material_texture(rng, material, height, width)
    elif draw < 0.75:
        texture = photo_texture(rng, height, width, corpus.photos)
    else:
        texture = procedural_texture(rng, height, width)
    return cv2.GaussianBlur(texture, (0, 0), 0.6)


def place_cutout(rng: np.random.Generator, cutout: np.ndarray, height: int, canvas_w: int,
                 x_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(mask uint8, texture float32 0..1) of one cut-out scaled, turned and placed on the
    canvas; its longest side between 12 px and 1.2x the scene's height."""
    side = float(np.exp(rng.uniform(np.log(12), np.log(1.2 * height))))
    scale = side / max(cutout.shape[:2])
    if rng.random() < 0.5:
        cutout = cutout[:, ::-1]
    ch, cw = cutout.shape[:2]
    matrix = cv2.getRotationMatrix2D((cw / 2, ch / 2), float(rng.uniform(-30, 30)), scale)
    matrix[:, 2] += (rng.uniform(*x_range) - cw / 2, rng.uniform(0, height) - ch / 2)
    if scale < 1:
        cutout = cv2.GaussianBlur(cutout, (0, 0), 0.5 / scale)
    placed = cv2.warpAffine(np.ascontiguousarray(cutout), matrix, (canvas_w, height),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    mask = (placed[:, :, 3] > 127).astype(np.uint8)
    return mask, placed[:, :, :3].astype(np.float32) / 255.0


def ground_plane(rng: np.random.Generator, near_px: float, far_px: float, height: int,
                 width: int) -> tuple[Surface, int]:
    """(surface, horizon row): disparity far_px at the horizon growing linearly to near_px
    at the image's bottom row, with a slight sideways tilt."""
    horizon = int(rng.uniform(0.15, 0.6) * height)
    slope = (near_px - far_px) / max(height - 1 - horizon, 1)
    tilt = float(np.clip(rng.normal(0, 0.02), -0.05, 0.05))
    return Surface(far_px, tilt, slope, 0.0, width / 2, float(horizon)), horizon


def render_corpus_scene(seed: int, config: SceneConfig, folder: str) -> StereoSample:
    """One scene of the corpus's world, deterministically from `seed`."""
    corpus = load_corpus(folder)
    rng = np.random.default_rng(seed)
    height, width = config.height, config.width
    scene_max, margin = scene_range(rng, config)
    canvas_w = width + margin
    background_low = scene_max * rng.uniform(0.02, 0.25)
    background_top = background_low + scene_max * rng.uniform(0.05, 0.3)
    layers = [background_layer(rng, background_low, background_top, height, width, canvas_w,
                               lambda r, h, w: corpus_texture(r, corpus, h, w))]
    ground = None
    if rng.random() < GROUND_CHANCE:
        ground, horizon = ground_plane(rng, scene_max * rng.uniform(0.5, 1.0), background_top,
                                       height, width)
        mask = np.zeros((height, canvas_w), np.uint8)
        mask[horizon:] = 1
        layers.append(Layer(ground, mask, corpus_texture(rng, corpus, height, canvas_w),
                            box=(horizon, height, 0, canvas_w)))
    for _ in range(int(rng.integers(config.min_objects, config.max_objects + 1))):
        x_range = (-0.1 * width, canvas_w)
        if rng.random() < CUTOUT_CHANCE:
            index = int(rng.integers(len(corpus.cutouts)))
            mask, texture = place_cutout(rng, corpus.cutouts[index], height, canvas_w, x_range)
            if rng.random() < 0.2 or not corpus.cutout_textured[index]:  # the outline alone
                texture = corpus_texture(rng, corpus, height, canvas_w)
        else:
            mask = random_silhouette(rng, height, canvas_w, x_range)
            texture = corpus_texture(rng, corpus, height, canvas_w)
        if not mask.any():
            continue
        rows, columns = np.nonzero(mask)
        foot = int(rows.max())
        if ground is not None and foot > ground.cy and rng.random() < STANDING_CHANCE:
            # Upright on the ground: the disparity of the ground where it stands, all the way up.
            at_foot = float(ground.disparity(np.float32(columns.mean()), np.float32(foot)))
            surface = Surface(at_foot, float(np.clip(rng.normal(0, 0.03), -0.1, 0.1)), 0.0,
                              0.0, float(columns.mean()), float(foot))
        else:
            surface = random_surface(rng, background_top, scene_max, height, width,
                                     float(columns.mean()), float(rows.mean()))
        layers.append(Layer(surface, mask, texture))
    return finish_sample(rng, config, render_views(layers, height, width))
