"""Make examples/synthetic_{left,right}.png and synthetic_disp.png: one colour scene of our
synthetic world (export/data/synthetic.py, textures from scikit-image's bundled photos and
procedural noise) with its exact ground truth, as a KITTI 16-bit disparity PNG (0 = pixels
the right view does not see).  Deterministic: rerunning writes the same files.

    python examples/make_synthetic_pair.py

The tests pin the shipped model's output on this pair (tests/test_golden.py): a colour pair
with ground truth catches channel-order, value-range, padding and cropping bugs that the grey
desk pair cannot.
"""
from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from export.data.synthetic import SceneConfig, render_scene  # noqa: E402
from stereo_cli.io.files import write_kitti_png  # noqa: E402

SEED = 2_000_026  # outside the training and validation seeds; of 2,000,001-040 the one
# with the most texture (mean horizontal Sobel) in colour, bar one periodic pattern
# 250x500: neither side a multiple of 64, so the graph's padding and cropping are exercised
CONFIG = SceneConfig(height=250, width=500, max_disparity_px=96.0, photometric=False,
                     grayscale_chance=0.0)


def main() -> None:
    sample = render_scene(SEED, CONFIG)
    left, right = (np.clip(np.rint(v), 0, 255).astype(np.uint8) for v in (sample.left,
                                                                          sample.right))
    assert left.ndim == 3 and np.abs(left[..., 0].astype(int) - left[..., 2]).mean() > 5, \
        "pick a seed with a colour scene"
    truth = np.where(sample.non_occluded, sample.disparity_px, np.nan) \
        if sample.non_occluded is not None else sample.disparity_px
    folder = ROOT / "examples"
    cv2.imwrite(str(folder / "synthetic_left.png"), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "synthetic_right.png"), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    write_kitti_png(folder / "synthetic_disp.png", truth)
    print(f"examples/synthetic_*.png: {CONFIG.width}x{CONFIG.height}, disparity "
          f"{np.nanmin(truth):.1f}-{np.nanmax(truth):.1f} px, "
          f"{np.isfinite(truth).mean():.0%} of pixels with ground truth")


if __name__ == "__main__":
    main()
