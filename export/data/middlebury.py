"""Middlebury 2014 / MiddEval3 scenes: im0.png, im1.png, disp0GT.pfm, mask0nocc.png, calib.txt."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from export.data.sample import StereoSample
from stereo_cli.io.files import read_image_rgb, read_pfm


def read_calib(path: str | Path) -> dict[str, object]:
    """calib.txt -> {'cam0': (3, 3) array, 'cam1': ..., 'doffs': float, 'baseline': mm, 'width',
    'height', 'ndisp', 'vmin', 'vmax': numbers}."""
    calib: dict[str, object] = {}
    for line in Path(path).read_text().splitlines():
        if "=" not in line:
            continue
        key, value = (part.strip() for part in line.split("=", 1))
        if value.startswith("["):
            rows = value.strip("[]").split(";")
            calib[key] = np.array([[float(v) for v in row.split()] for row in rows])
        else:
            number = float(value)
            calib[key] = int(number) if number.is_integer() and key != "doffs" else number
    return calib


def depth_mm(disparity_px: np.ndarray, calib: dict[str, object]) -> np.ndarray:
    """Depth in mm = baseline * f / (d + doffs)."""
    focal = float(np.asarray(calib["cam0"])[0, 0])
    return float(calib["baseline"]) * focal / (disparity_px + float(calib["doffs"]))


def middlebury_scenes(root: str | Path) -> list[Path]:
    """Scene folders under `root` that hold im0.png, im1.png and disp0GT.pfm."""
    return sorted(p.parent for p in Path(root).rglob("disp0GT.pfm")
                  if (p.parent / "im0.png").is_file() and (p.parent / "im1.png").is_file())


def read_middlebury(scene: str | Path) -> StereoSample:
    """One scene: GT with inf turned to NaN; mask0nocc.png (255 = non-occluded) if present."""
    scene = Path(scene)
    disparity_px = read_pfm(scene / "disp0GT.pfm")
    disparity_px = np.where(np.isfinite(disparity_px), disparity_px, np.nan).astype(np.float32)
    non_occluded = None
    mask_path = scene / "mask0nocc.png"
    if mask_path.is_file():
        non_occluded = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE) == 255
    return StereoSample(read_image_rgb(scene / "im0.png"), read_image_rgb(scene / "im1.png"),
                        disparity_px, non_occluded)
