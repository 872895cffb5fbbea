"""The geometry of rectifying a pair from its own matches (`--rectify auto`): two homographies
that put each match's two points on one row, while both views keep their shape and the left
view stays as close to its own pixel grid as it can.

The model is the quasi-Euclidean one of Fusiello and Irsara ("Quasi-Euclidean uncalibrated
epipolar rectification", ICPR 2008): two cameras of focal length f (principal point at the
image centre) that differ by a rotation, so each view is turned by H = K R K^-1, a rotation
seen through the camera, which keeps shapes.  Ours adds what photos of one rig differ by
besides: the right view's scale (its focal length over the left's) and a vertical shift in
pixels.  The rotations that rows cannot tell apart well (the left's yaw and roll, the
right's pitch and yaw) are held near zero by a prior, so the left view moves only where the
rows need it and the convergence of the two cameras is left to the offset below.

The parameters, in their order in every vector here (radians, the log of the focal ratio,
pixels):
  left yaw, left roll, right pitch, right yaw, right roll, right log scale, right shift.
The left view's pitch is not one: turning both views about the baseline moves no row apart.
"""
from __future__ import annotations

import numpy as np

PARAMETERS = ("left_yaw_rad", "left_roll_rad", "right_pitch_rad", "right_yaw_rad",
              "right_roll_rad", "right_log_scale", "right_shift_px")
HELD_NEAR_ZERO = (0, 1, 2, 3)  # the parameters the prior pulls towards 0
PRIOR_WEIGHT = 0.05  # px of row residual per match that 1/f rad of a held parameter costs
FOCAL_PER_LONG_SIDE = 1.2  # the focal length assumed: 1.2 x the long side (about 45 deg)
HUBER_PX = 0.5  # residuals beyond 0.5 px + 1.5 robust sigmas weigh less (Huber)
ITERATIONS = 30
STEP_PX = 1e-6  # the numeric Jacobian's step on each parameter
MATCH_NOISE_PX = 1.0  # disparities down to -1 px are a match's noise, not convergence


def assumed_focal_px(size: tuple[int, int]) -> float:
    """The focal length (px) the model assumes for views of size (width, height)."""
    return FOCAL_PER_LONG_SIDE * max(size)


def rotation(pitch_rad: float, yaw_rad: float, roll_rad: float) -> np.ndarray:
    """R = Rx(pitch) Ry(yaw) Rz(roll), 3x3: x right, y down, z forward."""
    cp, sp, cy, sy, cr, sr = (np.cos(pitch_rad), np.sin(pitch_rad), np.cos(yaw_rad),
                              np.sin(yaw_rad), np.cos(roll_rad), np.sin(roll_rad))
    about_x = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    about_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    about_z = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return about_x @ about_y @ about_z


def intrinsics(focal_px: float, size: tuple[int, int]) -> np.ndarray:
    """K (3x3) with focal `focal_px` and the principal point at the centre of (width, height)."""
    width, height = size
    return np.array([[focal_px, 0, (width - 1) / 2], [0, focal_px, (height - 1) / 2],
                     [0, 0, 1.0]])


def homographies(parameters: np.ndarray, size: tuple[int, int], focal_px: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(H_left, H_right), 3x3, raw px -> rectified px, of the model's `parameters`."""
    left_yaw, left_roll, right_pitch, right_yaw, right_roll, log_scale, shift_px = parameters
    k = intrinsics(focal_px, size)
    k_right = intrinsics(focal_px * np.exp(log_scale), size)
    left = k @ rotation(0.0, left_yaw, left_roll) @ np.linalg.inv(k)
    shift = np.array([[1, 0, 0], [0, 1, shift_px], [0, 0, 1.0]])
    right = shift @ k @ rotation(right_pitch, right_yaw, right_roll) @ np.linalg.inv(k_right)
    return left, right


def transformed(homography: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2) points (px) mapped by a 3x3 homography."""
    points = np.asarray(points, np.float64)
    mapped = np.c_[points, np.ones(len(points))] @ np.asarray(homography).T
    return mapped[:, :2] / mapped[:, 2:]


def row_residuals(parameters: np.ndarray, left_points: np.ndarray, right_points: np.ndarray,
                  size: tuple[int, int], focal_px: float) -> np.ndarray:
    """(N,) the rectified left point's row minus its match's, px."""
    left, right = homographies(parameters, size, focal_px)
    return transformed(left, left_points)[:, 1] - transformed(right, right_points)[:, 1]


def huber_weights(residuals: np.ndarray) -> np.ndarray:
    """1 for residuals within 0.5 px + 1.5 robust sigmas (1.4826 x their median absolute
    value), falling as 1/|r| beyond: Huber's weights."""
    sigma = 1.4826 * np.median(np.abs(residuals))
    limit = HUBER_PX + 1.5 * sigma
    magnitude = np.abs(residuals)
    return np.where(magnitude <= limit, 1.0, limit / np.maximum(magnitude, 1e-12))


def fit_model(left_points: np.ndarray, right_points: np.ndarray, size: tuple[int, int]
              ) -> np.ndarray:
    """The parameters that best put the matches on common rows: iteratively reweighted
    Gauss-Newton on the row residuals (Huber weights), with the prior on HELD_NEAR_ZERO."""
    focal = assumed_focal_px(size)
    parameters = np.zeros(len(PARAMETERS))
    prior = len(left_points) * (PRIOR_WEIGHT * focal) ** 2
    for _ in range(ITERATIONS):
        residuals = row_residuals(parameters, left_points, right_points, size, focal)
        jacobian = np.empty((len(residuals), len(parameters)))
        for index in range(len(parameters)):
            moved = parameters.copy()
            moved[index] += STEP_PX
            jacobian[:, index] = (row_residuals(moved, left_points, right_points, size, focal)
                                  - residuals) / STEP_PX
        weights = huber_weights(residuals)
        normal = jacobian.T @ (jacobian * weights[:, None])
        gradient = jacobian.T @ (weights * residuals)
        for index in HELD_NEAR_ZERO:
            normal[index, index] += prior
            gradient[index] += prior * parameters[index]
        step = np.linalg.solve(normal + np.eye(len(parameters)) * 1e-9, -gradient)
        parameters = parameters + step
        if np.abs(step).max() < 1e-10:
            break
    return parameters


def row_model(left_points: np.ndarray, right_points: np.ndarray, tolerance_px: float = 2.0,
              trials: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(a, b, c), mask: the vertical disparity y_left - y_right = a x + b y + c fitted to the
    most matches within `tolerance_px` (RANSAC over triples, then least squares on them), and
    which matches those are."""
    left_points = np.asarray(left_points, np.float64)
    design = np.c_[left_points, np.ones(len(left_points))]
    vertical = left_points[:, 1] - np.asarray(right_points, np.float64)[:, 1]
    rng = np.random.default_rng(seed)
    best = np.zeros(len(left_points), bool)
    for _ in range(trials):
        chosen = rng.choice(len(left_points), 3, replace=False)
        try:
            coefficients = np.linalg.solve(design[chosen], vertical[chosen])
        except np.linalg.LinAlgError:
            continue
        fits = np.abs(design @ coefficients - vertical) < tolerance_px
        if fits.sum() > best.sum():
            best = fits
    coefficients = np.linalg.lstsq(design[best], vertical[best], rcond=None)[0]
    return coefficients, best


def largest_row_error_px(coefficients: np.ndarray, size: tuple[int, int]) -> float:
    """The largest |a x + b y + c| over the image's corners: how far apart the row model puts
    a match's rows anywhere in a view of size (width, height)."""
    width, height = size
    corners = np.array([[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1],
                        [width - 1, height - 1, 1]], np.float64)
    return float(np.abs(corners @ np.asarray(coefficients)).max())


def offset_for_converged(disparities_px: np.ndarray, percentile: float = 2.0) -> float:
    """The whole pixels to shift the right view left by so that the matches' disparities
    (all but the `percentile` % lowest, which mismatches reach) are at least 1 px; 0 when
    they are no lower than -MATCH_NOISE_PX (a background at infinity, matched a little
    off)."""
    lowest = float(np.percentile(disparities_px, percentile))
    return 0.0 if lowest >= -MATCH_NOISE_PX else float(np.ceil(-lowest) + 1)


def shifted_left(homography: np.ndarray, offset_px: float) -> np.ndarray:
    """`homography` followed by a shift of `offset_px` to the left (x - offset)."""
    return np.array([[1, 0, -offset_px], [0, 1, 0], [0, 0, 1.0]]) @ homography


def disparity_stats(left_homography: np.ndarray, right_homography: np.ndarray,
                    left_points: np.ndarray, right_points: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(horizontal disparities, |vertical disparities|), px, of the matches once rectified."""
    left = transformed(left_homography, left_points)
    right = transformed(right_homography, right_points)
    return left[:, 0] - right[:, 0], np.abs(left[:, 1] - right[:, 1])
