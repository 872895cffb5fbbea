"""Calibration boards and finding them in an image: chessboards (OpenCV's `patternSize`, the
inner corners) and ChArUco boards (`cv2.aruco`).

A found board is its corners in the image (N, 2) float32 px and the ids of those corners
(0..count-1 in the board's own order), so that the two views of a pair can be matched corner
by corner, and each corner's point on the board (`Board.points`, in the unit of the square).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stereo_cli.errors import InputError

# Fewer ChArUco corners than this in a view is no view (calibrateCamera needs 4 per view
# for a homography, and a few more to say anything about distortion).
MIN_CHARUCO_CORNERS = 6
MAX_SUBPIXEL_HALF_WINDOW_PX = 6
SUBPIXEL_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)


def parse_size(text: str, what: str = "--board") -> tuple[int, int]:
    """'9x6' -> (9, 6); InputError for anything else (each at least 2)."""
    parts = str(text).lower().replace("×", "x").split("x")
    try:
        cols, rows = (int(part) for part in parts)
    except ValueError:
        raise InputError(f"{what} {text!r}: give COLSxROWS, e.g. 9x6") from None
    if cols < 2 or rows < 2:
        raise InputError(f"{what} {text!r}: at least 2x2")
    return cols, rows


@dataclass(frozen=True)
class FoundBoard:
    """The board's corners found in one image: `corners_px` (N, 2) float32 and their `ids`
    (N,) int (indices into Board.points)."""
    corners_px: np.ndarray
    ids: np.ndarray


@dataclass(frozen=True)
class Board:
    """A chessboard of `cols` x `rows` inner corners, or (with `dictionary`) a ChArUco board
    of `cols` x `rows` squares; `square` is the side of a square in the unit depth is to
    come out in (metres by default), `marker` a ChArUco marker's side in that unit."""
    cols: int
    rows: int
    square: float = 1.0
    dictionary: str | None = None
    marker: float | None = None

    @property
    def is_charuco(self) -> bool:
        return self.dictionary is not None

    def describe(self) -> str:
        if self.is_charuco:
            return (f"ChArUco {self.cols}x{self.rows} squares ({self.dictionary}, "
                    f"square {self.square:g}, marker {self.marker:g})")
        return f"chessboard {self.cols}x{self.rows} inner corners (square {self.square:g})"

    @property
    def points(self) -> np.ndarray:
        """(N, 3) float32: each corner on the board's plane (z = 0), in the square's unit,
        in the order corner ids count: row by row, `cols` (chessboard) or `cols` - 1
        (ChArUco) corners a row."""
        across = self.cols - 1 if self.is_charuco else self.cols
        down = self.rows - 1 if self.is_charuco else self.rows
        grid = np.mgrid[0:across, 0:down].T.reshape(-1, 2).astype(np.float32)
        return np.hstack([grid * self.square, np.zeros((len(grid), 1), np.float32)])

    def check(self) -> "Board":
        """Itself, or InputError for sizes OpenCV cannot take."""
        if not (np.isfinite(self.square) and self.square > 0):
            raise InputError(f"--square {self.square:g}: must be positive")
        if self.is_charuco:
            if self.marker is None or not (0 < self.marker < self.square):
                raise InputError("--marker: a ChArUco marker is smaller than its square "
                                 f"(square {self.square:g}, marker {self.marker})")
            charuco_dictionary(self.dictionary)
        return self


def charuco_dictionary(name: str):
    """cv2.aruco's predefined dictionary `name` (DICT_4X4_50 ...; the DICT_ may be left out)."""
    key = name.upper() if name.upper().startswith("DICT_") else "DICT_" + name.upper()
    if not key.startswith("DICT_") or not hasattr(cv2.aruco, key):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise InputError(f"--dictionary {name!r}: one of {', '.join(known[:6])}, ...")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key))


class BoardFinder:
    """Finds one board in grey uint8 images (detectors made once)."""

    def __init__(self, board: Board):
        self.board = board.check()
        self.charuco = None
        if board.is_charuco:
            opencv_board = cv2.aruco.CharucoBoard((board.cols, board.rows), board.square,
                                                  board.marker,
                                                  charuco_dictionary(board.dictionary))
            self.charuco = cv2.aruco.CharucoDetector(opencv_board)

    def find(self, grey: np.ndarray) -> FoundBoard | None:
        """The board in `grey` (H, W) uint8, or None when it is not (wholly) found."""
        if self.charuco is not None:
            return self.find_charuco(grey)
        return find_chessboard(grey, (self.board.cols, self.board.rows))

    def find_charuco(self, grey: np.ndarray) -> FoundBoard | None:
        corners, ids, _, _ = self.charuco.detectBoard(grey)
        if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
            return None
        return FoundBoard(corners.reshape(-1, 2).astype(np.float32), ids.ravel().astype(int))


def find_chessboard(grey: np.ndarray, pattern: tuple[int, int]) -> FoundBoard | None:
    """All cols x rows inner corners by cv2.findChessboardCornersSB, else by
    cv2.findChessboardCorners refined with cv2.cornerSubPix; None when neither finds them.
    The corners are put in one orientation (the first corner above, else left of, the
    last), so that the two views of a pair agree on which corner is which."""
    found, corners = cv2.findChessboardCornersSB(grey, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCorners(grey, pattern, flags=flags)
        if not found:
            return None
    # cornerSubPix after either: on our rendered boards it takes the corners' mean error
    # from 0.25 px (findChessboardCornersSB alone) to 0.05 px
    corners = corners.reshape(-1, 1, 2).astype(np.float32)
    half = subpixel_half_window(corners.reshape(-1, 2), pattern)
    corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), SUBPIXEL_CRITERIA)
    corners = canonical_order(corners.reshape(-1, 2).astype(np.float32))
    return FoundBoard(corners, np.arange(len(corners)))


def subpixel_half_window(corners_px: np.ndarray, pattern: tuple[int, int]) -> int:
    """cornerSubPix's half window (px): a quarter of the smallest spacing between
    neighbouring corners, within 2..MAX_SUBPIXEL_HALF_WINDOW_PX, so that the window never
    reaches the next corner."""
    grid = corners_px.reshape(pattern[1], pattern[0], 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    return int(np.clip(spacing // 4, 2, MAX_SUBPIXEL_HALF_WINDOW_PX))


def canonical_order(corners_px: np.ndarray) -> np.ndarray:
    """The corners as found, or reversed (the board's 180-degree ambiguity) so that the
    first lies above the last (left of it, where they are level)."""
    first, last = corners_px[0], corners_px[-1]
    vertical = last[1] - first[1]
    if abs(vertical) > 1e-3 * max(1.0, abs(last[0] - first[0])):
        flip = vertical < 0
    else:
        flip = last[0] < first[0]
    return corners_px[::-1].copy() if flip else corners_px


def common_corners(left: FoundBoard, right: FoundBoard) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """(ids, left corners, right corners) of the corners found in both views, in id order."""
    ids = np.intersect1d(left.ids, right.ids)
    left_at = {int(i): k for k, i in enumerate(left.ids)}
    right_at = {int(i): k for k, i in enumerate(right.ids)}
    return (ids, left.corners_px[[left_at[int(i)] for i in ids]],
            right.corners_px[[right_at[int(i)] for i in ids]])
