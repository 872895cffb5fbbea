"""Calibrating a stereo rig from views of a board (`stereo-disp calibrate`): each camera by
cv2.calibrateCamera, then the pair by cv2.stereoCalibrate, views whose reprojection error is
far above the others' dropped and named; the result is the RawRig that `--rectify` reads,
and a report of how good it is.

A view is one pair of images of the board, (H, W) grey uint8 each.  Units: px in the images,
the board's square unit (`--square`, metres by default) for the baseline and T.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from stereo_cli.cameras.boards import Board, BoardFinder, FoundBoard, common_corners
from stereo_cli.cameras.rig import RawRig
from stereo_cli.errors import InputError

MIN_VIEWS = 5
MIN_COMMON_CORNERS = 6  # corners found in both images of a view, for it to count
# A view is dropped when its reprojection error (px, the worse of its two images) is above
# OUTLIER_FACTOR times the median of the views' and above OUTLIER_FLOOR_PX.
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR_PX = 0.5
MAX_ROUNDS = 3
SOLVER_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-6)
# undistortPoints' default few iterations leave tenths of a pixel where distortion is strong
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)


@dataclass(frozen=True)
class BoardView:
    """One view's board: its name, the points of the corners found in both images (N, 3)
    float32 in the square's unit, and those corners in each image (N, 2) float32 px."""
    name: str
    points: np.ndarray
    left_px: np.ndarray
    right_px: np.ndarray


@dataclass
class CalibrationReport:
    """What a calibration found and how well it fits (stereo-disp calibrate's summary)."""
    image_size: tuple[int, int]
    views_found: int = 0
    views_used: list[str] = field(default_factory=list)
    views_dropped: list[str] = field(default_factory=list)  # for their reprojection error
    views_one_side: list[str] = field(default_factory=list)  # board in one image only
    views_without_board: list[str] = field(default_factory=list)
    rms_px: float = float("nan")
    view_errors_px: np.ndarray | None = None  # (used views, 2): left, right rms
    vertical_disparity_px: float = float("nan")  # mean |row difference| once rectified
    essential: np.ndarray | None = None  # E and F of cv2.stereoCalibrate
    fundamental: np.ndarray | None = None

    def lines(self, rig: RawRig) -> list[str]:
        """The summary, a few lines for a person."""
        (k1, k2), baseline = (rig.left_intrinsics, rig.right_intrinsics), \
            float(np.linalg.norm(rig.translation))
        seen = len(self.views_used) + len(self.views_dropped) + len(self.views_one_side) + \
            len(self.views_without_board)
        lines = [f"views: {seen} read, {self.views_found} with the board in both images, "
                 f"{len(self.views_used)} used, {len(self.views_dropped)} dropped"]
        if self.views_dropped:
            lines.append("dropped (reprojection error far above the others'): "
                         + ", ".join(self.views_dropped))
        if self.views_one_side:
            lines.append("board in one image only (skipped): " + ", ".join(self.views_one_side))
        lines += [f"rms reprojection error {self.rms_px:.3f} px",
                  *(f"{side} camera: focal {k[0, 0]:.2f} x {k[1, 1]:.2f} px, principal point "
                    f"({k[0, 2]:.2f}, {k[1, 2]:.2f}) px" for side, k in (("left", k1),
                                                                          ("right", k2))),
                  f"baseline {baseline:.5g} (the unit of --square)",
                  f"vertical disparity after rectification {self.vertical_disparity_px:.3f} px "
                  "(mean row difference of the corners)"]
        return lines


def board_views(images, finder: BoardFinder, report: CalibrationReport) -> list[BoardView]:
    """The BoardViews of (name, left grey, right grey) triples, counting in `report` the
    views whose board was found in one image only or in neither."""
    views = []
    for name, left, right in images:
        left_board, right_board = finder.find(left), finder.find(right)
        if left_board is None or right_board is None:
            (report.views_without_board if left_board is right_board
             else report.views_one_side).append(name)
            continue
        view = view_of(name, finder.board, left_board, right_board)
        if len(view.points) < MIN_COMMON_CORNERS:  # ChArUco: too little seen by both
            report.views_one_side.append(name)
            continue
        views.append(view)
    report.views_found = len(views)
    return views


def view_of(name: str, board: Board, left: FoundBoard, right: FoundBoard) -> BoardView:
    """The view of the corners found in both images."""
    ids, left_px, right_px = common_corners(left, right)
    return BoardView(name, board.points[ids], left_px, right_px)


@dataclass(frozen=True)
class StereoSolution:
    """cv2.stereoCalibrate's answer: the rig, E and F, the rms and per-view errors."""
    rig: RawRig
    essential: np.ndarray
    fundamental: np.ndarray
    rms_px: float
    view_errors_px: np.ndarray  # (views, 2)


def camera_view_errors(views: list[BoardView], size: tuple[int, int], side: str
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, D, per-view rms px) of one camera (`side`: 'left' or 'right') by
    cv2.calibrateCamera over the views."""
    points = [v.points for v in views]
    image_points = [getattr(v, f"{side}_px") for v in views]
    _, matrix, distortion, _, _, _, _, errors = cv2.calibrateCameraExtended(
        points, image_points, size, None, None, criteria=SOLVER_CRITERIA)
    return matrix, distortion.ravel(), errors.ravel()


def camera_solutions(views: list[BoardView], size: tuple[int, int]) -> tuple:
    """(K1, D1, errors1, K2, D2, errors2): each camera alone over the views."""
    return (*camera_view_errors(views, size, "left"), *camera_view_errors(views, size, "right"))


def solve_stereo(views: list[BoardView], size: tuple[int, int], cameras: tuple | None = None
                 ) -> StereoSolution:
    """The pair, its intrinsics refined from each camera's own solution (`cameras`, as
    camera_solutions gives it for these views; solved here when None)."""
    k1, d1, _, k2, d2, _ = cameras or camera_solutions(views, size)
    rms, k1, d1, k2, d2, rotation, translation, essential, fundamental, _, _, errors = \
        cv2.stereoCalibrateExtended(
            [v.points for v in views], [v.left_px for v in views],
            [v.right_px for v in views], k1, d1, k2, d2, size, None, None,
            flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=SOLVER_CRITERIA)
    rig = RawRig(k1, d1.ravel(), k2, d2.ravel(), rotation, translation.ravel(),
                 image_size=size, source="stereo-disp calibrate")
    return StereoSolution(rig, essential, fundamental, float(rms),
                          np.asarray(errors).reshape(-1, 2))


def outliers(errors_px: np.ndarray) -> np.ndarray:
    """(views,) bool: the views whose error (the worse of their images', (views, 2) px) is
    above OUTLIER_FACTOR x the median and above OUTLIER_FLOOR_PX."""
    worst = np.asarray(errors_px, np.float64).reshape(len(errors_px), -1).max(axis=1)
    return (worst > OUTLIER_FACTOR * np.median(worst)) & (worst > OUTLIER_FLOOR_PX)


def check_enough(views: list[BoardView], report: CalibrationReport) -> None:
    if len(views) < MIN_VIEWS:
        one_side = f" ({len(report.views_one_side)} more had it in one image only)" \
            if report.views_one_side else ""
        raise InputError(f"the board was found in both images of {len(views)} view(s)"
                         f"{one_side}: a calibration needs at least {MIN_VIEWS}")


def calibrate_views(views: list[BoardView], size: tuple[int, int],
                    report: CalibrationReport) -> StereoSolution:
    """The stereo solution over `views`, dropping outlier views (each camera's own errors
    first, then the pair's) for up to MAX_ROUNDS rounds; fills `report`."""
    check_enough(views, report)
    try:
        return solved_views(views, size, report)
    except cv2.error:  # degenerate views (all alike, a board seen edge-on)
        raise InputError("OpenCV could not solve the calibration from these views: take the "
                         "board at more distances and tilts, over the whole image") from None


def solved_views(views: list[BoardView], size: tuple[int, int], report: CalibrationReport
                 ) -> StereoSolution:
    """calibrate_views' rounds, once the views are enough."""
    cameras = None
    for _ in range(MAX_ROUNDS):  # each camera alone: a misdetected board shows here first
        cameras = camera_solutions(views, size)
        dropped = outliers(np.maximum(cameras[2], cameras[5]))
        if not dropped.any():
            break
        views, cameras = drop(views, dropped, report), None
    for _ in range(MAX_ROUNDS):
        solution = solve_stereo(views, size, cameras)
        cameras = None  # the views change below: each camera is solved again
        dropped = outliers(solution.view_errors_px)
        if not dropped.any() or len(views) - dropped.sum() < MIN_VIEWS:
            break
        views = drop(views, dropped, report)
    report.views_used = [v.name for v in views]
    report.rms_px = solution.rms_px
    report.view_errors_px = solution.view_errors_px
    report.vertical_disparity_px = vertical_disparity(solution.rig, views, size)
    report.essential, report.fundamental = solution.essential, solution.fundamental
    return solution


def drop(views: list[BoardView], dropped: np.ndarray, report: CalibrationReport
         ) -> list[BoardView]:
    names = [v.name for v, out in zip(views, dropped) if out]
    report.views_dropped += names
    kept = [v for v, out in zip(views, dropped) if not out]
    if len(kept) < MIN_VIEWS:
        raise InputError(f"{', '.join(names)}: the board's corners there fit far worse than in "
                         f"the other views; without them {len(kept)} view(s) are left, and a "
                         f"calibration needs at least {MIN_VIEWS}")
    return kept


def rectified_points(points_px: np.ndarray, intrinsics: np.ndarray, distortion: np.ndarray,
                     rotation: np.ndarray, projection: np.ndarray) -> np.ndarray:
    """(N, 2) raw image points -> where rectification puts them (px)."""
    return cv2.undistortPoints(points_px.reshape(-1, 1, 2).astype(np.float64), intrinsics,
                               distortion, None, rotation, projection,
                               UNDISTORT_CRITERIA).reshape(-1, 2)


def vertical_disparity(rig: RawRig, views: list[BoardView], size: tuple[int, int]) -> float:
    """Mean |row difference| (px) of the views' corners between the two rectified images
    (cv2.stereoRectify with zero disparity at infinity, as --rectify does)."""
    r1, r2, p1, p2, *_ = cv2.stereoRectify(rig.left_intrinsics, rig.left_distortion,
                                           rig.right_intrinsics, rig.right_distortion, size,
                                           rig.rotation, rig.translation.reshape(3, 1),
                                           flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    rows = [np.abs(rectified_points(v.left_px, rig.left_intrinsics, rig.left_distortion, r1,
                                    p1)[:, 1]
                   - rectified_points(v.right_px, rig.right_intrinsics, rig.right_distortion,
                                      r2, p2)[:, 1]) for v in views]
    return float(np.concatenate(rows).mean())


def calibrate(images, board: Board, progress=None) -> tuple[RawRig, CalibrationReport]:
    """(the rig, its report) from (name, left, right) views, each image (H, W) grey
    uint8 or (H, W, 3) RGB of one size; `progress`, if given, wraps the views' iterator
    (a progress bar).  InputError for images of different sizes or too few views."""
    finder = BoardFinder(board)
    report = CalibrationReport(image_size=(0, 0))
    views = board_views(progress(grey_views(images, report)) if progress
                        else grey_views(images, report), finder, report)
    if report.image_size == (0, 0):
        raise InputError("no images to calibrate from")
    return calibrate_views(views, report.image_size, report).rig, report


def grey_views(images, report: CalibrationReport):
    """The (name, left, right) views in grey (to_grey), each image checked to be of the
    first one's size, which `report.image_size` takes."""
    for name, left, right in images:
        left, right = to_grey(left), to_grey(right)
        for image in (left, right):
            size = (image.shape[1], image.shape[0])
            if report.image_size == (0, 0):
                report.image_size = size
            elif size != report.image_size:
                raise InputError(f"{name}: an image of {size[0]}x{size[1]}, the first was "
                                 f"{report.image_size[0]}x{report.image_size[1]}: every "
                                 "image of a calibration has one size")
        yield name, left, right


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 of a grey or RGB image (uint8, or float 0..255)."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(image)
