"""Stereo data: a synthetic world with exact ground truth, readers of real datasets, augmentation.

Every source yields `StereoSample`s: RGB float32 images in 0..255 and a left-view disparity in
pixels with NaN where the ground truth is unknown.
"""
from export.data.sample import StereoSample

__all__ = ["StereoSample"]
