"""Training augmentation (Section 4.1 of the paper; docs/architecture.md): one spatial transform for both views, with
disparity scaled by the horizontal zoom; chromatic changes per image plus a small extra one on
the right image."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from export.data.sample import StereoSample


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the paper's augmentation."""

    zoom: tuple[float, float] = (0.82, 1.82)
    squeeze: float = 0.3  # log aspect change: x and y zoom differ by exp(U(+-squeeze))
    gamma: tuple[float, float] = (0.7, 1.5)
    brightness: float = 0.2  # additive, on 0..1 images
    contrast: tuple[float, float] = (0.8, 1.4)
    colour: tuple[float, float] = (0.8, 1.2)  # per-channel gain
    noise_sigma: float = 0.06
    right_extra: float = 0.03  # extra independent gain/gamma spread on the right image


def random_crop_zoom(sample: StereoSample, crop_hw: tuple[int, int], rng: np.random.Generator,
                     config: AugmentConfig = AugmentConfig()) -> StereoSample:
    """Zoom (x and y separately), then crop `crop_hw` at a random place (the translation).

    Images resize bilinearly; ground truth resizes nearest-neighbour (it may be sparse) and is
    multiplied by the horizontal zoom.  The zoom is raised where needed to cover the crop.
    """
    crop_h, crop_w = crop_hw
    height, width = sample.disparity_px.shape
    zoom = rng.uniform(*config.zoom)
    aspect = np.exp(rng.uniform(-config.squeeze, config.squeeze))
    zoom_x = max(zoom * np.sqrt(aspect), (crop_w + 1) / width)
    zoom_y = max(zoom / np.sqrt(aspect), (crop_h + 1) / height)
    new_w, new_h = int(round(width * zoom_x)), int(round(height * zoom_y))
    zoom_x = new_w / width  # the zoom actually applied
    top = int(rng.integers(0, new_h - crop_h + 1))
    left_edge = int(rng.integers(0, new_w - crop_w + 1))
    window = (slice(top, top + crop_h), slice(left_edge, left_edge + crop_w))

    def resize(array: np.ndarray, nearest: bool) -> np.ndarray:
        mode = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.resize(array, (new_w, new_h), interpolation=mode)[window]

    non_occluded = None
    if sample.non_occluded is not None:
        non_occluded = resize(sample.non_occluded.astype(np.uint8), True) > 0
    return StereoSample(
        left=resize(sample.left, False), right=resize(sample.right, False),
        disparity_px=resize(sample.disparity_px, True) * np.float32(zoom_x),
        non_occluded=non_occluded)


def chromatic(sample: StereoSample, rng: np.random.Generator,
              config: AugmentConfig = AugmentConfig()) -> StereoSample:
    """Gamma, brightness, contrast, colour and noise: the same draw for both views, plus a
    small independent one for the right view.  Geometry and ground truth are untouched."""
    gamma = rng.uniform(*config.gamma)
    brightness = rng.normal(0.0, config.brightness)
    contrast = rng.uniform(*config.contrast)
    colour = rng.uniform(*config.colour, size=3)
    sigma = rng.uniform(0.0, config.noise_sigma)

    def perturb(image: np.ndarray, gamma: float, gain: np.ndarray) -> np.ndarray:
        x = np.clip(image * np.float32(1 / 255), 0.0, 1.0) ** np.float32(gamma)
        x = (x - 0.5) * np.float32(contrast) + np.float32(0.5 + brightness)
        x *= gain.astype(np.float32)[None, None, :]
        x += rng.standard_normal(x.shape, dtype=np.float32) * np.float32(sigma)
        return np.clip(x, 0.0, 1.0) * np.float32(255.0)

    extra = config.right_extra
    right_gamma = gamma * rng.uniform(1 - extra, 1 + extra)
    right_gain = colour * rng.uniform(1 - extra, 1 + extra, size=3)
    return StereoSample(perturb(sample.left, gamma, colour),
                        perturb(sample.right, right_gamma, right_gain),
                        sample.disparity_px, sample.non_occluded)
