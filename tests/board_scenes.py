"""Synthetic calibration views: a board's texture seen by two virtual cameras with a known
calibration (K, distortion, R, T), blurred and noisy, for the tests of
`stereo-disp calibrate`."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

SIZE = (640, 480)  # width, height
SQUARE_M = 0.03
TEXEL_PX = 24  # texture pixels per square


@dataclass(frozen=True)
class TrueRig:
    left_intrinsics: np.ndarray
    left_distortion: np.ndarray
    right_intrinsics: np.ndarray
    right_distortion: np.ndarray
    rotation: np.ndarray  # x_right = R x_left + T
    translation: np.ndarray


def true_rig() -> TrueRig:
    k1 = np.array([[610.0, 0, 322.0], [0, 612.0, 238.0], [0, 0, 1]])
    k2 = np.array([[605.0, 0, 316.0], [0, 607.0, 243.0], [0, 0, 1]])
    d1 = np.array([-0.12, 0.05, 0.001, -0.0005, 0.0])
    d2 = np.array([-0.10, 0.04, -0.0008, 0.0006, 0.0])
    rotation = cv2.Rodrigues(np.array([0.004, -0.012, 0.003]))[0]
    return TrueRig(k1, d1, k2, d2, rotation, np.array([-0.075, 0.0008, 0.0012]))


def chessboard_texture(inner: tuple[int, int]) -> tuple[np.ndarray, float]:
    """(grey uint8 texture of (cols + 1) x (rows + 1) squares with a white margin of one
    square, the board coordinate (m) of texture pixel (0, 0)'s centre)."""
    cols, rows = inner
    squares = np.indices((rows + 1, cols + 1)).sum(axis=0) % 2
    board = np.where(squares == 0, 0, 255).astype(np.uint8)
    board = cv2.resize(board, ((cols + 1) * TEXEL_PX, (rows + 1) * TEXEL_PX),
                       interpolation=cv2.INTER_NEAREST)
    texture = cv2.copyMakeBorder(board, TEXEL_PX, TEXEL_PX, TEXEL_PX, TEXEL_PX,
                                 cv2.BORDER_CONSTANT, value=255)
    # inner corner (0, 0) lies 2 squares in from the texture's corner (margin + 1 square)
    return texture, -2 * SQUARE_M


def charuco_texture(squares: tuple[int, int], dictionary: int, marker_m: float
                    ) -> tuple[np.ndarray, float]:
    """As chessboard_texture for a ChArUco board of `squares` (inner corner 0 one square in
    from the board's corner)."""
    board = cv2.aruco.CharucoBoard(squares, SQUARE_M, marker_m,
                                   cv2.aruco.getPredefinedDictionary(dictionary))
    image = board.generateImage((squares[0] * TEXEL_PX, squares[1] * TEXEL_PX))
    texture = cv2.copyMakeBorder(image, TEXEL_PX, TEXEL_PX, TEXEL_PX, TEXEL_PX,
                                 cv2.BORDER_CONSTANT, value=255)
    return texture, -2 * SQUARE_M


def board_poses(count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(R, t) of the board in the left camera's frame (x_cam = R x_board + t), varied
    tilts at 0.45-0.7 m, the board's centre near the optical axis."""
    rng = np.random.default_rng(seed)
    poses = []
    for index in range(count):
        tilt = rng.uniform(-0.45, 0.45, 3) * np.array([1, 1, 0.4])
        rotation = cv2.Rodrigues(tilt)[0]
        distance = rng.uniform(0.45, 0.7)
        centre_board = np.array([0.12, 0.08, 0.0])
        shift = np.array([rng.uniform(-0.06, 0.04), rng.uniform(-0.04, 0.04), distance])
        poses.append((rotation, shift - rotation @ centre_board))
    return poses


def render(texture: np.ndarray, origin_m: float, intrinsics: np.ndarray,
           distortion: np.ndarray, rotation: np.ndarray, translation: np.ndarray,
           rng: np.random.Generator, blur_sigma: float = 0.6, noise: float = 2.0
           ) -> np.ndarray:
    """The board seen by a camera (H, W) uint8: each pixel's undistorted ray meets the
    board's plane (x_cam = R x_board + t) at a point whose texture it takes; white
    outside the texture."""
    width, height = SIZE
    pixels = np.stack(np.meshgrid(np.arange(width), np.arange(height)), -1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels.astype(np.float64), intrinsics, distortion).reshape(-1, 2)
    plane = np.column_stack([rotation[:, 0], rotation[:, 1], translation])  # [u v 1] -> ray
    board = np.linalg.solve(plane, np.column_stack([rays, np.ones(len(rays))]).T).T
    u, v = board[:, 0] / board[:, 2], board[:, 1] / board[:, 2]
    map_x = ((u - origin_m) / SQUARE_M * TEXEL_PX - 0.5).reshape(height, width)
    map_y = ((v - origin_m) / SQUARE_M * TEXEL_PX - 0.5).reshape(height, width)
    image = cv2.remap(texture.astype(np.float32), map_x.astype(np.float32),
                      map_y.astype(np.float32), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=255)
    image = cv2.GaussianBlur(image, (0, 0), blur_sigma)
    image = image * 0.8 + 25 + rng.normal(0, noise, image.shape)  # contrast, noise
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def stereo_views(count: int = 12, inner: tuple[int, int] = (9, 6), seed: int = 0,
                 texture: tuple[np.ndarray, float] | None = None
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """`count` (left, right) grey uint8 pairs of the board seen by true_rig()."""
    rig = true_rig()
    texture, origin = texture or chessboard_texture(inner)
    rng = np.random.default_rng(seed + 100)
    pairs = []
    for rotation, translation in board_poses(count, seed):
        right_rotation = rig.rotation @ rotation
        right_translation = rig.rotation @ translation + rig.translation
        pairs.append((render(texture, origin, rig.left_intrinsics, rig.left_distortion,
                             rotation, translation, rng),
                      render(texture, origin, rig.right_intrinsics, rig.right_distortion,
                             right_rotation, right_translation, rng)))
    return pairs
