"""`--rectify auto`: a pair rectified by what its own views show, for pairs that never saw a
calibration (3D photos, two webcams, a phone moved sideways).

1. Matches: SIFT features of both views (OpenCV core), nearest neighbours kept by Lowe's
   ratio test and only where each is the other's nearest.
2. Geometry: a fundamental matrix by MAGSAC++ (`cv2.USAC_MAGSAC`) keeps the matches that
   agree with one rigid scene; a robust fit of their vertical disparity keeps those whose
   rows a small misalignment explains.
3. Refusals: too few matches left, or a scene that one homography explains (a plane: its
   matches cannot tell a rotated camera from a slanted surface).
4. Rows: the quasi-Euclidean model (`uncalibrated.py`) fitted to the matches; a pair whose
   rows already agree (within ROWS_AGREE_PX everywhere) keeps its views as they are.
5. Converged pairs: the right view shifted left by whole pixels until the matches'
   disparities are positive (`uncalibrated.offset_for_converged`).

A folder from one camera gets one rectification from the pooled matches of its first
MAX_POOLED_PAIRS pairs (`AutoRectifier.prepare`); `save` / `read_saved` keep it in a file
that `--rectify FILE` reads back.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereo_cli.cameras.calibration import CalibrationError
from stereo_cli.cameras.file_storage import opened_storage, storage_image_size, storage_matrix
from stereo_cli.cameras.uncalibrated import (PARAMETERS, assumed_focal_px, disparity_stats,
                                             fit_model, homographies, largest_row_error_px,
                                             offset_for_converged, row_model, shifted_left,
                                             transformed)

MAX_FEATURES = 4000
RATIO = 0.75  # Lowe's ratio test
FUNDAMENTAL_PX = 1.0  # MAGSAC++'s threshold, px from the epipolar line
MIN_MATCHES = 40  # fewer consistent matches than this cannot fix the geometry
PLANAR_SHARE = 0.9  # a homography within 1 px of this share of them: a plane, refused
ROWS_AGREE_PX = 0.3  # rows within this everywhere: already rectified, left as it is
MAX_POOLED_PAIRS = 20
MAX_FEATURE_SIDE_PX = 2000  # larger views are matched at this long side, points scaled back
SAVED_KIND = "stereo-disp --rectify auto"


@dataclass(frozen=True)
class RowReport:
    """What the estimate found: `matches` kept (from `pairs` pairs), the vertical disparity
    (median, 95th percentile, px) of those matches before and after, how the right view was
    turned (degrees, clockwise as seen) and scaled against the left, the converged offset
    (px), and whether the views were left as they were (`already_rectified`)."""
    matches: int
    pairs: int
    rows_before_px: tuple[float, float]
    rows_after_px: tuple[float, float]
    right_roll_deg: float
    right_scale: float
    offset_px: float
    already_rectified: bool

    def summary(self) -> str:
        """One line, as `calibrate` prints its errors."""
        source = f"{self.matches} matches" + (f" of {self.pairs} pairs" if self.pairs > 1
                                              else "")
        after = (f"rows {self.rows_after_px[0]:.2f} px median, {self.rows_after_px[1]:.2f} px "
                 "95th percentile")
        if self.already_rectified:
            how = f"already rectified ({after}), views left as they are"
        else:
            how = (f"{after} (were {self.rows_before_px[0]:.2f} / "
                   f"{self.rows_before_px[1]:.2f}); the right view was turned "
                   f"{self.right_roll_deg:+.2f} deg and scaled {self.right_scale:.4f}")
        offset = f"; converged: right view shifted {self.offset_px:.0f} px left" \
            if self.offset_px else ""
        return f"--rectify auto from {source}: {how}{offset}"


@dataclass(frozen=True)
class HomographyRectification:
    """The homographies (3x3, raw px -> rectified px) of raw views of `size` (width, height);
    the right one holds `offset_px`, the converged shift that depth takes back out."""
    left_homography: np.ndarray
    right_homography: np.ndarray
    offset_px: float
    size: tuple[int, int]
    report: RowReport | None = None  # None when read from a file

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rectified views (H, W, 3) float32, in the left view's frame; 0 where no raw
        pixel lands."""
        check_same_size(left, right)
        if (left.shape[1], left.shape[0]) != tuple(self.size):
            raise CalibrationError(f"--rectify auto: the rectification is for {self.size[0]}x"
                                   f"{self.size[1]} views, these are {left.shape[1]}x"
                                   f"{left.shape[0]}")
        return warped(left, self.left_homography), warped(right, self.right_homography)


def warped(image: np.ndarray, homography: np.ndarray) -> np.ndarray:
    """`image` resampled (bicubic, kept within 0..255) through `homography`; itself where
    that is the identity.  Bicubic, not bilinear: a view turned by a fraction of a degree is
    resampled everywhere, and bilinear blurs it (docs/experiments.md)."""
    if np.allclose(homography / homography[2, 2], np.eye(3), atol=1e-12):
        return image
    height, width = image.shape[:2]
    resampled = cv2.warpPerspective(image, homography, (width, height), flags=cv2.INTER_CUBIC,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.clip(resampled, 0, 255, out=resampled)


def check_same_size(left: np.ndarray, right: np.ndarray) -> None:
    if left.shape[:2] != right.shape[:2]:
        raise CalibrationError(f"--rectify auto: the views differ in size ({left.shape[1]}x"
                               f"{left.shape[0]} and {right.shape[1]}x{right.shape[0]})")


def grey_for_features(image: np.ndarray) -> tuple[np.ndarray, float]:
    """(uint8 grey view, scale) for feature detection: views longer than
    MAX_FEATURE_SIDE_PX are shrunk by `scale` (< 1)."""
    image = np.asarray(image, np.float32)
    grey = image if image.ndim == 2 else cv2.cvtColor(image[:, :, :3], cv2.COLOR_RGB2GRAY)
    scale = min(1.0, MAX_FEATURE_SIDE_PX / max(grey.shape))
    if scale < 1:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(grey), 0, 255).astype(np.uint8), scale


def matched_points(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(left points, right points) (N, 2) float64 px of the views' SIFT matches that pass
    the ratio test and are each other's nearest neighbours."""
    sift = cv2.SIFT_create(nfeatures=MAX_FEATURES)
    (left_grey, scale), (right_grey, _) = grey_for_features(left), grey_for_features(right)
    left_keys, left_descriptors = sift.detectAndCompute(left_grey, None)
    right_keys, right_descriptors = sift.detectAndCompute(right_grey, None)
    empty = np.zeros((0, 2))
    if left_descriptors is None or right_descriptors is None or \
            len(left_keys) < 2 or len(right_keys) < 2:
        return empty, empty
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    forward = matcher.knnMatch(left_descriptors, right_descriptors, k=2)
    backward = {m.queryIdx: m.trainIdx
                for m in matcher.match(right_descriptors, left_descriptors)}
    kept = [pair[0] for pair in forward if len(pair) == 2
            and pair[0].distance < RATIO * pair[1].distance
            and backward.get(pair[0].trainIdx) == pair[0].queryIdx]
    if not kept:
        return empty, empty
    left_points = np.array([left_keys[m.queryIdx].pt for m in kept], np.float64)
    right_points = np.array([right_keys[m.trainIdx].pt for m in kept], np.float64)
    # keypoints sit at pixel centres of the shrunk view: scale about the corner's centre
    return (left_points + 0.5) / scale - 0.5, (right_points + 0.5) / scale - 0.5


def consistent_matches(left_points: np.ndarray, right_points: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left points, right points, row model): the matches that one rigid scene and a small
    misalignment explain, and the linear fit of their vertical disparity
    (`uncalibrated.row_model`'s); CalibrationError when too few are left, or when one plane
    (a homography) explains them."""
    few = ("--rectify auto: only {} matches agree on the geometry (at least "
           f"{MIN_MATCHES} are needed); the views may show too little texture, or too little "
           "of the same scene: give a calibration (--rectify CALIB)")
    if len(left_points) < MIN_MATCHES:
        raise CalibrationError(few.format(len(left_points)))
    _, mask = cv2.findFundamentalMat(left_points, right_points, cv2.USAC_MAGSAC,
                                     FUNDAMENTAL_PX, 0.999, 10000)
    inliers = mask.ravel().astype(bool) if mask is not None else np.zeros(0, bool)
    if inliers.sum() < MIN_MATCHES:
        raise CalibrationError(few.format(int(inliers.sum())))
    left_points, right_points = left_points[inliers], right_points[inliers]
    homography, _ = cv2.findHomography(left_points, right_points, cv2.USAC_MAGSAC,
                                       FUNDAMENTAL_PX)
    if homography is not None:
        transfer_px = np.linalg.norm(transformed(homography, left_points) - right_points,
                                     axis=1)
        share = float(np.mean(transfer_px <= FUNDAMENTAL_PX))
        if share >= PLANAR_SHARE:
            raise CalibrationError(
                f"--rectify auto: one plane explains {share:.0%} of the matches, so they "
                "cannot tell a turned camera from a slanted surface; use a pair with depth "
                "in it, or give a calibration (--rectify CALIB)")
    coefficients, on_rows = row_model(left_points, right_points)
    if on_rows.sum() < MIN_MATCHES:
        raise CalibrationError(few.format(int(on_rows.sum())))
    return left_points[on_rows], right_points[on_rows], coefficients


def estimate_rectification(views: list[tuple[np.ndarray, np.ndarray]]
                           ) -> HomographyRectification:
    """One rectification from the pooled matches of `views` ((left, right) pairs of one
    size); CalibrationError for what cannot be rectified (see the module's refusals)."""
    size = (views[0][0].shape[1], views[0][0].shape[0])
    pooled_left, pooled_right = [], []
    for left, right in views:
        check_same_size(left, right)
        if (left.shape[1], left.shape[0]) != size:
            raise CalibrationError("--rectify auto: the pairs differ in size; one "
                                   "rectification is for views of one size")
        left_points, right_points = matched_points(left, right)
        pooled_left.append(left_points)
        pooled_right.append(right_points)
    left_points, right_points, coefficients = consistent_matches(np.concatenate(pooled_left),
                                                                 np.concatenate(pooled_right))
    before = np.abs(left_points[:, 1] - right_points[:, 1])
    already = largest_row_error_px(coefficients, size) <= ROWS_AGREE_PX
    if already:
        parameters, left_h, right_h = np.zeros(len(PARAMETERS)), np.eye(3), np.eye(3)
    else:
        parameters = fit_model(left_points, right_points, size)
        left_h, right_h = homographies(parameters, size, assumed_focal_px(size))
    disparities, after = disparity_stats(left_h, right_h, left_points, right_points)
    offset = offset_for_converged(disparities)
    report = RowReport(len(left_points), len(views),
                       (float(np.median(before)), float(np.percentile(before, 95))),
                       (float(np.median(after)), float(np.percentile(after, 95))),
                       -float(np.degrees(parameters[PARAMETERS.index("right_roll_rad")])),
                       float(np.exp(parameters[PARAMETERS.index("right_log_scale")])),
                       offset, already)
    return HomographyRectification(left_h, shifted_left(right_h, offset), offset, size, report)


class AutoRectifier:
    """The Camera's rectifier for `--rectify auto` (or a saved one, `fixed`): the first pair
    it rectifies is estimated from (unless `prepare` pooled pairs first), and every later
    pair gets the same homographies.  It gives depth no geometry (`gives_calibration`)."""
    gives_calibration = False

    def __init__(self, fixed: HomographyRectification | None = None):
        self.rectification = fixed

    def prepare(self, views: list[tuple[np.ndarray, np.ndarray]]) -> HomographyRectification:
        """Estimate the one rectification from these views' pooled matches."""
        self.rectification = estimate_rectification(views)
        return self.rectification

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.rectification is None:
            self.prepare([(left, right)])
        return self.rectification.rectify(left, right)

    @property
    def offset_px(self) -> float:
        """The converged shift the rectified disparities hold (0 before any estimate)."""
        return self.rectification.offset_px if self.rectification else 0.0

    def calibration_of_rectified(self, width: int, height: int):
        return None


def saved_text(rectification: HomographyRectification) -> str:
    """The rectification as OpenCV FileStorage YAML: H1, H2 (the right's with the offset),
    offset_px, image_width, image_height, which `--rectify FILE` reads back."""
    storage = cv2.FileStorage("rectification.yml", cv2.FILE_STORAGE_WRITE
                              | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML)
    storage.write("kind", SAVED_KIND)
    storage.write("image_width", int(rectification.size[0]))
    storage.write("image_height", int(rectification.size[1]))
    storage.write("H1", np.asarray(rectification.left_homography, np.float64))
    storage.write("H2", np.asarray(rectification.right_homography, np.float64))
    storage.write("offset_px", float(rectification.offset_px))
    return storage.releaseAndGetString()


def read_saved(path: str | Path) -> HomographyRectification | None:
    """The rectification `saved_text` wrote to `path`, or None when the file holds none."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            head = handle.read(4096)
    except OSError:
        return None  # not a file: read_rig says what it is
    if SAVED_KIND.encode() not in head:
        return None
    with opened_storage(path) as storage:
        if storage is None or storage.getNode("kind").string() != SAVED_KIND:
            return None
        left = storage_matrix(storage, "H1", (3, 3))
        right = storage_matrix(storage, "H2", (3, 3))
        size = storage_image_size(storage)
        offset = storage.getNode("offset_px")
        if left is None or right is None or size is None or not offset.isReal():
            raise CalibrationError(f"{path}: a saved --rectify auto needs H1, H2, offset_px, "
                                   "image_width and image_height")
        return HomographyRectification(left, right, offset.real(), size)
