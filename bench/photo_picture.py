"""The README's 3D-photo picture: a real MPO run with `--rectify auto`.

    python -m bench.photo_picture PHOTO.mpo [--out docs/3d_photo.jpg]

Top: the rectified left view and the default method's disparity (turbo, with a legend, from
0 to the matches' largest disparity), both cut to where the two views overlap (a converged
camera's right view, shifted back, leaves the left view's right edge without a partner).
Bottom: one stretch of both views, three times enlarged, as a red-cyan anaglyph (left red,
right cyan) before and after the rectification, with the right view shifted by the matches'
median disparity so that the scene lies on itself: what is left between the two is the rows'
disagreement (and depth), and a horizontal line marks one row.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from stereo_cli import predict
from stereo_cli.cameras.auto_rectify import estimate_rectification, matched_points
from stereo_cli.cameras.stereo_photos import read_mpo
from stereo_cli.colormap import Colouring

ZOOM = 3
CROP = (160, 100)  # width, height of the enlarged stretch (px of the photo)


def anaglyph(left: np.ndarray, right: np.ndarray, shift_px: float, corner) -> np.ndarray:
    """Red-cyan anaglyph of the stretch at `corner` (x, y), the right view moved by
    `shift_px` to the right, enlarged ZOOM times, with a line along its middle row."""
    grey = [cv2.cvtColor(np.clip(v, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
            for v in (left, right)]
    moved = cv2.warpAffine(grey[1], np.float32([[1, 0, shift_px], [0, 1, 0]]),
                           grey[1].shape[::-1])
    x, y = corner
    width, height = CROP
    stack = np.dstack([grey[0], moved, moved])[y:y + height, x:x + width]
    big = cv2.resize(stack, None, fx=ZOOM, fy=ZOOM, interpolation=cv2.INTER_NEAREST)
    big[big.shape[0] // 2] = (255, 255, 0)
    return big


def picture(path: Path) -> np.ndarray:
    left, right = read_mpo(path)
    rectification = estimate_rectification([(left, right)])
    rectified = rectification.rectify(left, right)
    disparity = predict(*rectified)
    left_points, right_points = matched_points(left, right)
    matched = left_points[:, 0] - right_points[:, 0] + rectification.offset_px
    overlap = left.shape[1] - int(rectification.offset_px)
    colour = Colouring(color_range=(0.0, float(np.percentile(matched, 99))),
                       legend=True).image(disparity[:, :overlap])
    top_left = np.clip(rectified[0][:, :overlap], 0, 255).astype(np.uint8)
    top_right = cv2.resize(colour, (top_left.shape[1], int(colour.shape[0] * top_left.shape[1]
                                                         / colour.shape[1])))
    height = max(top_left.shape[0], top_right.shape[0])
    top = np.hstack([np.pad(v, ((0, height - v.shape[0]), (0, 0), (0, 0)))
                     for v in (top_left, top_right)])
    raw_shift = float(np.median(left_points[:, 0] - right_points[:, 0]))
    corner = (left.shape[1] // 2 - CROP[0] // 2, left.shape[0] // 3)
    before = anaglyph(left, right, raw_shift, corner)
    after = anaglyph(*rectified, raw_shift + rectification.offset_px, corner)
    bottom = np.hstack([before, np.full((before.shape[0], 8, 3), 255, np.uint8), after])
    scale = top.shape[1] / bottom.shape[1]
    bottom = cv2.resize(bottom, (top.shape[1], int(bottom.shape[0] * scale)),
                        interpolation=cv2.INTER_NEAREST)
    print(rectification.report.summary())
    return np.vstack([top, np.full((8, top.shape[1], 3), 255, np.uint8), bottom])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("photo", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/3d_photo.jpg"))
    arguments = parser.parse_args()
    image = picture(arguments.photo)
    cv2.imwrite(str(arguments.out), image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 88])


if __name__ == "__main__":
    main()
