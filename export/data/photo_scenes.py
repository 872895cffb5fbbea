"""Stereo pairs from single photographs (after Watson et al., "Learning Stereo from Single
Images", ECCV 2020), without a depth network.

A photo is cut into regions along its own edges (Felzenszwalb's graph segmentation); each
region becomes a slanted plane that follows a smooth random depth layout (a tilted ground
trend plus low-frequency noise) with a small offset of its own, so depth edges fall on image
edges as in the real world.  The left view is the photo itself; the right view is rendered
exactly by the layered renderer of `synthetic.py` (inverse mapping and a z-buffer), and what
becomes visible behind a near region is filled with another texture.  Ground truth is exact.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from export.data.sample import StereoSample
from export.data.synthetic import (Layer, SceneConfig, Surface, finish_sample, photo_textures,
                                   random_texture, render_views, scene_range)

PHOTO_SUFFIXES = {".png", ".jpg", ".jpeg"}
MAX_SLANT = 0.2  # |dd/dx|, |dd/dy| per region: keeps the renderer's fixed point contracting


@lru_cache(maxsize=4)
def load_photos(folders: tuple[str, ...] = ()) -> tuple[np.ndarray, ...]:
    """Photos as (h, w, 3) float32 RGB 0..1: scikit-image's bundled ones plus every image in
    `folders` (searched recursively)."""
    photos = list(photo_textures())
    for folder in folders:
        for path in sorted(Path(folder).rglob("*")):
            if path.suffix.lower() in PHOTO_SUFFIXES:
                image = cv2.imread(str(path), cv2.IMREAD_COLOR)
                if image is not None:
                    photos.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255)
    return tuple(photos)


def photo_crop(rng: np.random.Generator, photo: np.ndarray, height: int, width: int
               ) -> np.ndarray:
    """A random zoomed crop of `photo` of exactly (height, width), maybe mirrored, with a
    slight lens blur."""
    ph, pw = photo.shape[:2]
    scale = max(height / ph, width / pw) * float(np.exp(rng.uniform(0.0, np.log(2.0))))
    size = (max(width, int(np.ceil(pw * scale))), max(height, int(np.ceil(ph * scale))))
    mode = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(photo, size, interpolation=mode)
    top = int(rng.integers(0, size[1] - height + 1))
    left = int(rng.integers(0, size[0] - width + 1))
    crop = resized[top:top + height, left:left + width]
    crop = np.ascontiguousarray(crop[:, ::-1] if rng.random() < 0.5 else crop)
    return cv2.GaussianBlur(crop, (0, 0), 0.6)  # the lens blur our other textures get


def segment(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """(H, W) int region labels 0..n-1 that follow the image's edges."""
    from skimage.segmentation import felzenszwalb

    return felzenszwalb(image, scale=float(rng.uniform(200, 1500)), sigma=0.8,
                        min_size=int(rng.integers(100, 800)))


def depth_layout(rng: np.random.Generator, height: int, width: int, low: float, high: float
                 ) -> np.ndarray:
    """(H, W) smooth disparity field in [low, high]: a tilted ground trend plus smooth noise."""
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    trend = rng.uniform(0.0, 1.0) * ys / height + rng.uniform(-0.3, 0.3) * xs / width
    cells = (int(rng.integers(2, 5)), int(rng.integers(2, 7)))
    noise = cv2.resize(rng.random(cells).astype(np.float32), (width, height),
                       interpolation=cv2.INTER_CUBIC)
    field = trend + rng.uniform(0.3, 1.0) * noise
    field = (field - field.min()) / max(float(np.ptp(field)), 1e-6)
    return (low + (high - low) * field).astype(np.float32)


def render_photo_scene(seed: int, config: SceneConfig = SceneConfig(),
                       folders: tuple[str, ...] = ()) -> StereoSample:
    """One stereo pair made from one photo, deterministically from `seed`."""
    rng = np.random.default_rng(seed)
    height, width = config.height, config.width
    scene_max, margin = scene_range(rng, config)
    canvas_w = width + margin
    photos = load_photos(folders)
    image = photo_crop(rng, photos[int(rng.integers(len(photos)))], height, width)
    labels = segment(rng, image)
    floor = scene_max * rng.uniform(0.05, 0.3)
    field = depth_layout(rng, height, width, floor, scene_max)
    grad_y, grad_x = np.gradient(field)
    jitter = (scene_max - floor) * rng.uniform(0.02, 0.15)

    canvas = np.zeros((height, canvas_w, 3), np.float32)
    canvas[:, :width] = image
    label_canvas = np.full((height, canvas_w), -1, np.int32)
    label_canvas[:, :width] = labels
    layers = []
    for label, (rows, cols) in enumerate(ndimage.find_objects(labels + 1)):
        if rows is None:
            continue
        ys, xs = np.nonzero(labels[rows, cols] == label)
        cy, cx = int(ys.mean()) + rows.start, int(xs.mean()) + cols.start
        surface = Surface(
            base=float(np.clip(field[cy, cx] + rng.normal(0.0, jitter), floor, scene_max)),
            gx=float(np.clip(grad_x[cy, cx] + rng.normal(0.0, 0.01), -MAX_SLANT, MAX_SLANT)),
            gy=float(np.clip(grad_y[cy, cx] + rng.normal(0.0, 0.01), -MAX_SLANT, MAX_SLANT)),
            curvature=0.0, cx=float(cx), cy=float(cy))
        box = (rows.start, rows.stop, cols.start, cols.stop)
        layers.append(Layer(surface, label_canvas, canvas, box, label=label))
    # Behind everything: what the right view sees where the photo has nothing to show.
    behind = Surface(floor * 0.5, 0.0, 0.0, 0.0, width / 2, height / 2)
    layers.append(Layer(behind, np.ones((height, canvas_w), np.uint8),
                        random_texture(rng, height, canvas_w), (0, height, 0, canvas_w)))
    return finish_sample(rng, config, render_views(layers, height, width))
