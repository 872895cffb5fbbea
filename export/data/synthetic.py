"""A synthetic stereo world: layered textured surfaces rendered exactly into both views.

Each layer is a surface with its own disparity field d(x, y) over left-image coordinates (a
slanted plane or a gently curved surface), a silhouette and a texture attached to it.  The left
view samples every layer at its own pixel; the right view inverts x_r = x_l - d(x_l, y) per
layer by fixed-point iteration, so every pixel of both views shows exactly the surface point the
ground truth says.  A z-buffer (larger disparity = nearer) decides visibility in each view, so
occlusions are physically right.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from export.data.sample import StereoSample

# scikit-image's bundled photographs used as textures.  The Middlebury motorcycle pair is held
# out: it is our evaluation pair and must never be seen in training.
PHOTO_TEXTURES = ("astronaut.png", "brick.png", "camera.png", "chelsea.png", "coffee.png",
                  "coins.png", "grass.png", "gravel.png", "hubble_deep_field.jpg", "moon.png",
                  "page.png", "retina.jpg", "rocket.jpg", "text.png", "color.png", "ihc.png",
                  "cell.png", "microaneurysms.png", "clock_motion.png", "logo.png")
# Training draws scene seeds below TRAINING_SEED_LIMIT; fixed sets (validation, calibration)
# use seeds above it, so they are never trained on.
TRAINING_SEED_LIMIT = 2 ** 62
VALIDATION_SEED_OFFSET = 7_000_000_000_000_000_000
CALIBRATION_SEED_OFFSET = 5_000_000_000_000_000_000
FIXED_POINT_STEPS = 8  # contraction 0.3 per step for |dd/dx| <= 0.3: error < 1e-4 px


@dataclass(frozen=True)
class SceneConfig:
    """Size and ranges of generated scenes."""

    height: int = 256
    width: int = 512
    max_disparity_px: float = 192.0
    min_objects: int = 3
    max_objects: int = 9
    photometric: bool = True  # gain, gamma, noise and blur differences between the two views
    grayscale_chance: float = 0.3  # share of scenes rendered as grey (many real rigs are mono)


@lru_cache(maxsize=1)
def photo_textures() -> tuple[np.ndarray, ...]:
    """The bundled photographs as (h, w, 3) float32 0..1 (needs scikit-image's data folder)."""
    import skimage.data

    from stereo_cli.io.files import decoder_messages_silenced

    folder = os.path.dirname(skimage.data.__file__)
    photos = []
    for name in PHOTO_TEXTURES:
        with decoder_messages_silenced():  # libpng's note on one photo's colour profile
            image = cv2.imread(os.path.join(folder, name), cv2.IMREAD_COLOR)
        if image is None:
            continue
        photos.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0)
    if not photos:
        raise FileNotFoundError("no scikit-image photographs found for textures")
    return tuple(photos)


def procedural_texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """(height, width, 3) float32 0..1: multi-scale noise, stripes, gradient or near-flat."""
    kind = rng.choice(["noise", "noise", "stripes", "gradient", "flat", "checker"])
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    if kind == "noise":
        grey = np.zeros((height, width), np.float32)
        for octave in range(int(rng.integers(2, 6))):
            cell = float(rng.uniform(1.0, 48.0))
            small = rng.random((max(2, int(height / cell)), max(2, int(width / cell))))
            grey += cv2.resize(small.astype(np.float32), (width, height),
                               interpolation=cv2.INTER_CUBIC) * rng.uniform(0.2, 1.0)
        grey = (grey - grey.min()) / max(float(np.ptp(grey)), 1e-6)
    elif kind == "stripes":
        angle = rng.uniform(0, np.pi)
        period = rng.uniform(3.0, 40.0)
        phase = xs * np.cos(angle) + ys * np.sin(angle)
        grey = 0.5 + 0.5 * np.sin(2 * np.pi * phase / period)
    elif kind == "gradient":
        angle = rng.uniform(0, 2 * np.pi)
        ramp = xs * np.cos(angle) + ys * np.sin(angle)
        grey = (ramp - ramp.min()) / max(float(np.ptp(ramp)), 1e-6)
    elif kind == "checker":
        cell = rng.uniform(4.0, 32.0)
        grey = ((np.floor(xs / cell) + np.floor(ys / cell)) % 2).astype(np.float32)
    else:  # nearly textureless
        grey = np.full((height, width), rng.uniform(0.2, 0.8), np.float32)
        grey += rng.normal(0.0, 0.01, (height, width)).astype(np.float32)
    low, high = sorted(rng.uniform(0.0, 1.0, 2))
    grey = low + (high - low + 0.15) * grey
    tint = rng.uniform(0.4, 1.0, 3).astype(np.float32)
    return np.clip(grey[:, :, None] * tint[None, None, :], 0.0, 1.0).astype(np.float32)


def photo_texture(rng: np.random.Generator, height: int, width: int,
                  photos: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
    """A photograph (of `photos`, float32 0..1; default scikit-image's), randomly scaled,
    rotated and placed, filling (height, width, 3)."""
    photos = photos or photo_textures()
    photo = photos[int(rng.integers(len(photos)))]
    scale = float(np.exp(rng.uniform(np.log(0.4), np.log(2.5))))
    angle = float(rng.uniform(-30, 30))
    if scale < 1.0:  # anti-alias before shrinking, as a camera's optics would
        photo = cv2.GaussianBlur(photo, (0, 0), 0.5 / scale)
    ph, pw = photo.shape[:2]
    matrix = cv2.getRotationMatrix2D((pw / 2, ph / 2), angle, scale)
    matrix[:, 2] += (width / 2 - pw / 2 + rng.uniform(-pw, pw) * 0.3,
                     height / 2 - ph / 2 + rng.uniform(-ph, ph) * 0.3)
    texture = cv2.warpAffine(photo, matrix, (width, height), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT_101)
    if rng.random() < 0.3:
        texture = texture[:, :, rng.permutation(3)]
    return texture


def random_texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Photo (60 %) or procedural texture, slightly blurred as a lens would."""
    if rng.random() < 0.6:
        texture = photo_texture(rng, height, width)
    else:
        texture = procedural_texture(rng, height, width)
    return cv2.GaussianBlur(texture, (0, 0), 0.6)


def random_silhouette(rng: np.random.Generator, height: int, width: int,
                      x_range: tuple[float, float]) -> np.ndarray:
    """(height, width) uint8 mask of one object: ellipse, polygon, thin bars, or a blob."""
    mask = np.zeros((height, width), np.uint8)
    cx = rng.uniform(*x_range)
    cy = rng.uniform(0, height)
    size = float(np.exp(rng.uniform(np.log(8), np.log(height * 0.6))))
    kind = rng.choice(["ellipse", "polygon", "polygon", "bars", "blob", "rectangle"])
    if kind == "ellipse":
        axes = (int(size), int(size * rng.uniform(0.3, 1.0)))
        cv2.ellipse(mask, (int(cx), int(cy)), axes, rng.uniform(0, 180), 0, 360, 1, -1)
    elif kind == "polygon":
        count = int(rng.integers(3, 10))
        angles = np.sort(rng.uniform(0, 2 * np.pi, count))
        radii = size * rng.uniform(0.4, 1.0, count)
        points = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], 1)
        cv2.fillPoly(mask, [points.astype(np.int32)], 1)
    elif kind == "rectangle":
        w, h = size * rng.uniform(0.3, 1.5), size * rng.uniform(0.3, 1.5)
        box = cv2.boxPoints(((cx, cy), (w, h), rng.uniform(0, 90)))
        cv2.fillPoly(mask, [box.astype(np.int32)], 1)
    elif kind == "bars":  # thin structures: poles, wires, fences
        angle = rng.uniform(0, np.pi)
        count = int(rng.integers(1, 6))
        gap = rng.uniform(6, 40)
        thickness = int(rng.integers(1, 5))
        length = rng.uniform(0.5, 2.0) * height
        for i in range(count):
            ox = cx + i * gap * np.sin(angle)
            oy = cy - i * gap * np.cos(angle)
            dx, dy = np.cos(angle) * length / 2, np.sin(angle) * length / 2
            cv2.line(mask, (int(ox - dx), int(oy - dy)), (int(ox + dx), int(oy + dy)), 1,
                     thickness)
    else:  # blob: thresholded smooth noise around a centre
        small = rng.random((6, 6)).astype(np.float32)
        field = cv2.resize(small, (int(2 * size) + 1, int(2 * size) + 1),
                           interpolation=cv2.INTER_CUBIC)
        yy, xx = np.mgrid[-1:1:complex(field.shape[0]), -1:1:complex(field.shape[1])]
        blob = (field - (xx ** 2 + yy ** 2)) > 0.0
        x0, y0 = int(cx - size), int(cy - size)
        ys, xs = np.nonzero(blob)
        ys, xs = ys + y0, xs + x0
        keep = (ys >= 0) & (ys < height) & (xs >= 0) & (xs < width)
        mask[ys[keep], xs[keep]] = 1
    return mask


@dataclass
class Surface:
    """d(x, y) = base + gx*(x-cx) + gy*(y-cy) + curvature*((x-cx)^2 + (y-cy)^2), clipped at 0."""

    base: float
    gx: float
    gy: float
    curvature: float
    cx: float
    cy: float

    def disparity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        dx, dy = x - self.cx, y - self.cy
        d = self.base + self.gx * dx + self.gy * dy + self.curvature * (dx * dx + dy * dy)
        return np.maximum(d, 0.0).astype(np.float32)

    def left_x_seen_from_right(self, x_right: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Solve x_l - d(x_l, y) = x_right for x_l (fixed point; |dd/dx| < 0.3 by design)."""
        x_left = x_right + self.disparity(x_right, y)
        for _ in range(FIXED_POINT_STEPS):
            x_left = x_right + self.disparity(x_left, y)
        return x_left


def random_surface(rng: np.random.Generator, low: float, high: float, height: int, width: int,
                   cx: float, cy: float) -> Surface:
    """A plane or gently curved surface whose disparity stays roughly in [low, high]."""
    base = rng.uniform(low, high)
    span = max(high - low, 1.0)
    gx = float(np.clip(rng.normal(0, span / width), -0.2, 0.2))
    gy = float(np.clip(rng.normal(0, span / height), -0.2, 0.2))
    curvature = 0.0
    if rng.random() < 0.35:
        # Gradient 2*c*r stays below 0.08 over the scene's half-diagonal r.
        radius = 0.5 * np.hypot(height, width)
        curvature = float(rng.uniform(-1, 1) * 0.04 / radius)
    return Surface(base, gx, gy, curvature, cx, cy)


def photometric_difference(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Sensor differences of one view: gain, gamma, blur and noise.  image: 0..1 float32."""
    image = np.clip(image * rng.uniform(0.8, 1.2) + rng.uniform(-0.05, 0.05), 0.0, 1.0)
    image = image ** rng.uniform(0.8, 1.25)
    if rng.random() < 0.3:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, 1.2))
    image = image + rng.standard_normal(image.shape, dtype=np.float32) * rng.uniform(0.0, 0.02)
    return np.clip(image, 0.0, 1.0).astype(np.float32)


@dataclass
class Layer:
    """One surface of a scene: disparity field, silhouette over the canvas, texture."""

    surface: Surface
    mask: np.ndarray  # (H, canvas_w): canvas x = left-image x; covered where > 0 (or == label)
    texture: np.ndarray  # (H, canvas_w, 3) float32 0..1
    box: tuple[int, int, int, int] | None = None  # rows y0:y1, columns x0:x1 of the mask
    label: int | None = None  # with a label map shared by several layers: this layer's label

    def covers(self, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        values = self.mask[rows, columns]
        return values == self.label if self.label is not None else values > 0

    def bounding_box(self) -> tuple[int, int, int, int]:
        if self.box is None:
            covered = self.mask == self.label if self.label is not None else self.mask > 0
            rows = np.flatnonzero(covered.any(axis=1))
            cols = np.flatnonzero(covered.any(axis=0))
            self.box = (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)
        return self.box

    def disparity_bounds(self) -> tuple[float, float]:
        """Lower and upper bounds of d over the box: sampled every 8 px, widened by what d
        can move between samples (3 px covers the curvature; the slopes add their share)."""
        y0, y1, x0, x1 = self.bounding_box()
        gy, gx = np.meshgrid(np.append(np.arange(y0, y1, 8), y1 - 1),
                             np.append(np.arange(x0, x1, 8), x1 - 1), indexing="ij")
        d = self.surface.disparity(gx.astype(np.float32), gy.astype(np.float32))
        pad = 3.0 + 8.0 * (abs(self.surface.gx) + abs(self.surface.gy))
        return float(d.min()) - pad, float(d.max()) + pad


def layer_window(layer: Layer, side: str, width: int) -> tuple[slice, slice] | None:
    """The part of a view that a layer can reach: its box, shifted by its disparities in the
    right view.  None when it lies outside the view."""
    y0, y1, x0, x1 = layer.bounding_box()
    if side == "right":
        low, high = layer.disparity_bounds()
        x0, x1 = int(np.floor(x0 - high)) - 1, int(np.ceil(x1 - low)) + 1
    x0, x1 = max(x0, 0), min(x1, width)
    return (slice(y0, y1), slice(x0, x1)) if x1 > x0 and y1 > y0 else None


def render_views(layers: list[Layer], height: int, width: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, left disparity, right, right disparity): each view pixel shows the nearest layer
    (largest disparity) whose silhouette covers the surface point seen there.  Each layer is
    evaluated only over the window it can reach."""
    ys_full = np.arange(height, dtype=np.float32)[:, None].repeat(width, 1)
    xs_full = np.arange(width, dtype=np.float32)[None, :].repeat(height, 0)
    views = []
    for side in ("left", "right"):
        best = np.full((height, width), -1.0, np.float32)
        colour = np.zeros((height, width, 3), np.float32)
        for layer in layers:
            window = layer_window(layer, side, width)
            if window is None:
                continue
            xs, ys = xs_full[window], ys_full[window]
            canvas_w = layer.mask.shape[1]
            x_source = xs if side == "left" else layer.surface.left_x_seen_from_right(xs, ys)
            d = layer.surface.disparity(x_source, ys)
            columns = np.clip(np.rint(x_source).astype(np.int64), 0, canvas_w - 1)
            covered = layer.covers(ys.astype(np.int64), columns)
            covered &= (x_source >= -0.5) & (x_source <= canvas_w - 0.5)
            wins = covered & (d > best[window])
            if not wins.any():
                continue
            sampled = cv2.remap(layer.texture, x_source, ys, cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REFLECT_101)
            np.copyto(best[window], d, where=wins)
            np.copyto(colour[window], sampled, where=wins[:, :, None])
        views.append((colour, best))
    (left, disparity), (right, right_disparity) = views
    return left, disparity, right, right_disparity


def finish_sample(rng: np.random.Generator, config: SceneConfig,
                  views: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> StereoSample:
    """Visibility mask, then the sensor differences and optional grey of `config`."""
    left, disparity, right, right_disparity = views
    non_occluded = visible_in_right(disparity, right_disparity)
    if config.photometric:
        left, right = photometric_difference(rng, left), photometric_difference(rng, right)
    if rng.random() < config.grayscale_chance:
        left = left.mean(axis=2, keepdims=True).repeat(3, axis=2)
        right = right.mean(axis=2, keepdims=True).repeat(3, axis=2)
    return StereoSample(left=(left * 255).astype(np.float32),
                        right=(right * 255).astype(np.float32),
                        disparity_px=disparity.astype(np.float32), non_occluded=non_occluded)


def scene_range(rng: np.random.Generator, config: SceneConfig) -> tuple[float, int]:
    """(largest disparity of the scene, canvas margin the right view needs beyond W)."""
    scene_max = float(np.exp(rng.uniform(np.log(8.0), np.log(config.max_disparity_px))))
    return scene_max, int(np.ceil(scene_max * 1.3)) + 4  # right view sees x_l up to x_r + d


def background_layer(rng: np.random.Generator, low: float, high: float, height: int,
                     width: int, canvas_w: int, texture_of) -> Layer:
    """A surface over the whole canvas with disparity in about [low, high], textured by
    texture_of(rng, height, canvas_w)."""
    surface = random_surface(rng, low, high, height, width, width / 2, height / 2)
    return Layer(surface, np.ones((height, canvas_w), np.uint8),
                 texture_of(rng, height, canvas_w), box=(0, height, 0, canvas_w))


def render_scene(seed: int, config: SceneConfig = SceneConfig()) -> StereoSample:
    """Render one random scene of layered objects, deterministically from `seed`."""
    rng = np.random.default_rng(seed)
    height, width = config.height, config.width
    scene_max, margin = scene_range(rng, config)
    canvas_w = width + margin
    # Disparities spread over the scene's range: a background well above zero (real scenes
    # rarely sit at infinity) and objects between it and the scene's maximum.
    background_low = scene_max * rng.uniform(0.05, 0.3)
    background_top = background_low + scene_max * rng.uniform(0.05, 0.3)
    layers = [background_layer(rng, background_low, background_top, height, width, canvas_w,
                               random_texture)]
    for _ in range(int(rng.integers(config.min_objects, config.max_objects + 1))):
        mask = random_silhouette(rng, height, canvas_w, (-0.1 * width, canvas_w))
        if not mask.any():
            continue
        my, mx = np.nonzero(mask)
        surface = random_surface(rng, background_top, scene_max, height, width,
                                 float(mx.mean()), float(my.mean()))
        layers.append(Layer(surface, mask, random_texture(rng, height, canvas_w)))
    return finish_sample(rng, config, render_views(layers, height, width))


def validation_scene(index: int, config: SceneConfig = SceneConfig()) -> StereoSample:
    """Scene `index` of the fixed synthetic validation set."""
    return render_scene(VALIDATION_SEED_OFFSET + index, config)


def visible_in_right(left_disparity: np.ndarray, right_disparity: np.ndarray) -> np.ndarray:
    """(H, W) bool: the left pixel's surface is what the right view shows around x - d.

    Visible when x - d lies inside the right image and both right pixels around it show a
    disparity within 0.5 px of the left pixel's; pixels on a depth edge count as occluded.
    """
    height, width = left_disparity.shape
    x_right = np.arange(width, dtype=np.float32)[None, :] - left_disparity
    inside = (x_right >= 0) & (x_right <= width - 1)
    rows = np.arange(height)[:, None]
    floor = np.clip(np.floor(x_right).astype(np.int64), 0, width - 1)
    ceil = np.clip(np.ceil(x_right).astype(np.int64), 0, width - 1)  # == floor on a pixel
    same_floor = np.abs(right_disparity[rows, floor] - left_disparity) <= 0.5
    same_ceil = np.abs(right_disparity[rows, ceil] - left_disparity) <= 0.5
    return inside & same_floor & same_ceil
