"""Classical matches: OpenCV's semi-global block matching (SGBM), left-right checked.

One function, `classical_matches`, serves both the command (`--method sgbm`, `sgbm-fused`,
`sgbm-refined`) and training (the refiner's input), so that both see the very same estimate.
Maps are (H, W) float32 px; `kept` is where SGBM's own checks (left-right within 1 px,
uniqueness, speckle filter) keep a match.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stereo_cli.errors import InputError, check_one_size
from stereo_cli.metrics import interpolate_background

DISPARITY_STEP_PX = 16  # SGBM's numDisparities is a multiple of 16
# The range rule: the estimate's 99.5th percentile x 1.1 + 4 px, up to a multiple of 16.
RANGE_PERCENTILE = 99.5
RANGE_MARGIN = 1.1
RANGE_PAD_PX = 4.0
# Without a network, the range is first estimated by SGBM on the pair shrunk this much, over
# the matches that a second pass, shrunk CONFIRMING_SCALE more, confirms (coarse_range); where
# fewer than MIN_CONFIRMED_SHARE of them are confirmed, over all of them.
COARSE_SCALE = 0.25
CONFIRMING_SCALE = 0.5
MIN_CONFIRMED_SHARE = 0.1
LR_TOLERANCE_PX = 1  # SGBM's disp12MaxDiff: the left-right check
SMALL_IMAGE_BLOCK_SIZE_PX = 3  # below SMALL_IMAGE_PX on the short side
SMALL_IMAGE_PX = 240
MODES = {"3-way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "HH": cv2.STEREO_SGBM_MODE_HH,
         "SGBM": cv2.STEREO_SGBM_MODE_SGBM}


@dataclass(frozen=True)
class SgbmSetting:
    """SGBM's choices that hold for every pair: its mode (a key of MODES), its block (px),
    P1 and P2 as factors of C b^2 (C the channels, b the block), the uniqueness ratio (%),
    and the speckle filter's window (px, 0: no filter).  The product scales the window with
    the image's area from its value at 640x480 and takes a 3 px block on small images
    (sgbm_parameters)."""
    block_px: int
    mode: str
    p1_factor: int
    p2_factor: int
    uniqueness_percent: int
    speckle_window_px: int

    def describe(self) -> str:
        return (f"{self.mode}, block {self.block_px}, P1/P2 {self.p1_factor}/{self.p2_factor} "
                f"C b^2, uniqueness {self.uniqueness_percent}, "
                f"speckle {self.speckle_window_px or 'off'}")


# The product's setting, for every method that runs SGBM (docs/methods.md says how it was
# chosen; its window is the one at 640x480).
SETTING = SgbmSetting(5, "3-way", 8, 32, 10, 100)


@dataclass(frozen=True)
class SgbmParameters:
    """What StereoSGBM_create is given: the pair's range, block, channels and speckle window,
    the rest from `setting` (P1, P2 from the block and the channels)."""
    num_disparities: int
    block_size: int
    channels: int
    speckle_window: int
    setting: SgbmSetting = SETTING

    @property
    def p1(self) -> int:
        return self.setting.p1_factor * self.channels * self.block_size ** 2

    @property
    def p2(self) -> int:
        return self.setting.p2_factor * self.channels * self.block_size ** 2


@dataclass(frozen=True)
class ClassicalMatches:
    """SGBM's estimate of a pair: `disparity_px` (H, W) float32 with NaN where no match was
    kept, `kept` (H, W) bool, and the range it searched."""
    disparity_px: np.ndarray
    kept: np.ndarray
    num_disparities: int

    def filled(self) -> np.ndarray:
        """(H, W) float32: the holes filled as the KITTI devkit fills them (0 where a whole
        column had no match)."""
        return background_filled(self.disparity_px)


def background_filled(disparity_px: np.ndarray) -> np.ndarray:
    """(H, W) float32 with NaN holes filled by the devkit's background interpolation; 0 where
    nothing can fill them."""
    return np.nan_to_num(interpolate_background(disparity_px), nan=0.0).astype(np.float32)


def disparity_range(estimate_px: np.ndarray, max_disp: float | None = None) -> int:
    """SGBM's numDisparities for a scene whose disparities `estimate_px` estimates: its
    99.5th percentile x 1.1 + 4 px, up to a multiple of 16, at least 16, and at most
    max_disp (itself up to a multiple of 16).  SGBM errs more with a range wider than the
    scene's."""
    finite = estimate_px[np.isfinite(estimate_px)]
    top = float(np.percentile(finite, RANGE_PERCENTILE)) if finite.size else 0.0
    wanted = up_to_step(max(top, 0.0) * RANGE_MARGIN + RANGE_PAD_PX)
    return min(wanted, up_to_step(max_disp)) if max_disp else wanted


def up_to_step(disparity_px: float) -> int:
    """The multiple of 16 at or above disparity_px, at least 16."""
    return max(DISPARITY_STEP_PX,
               int(np.ceil(disparity_px / DISPARITY_STEP_PX)) * DISPARITY_STEP_PX)


def block_size_for(height: int, width: int, setting: SgbmSetting = SETTING) -> int:
    """SGBM's block for an image of that size: the setting's (at most 3 px on images under
    240 px); InputError for an image too small for it."""
    block = setting.block_px
    if min(height, width) < SMALL_IMAGE_PX:
        block = min(block, SMALL_IMAGE_BLOCK_SIZE_PX)
    if min(height, width) < 2 * block + 1:
        raise InputError(f"image is {width}x{height}: too small for SGBM's {block}x{block} "
                         "block")
    return block


def sgbm_parameters(height: int, width: int, channels: int, num_disparities: int,
                    setting: SgbmSetting = SETTING) -> SgbmParameters:
    """SGBM's parameters for an image of that size and channel count: the setting's block
    (at most 3 px on images under 240 px), P1 and P2, and its speckle window scaled with the
    image's area.  Raises InputError for a range or an image SGBM cannot take."""
    if num_disparities % DISPARITY_STEP_PX or num_disparities <= 0:
        raise InputError(f"SGBM searches a positive multiple of 16 disparities, not "
                         f"{num_disparities}")
    block = block_size_for(height, width, setting)
    if num_disparities >= width:
        raise InputError(f"a disparity range of {num_disparities} px does not fit an image "
                         f"{width} px wide: give a smaller --max-disp")
    speckle = 0
    if setting.speckle_window_px:
        speckle = max(1, int(round(setting.speckle_window_px * height * width / (640 * 480))))
    return SgbmParameters(num_disparities, block, channels, speckle, setting)


def matcher_for(parameters: SgbmParameters):
    """OpenCV's StereoSGBM in the setting's mode, left-right checked within 1 px."""
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=parameters.num_disparities,
        blockSize=parameters.block_size, P1=parameters.p1, P2=parameters.p2,
        disp12MaxDiff=LR_TOLERANCE_PX, uniquenessRatio=parameters.setting.uniqueness_percent,
        speckleWindowSize=parameters.speckle_window,
        speckleRange=2 if parameters.speckle_window else 0,
        mode=MODES[parameters.setting.mode])


def to_sgbm_image(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) float RGB 0..255 (or uint8, or (H, W) grey) -> what SGBM reads: uint8,
    one channel where the three are equal (a grey camera), else three (in the given order:
    OpenCV's costs do not depend on it)."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        rounded = np.rint(image)  # in place from here: a fresh array per step costs more
        image = np.clip(rounded, 0, 255, out=rounded).astype(np.uint8)
    if image.ndim == 3 and image.shape[2] == 3 and \
            np.array_equal(image[..., 0], image[..., 1]) and \
            np.array_equal(image[..., 0], image[..., 2]):
        return np.ascontiguousarray(image[..., 0])
    return np.ascontiguousarray(image)


def to_sgbm_pair(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both views as SGBM reads them (to_sgbm_image), with one channel count: grey only
    when both views are grey."""
    left_u8, right_u8 = to_sgbm_image(left), to_sgbm_image(right)
    if left_u8.ndim != right_u8.ndim:
        left_u8, right_u8 = (np.ascontiguousarray(np.repeat(v[:, :, None], 3, axis=2))
                             if v.ndim == 2 else v for v in (left_u8, right_u8))
    return left_u8, right_u8


def classical_matches(left: np.ndarray, right: np.ndarray, num_disparities: int,
                      setting: SgbmSetting = SETTING) -> ClassicalMatches:
    """SGBM in that setting on a rectified pair (see to_sgbm_image for the inputs) over
    disparities 0..num_disparities - 1."""
    left_u8, right_u8 = to_sgbm_pair(left, right)
    check_one_size(left_u8, right_u8)
    height, width = left_u8.shape[:2]
    channels = 1 if left_u8.ndim == 2 else left_u8.shape[2]
    return matches_with(left_u8, right_u8,
                        sgbm_parameters(height, width, channels, num_disparities, setting))


def matches_with(left_u8: np.ndarray, right_u8: np.ndarray, parameters: SgbmParameters
                 ) -> ClassicalMatches:
    """SGBM with these parameters on a pair as SGBM reads it (uint8, one or three
    channels)."""
    fixed_point = matcher_for(parameters).compute(left_u8, right_u8)  # int16, px x 16
    kept = fixed_point >= 0
    disparity = np.where(kept, fixed_point.astype(np.float32) / 16.0, np.float32(np.nan))
    return ClassicalMatches(disparity.astype(np.float32), kept, parameters.num_disparities)


def widest_range(width: int) -> int:
    """The largest multiple of 16 below `width` (0 when there is none)."""
    return (width - 1) // DISPARITY_STEP_PX * DISPARITY_STEP_PX


def fitting_range(num_disparities: int, width: int) -> int:
    """num_disparities, lowered to the largest multiple of 16 below the image's width."""
    widest = widest_range(width)
    if widest < DISPARITY_STEP_PX:
        raise InputError(f"image is {width} px wide: SGBM needs more than "
                         f"{DISPARITY_STEP_PX}")
    return min(num_disparities, widest)


def classical_estimate(left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                       setting: SgbmSetting = SETTING) -> ClassicalMatches:
    """SGBM in that setting over the scene's range as its own coarse pass finds it (within
    max_disp and the image's width): what `sgbm` and `sgbm-refined` start from, in the
    command and in training alike."""
    num_disparities = coarse_range(left, right, max_disp, setting=setting)
    return classical_matches(left, right, fitting_range(num_disparities, np.shape(left)[1]),
                             setting)


def coarse_range(left: np.ndarray, right: np.ndarray, max_disp: float | None = None,
                 widest_px: float = 160.0, setting: SgbmSetting = SETTING) -> int:
    """The range rule of `disparity_range` applied to SGBM's own estimate on the pair shrunk
    by COARSE_SCALE (searched up to max_disp, else widest_px), over the matches that a
    second pass at half that scale confirms (confirmed_matches): a scene range without a
    network, at a sixteenth of the pixels."""
    widest = max_disp or widest_px
    coarse = shrunk_matches(left, right, COARSE_SCALE, widest, setting)
    if coarse is None:  # too small to shrink: search what fits
        return fitting_range(up_to_step(widest), np.shape(left)[1])
    coarser = shrunk_matches(left, right, COARSE_SCALE * CONFIRMING_SCALE, widest, setting)
    return disparity_range(confirmed_matches(coarse, coarser), max_disp)


def shrunk_matches(left: np.ndarray, right: np.ndarray, scale: float, widest_px: float,
                   setting: SgbmSetting = SETTING) -> np.ndarray | None:
    """SGBM's kept matches (H', W') float32 in full-resolution px (NaN elsewhere) on the pair
    shrunk by `scale`, searched up to widest_px; None where the shrunk pair is too narrow."""
    height, width = np.asarray(left).shape[:2]
    size = (max(1, int(round(width * scale))), max(1, int(round(height * scale))))
    if min(size) < 2 * SMALL_IMAGE_BLOCK_SIZE_PX + 1:
        return None
    widest_small = min(up_to_step(widest_px * scale), widest_range(size[0]))
    if widest_small < DISPARITY_STEP_PX:
        return None
    small_left = cv2.resize(np.asarray(left, np.float32), size, interpolation=cv2.INTER_AREA)
    small_right = cv2.resize(np.asarray(right, np.float32), size, interpolation=cv2.INTER_AREA)
    return classical_matches(small_left, small_right, widest_small,
                             setting).disparity_px / scale


def confirmed_matches(coarse_px: np.ndarray, coarser_px: np.ndarray | None) -> np.ndarray:
    """(H', W') float32: the coarse pass's matches (full-resolution px, NaN = none) where the
    coarser pass, brought to its size, agrees within one of its own pixels (1 / its scale in
    full-resolution px).  False matches in low texture (a bare wall's sensor noise) are
    kept by SGBM's checks at one scale but land elsewhere at the other; the scene's
    structure does not.  The coarse matches as they are where too few are confirmed."""
    if coarser_px is None:
        return coarse_px
    scale_ratio = coarser_px.shape[1] / coarse_px.shape[1]
    tolerance_px = 1.0 / (COARSE_SCALE * scale_ratio)
    coarser = cv2.resize(np.nan_to_num(coarser_px, nan=-1.0),
                         (coarse_px.shape[1], coarse_px.shape[0]),
                         interpolation=cv2.INTER_NEAREST)
    agree = np.isfinite(coarse_px) & (coarser >= 0) & (np.abs(coarse_px - coarser) <= tolerance_px)
    if agree.sum() < MIN_CONFIRMED_SHARE * np.isfinite(coarse_px).sum():
        return coarse_px
    return np.where(agree, coarse_px, np.nan).astype(np.float32)
