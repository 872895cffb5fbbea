"""The geometry of --rectify auto (stereo_cli/cameras/uncalibrated.py), against values
worked out by hand."""
from __future__ import annotations

import numpy as np
import pytest

from stereo_cli.cameras.uncalibrated import (PARAMETERS, assumed_focal_px, disparity_stats,
                                             fit_model, homographies, huber_weights,
                                             intrinsics, largest_row_error_px,
                                             offset_for_converged, rotation, row_model,
                                             row_residuals, shifted_left, transformed)

SIZE = (640, 480)


def test_rotation_turns_the_axes_as_named():
    # roll of +90 deg about z (forward) takes x (right) to y (down)
    assert rotation(0, 0, np.pi / 2) @ np.array([1, 0, 0]) == pytest.approx([0, 1, 0])
    # yaw of +90 deg about y takes z (forward) to x (right)
    assert rotation(0, np.pi / 2, 0) @ np.array([0, 0, 1]) == pytest.approx([1, 0, 0])
    # pitch of +90 deg about x takes y (down) to z (forward)
    assert rotation(np.pi / 2, 0, 0) @ np.array([0, 1, 0]) == pytest.approx([0, 0, 1])
    # pitch is applied last: Rx(p) Ry(y) Rz(r)
    composed = rotation(0.1, 0.2, 0.3)
    assert composed == pytest.approx(rotation(0.1, 0, 0) @ rotation(0, 0.2, 0)
                                     @ rotation(0, 0, 0.3))


def test_intrinsics_put_the_principal_point_at_the_centre():
    assert intrinsics(500.0, SIZE) == pytest.approx(
        np.array([[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]]))
    assert assumed_focal_px(SIZE) == pytest.approx(768.0)
    assert assumed_focal_px((300, 900)) == pytest.approx(1080.0)


def test_zero_parameters_are_the_identity_and_each_one_moves_what_it_names():
    left, right = homographies(np.zeros(7), SIZE, 768.0)
    assert left == pytest.approx(np.eye(3)) and right == pytest.approx(np.eye(3))
    centre = np.array([[319.5, 239.5]])
    shift = np.zeros(7)
    shift[PARAMETERS.index("right_shift_px")] = 3.0
    assert transformed(homographies(shift, SIZE, 768.0)[1], centre) == \
        pytest.approx(np.array([[319.5, 242.5]]))
    scale = np.zeros(7)
    scale[PARAMETERS.index("right_log_scale")] = np.log(1.02)
    # a right view 2 % larger is shrunk back: 102 px from the centre -> 100
    assert transformed(homographies(scale, SIZE, 768.0)[1], [[319.5 + 102, 239.5]]) == \
        pytest.approx(np.array([[319.5 + 100, 239.5]]))
    roll = np.zeros(7)
    roll[PARAMETERS.index("right_roll_rad")] = np.pi / 2
    # 10 px right of the centre, turned +90 deg about the axis: 10 px below it
    assert transformed(homographies(roll, SIZE, 768.0)[1], [[329.5, 239.5]]) == \
        pytest.approx(np.array([[319.5, 249.5]]))


def test_transformed_divides_by_the_third_coordinate():
    homography = np.array([[2, 0, 1], [0, 1, 0], [0, 0, 2.0]])
    assert transformed(homography, [[3, 4]]) == pytest.approx(np.array([[3.5, 2.0]]))


def test_row_residuals_are_left_row_minus_right_row():
    shift = np.zeros(7)
    shift[6] = 2.0
    residuals = row_residuals(shift, np.array([[10, 20.0]]), np.array([[5, 20.0]]), SIZE, 768)
    assert residuals == pytest.approx([-2.0])


def test_huber_weights_fall_as_one_over_the_residual_beyond_the_limit():
    residuals = np.array([0.0, 0.0, 0.0, 0.2, 5.0])
    # median |r| = 0: the limit is HUBER_PX = 0.5
    assert huber_weights(residuals) == pytest.approx([1, 1, 1, 1, 0.1])
    spread = np.array([1.0, -1.0, 1.0, 10.0])
    limit = 0.5 + 1.5 * 1.4826 * 1.0
    assert huber_weights(spread) == pytest.approx([1, 1, 1, limit / 10])


def test_row_model_finds_the_linear_vertical_disparity_and_its_outliers():
    rng = np.random.default_rng(1)
    left = rng.uniform([0, 0], SIZE, size=(200, 2))
    right = left.copy()
    right[:, 1] = left[:, 1] - (0.01 * left[:, 0] - 0.02 * left[:, 1] + 1.5)
    right[:10, 1] += 30  # mismatches
    coefficients, kept = row_model(left, right)
    assert coefficients == pytest.approx([0.01, -0.02, 1.5], abs=1e-9)
    assert not kept[:10].any() and kept[10:].all()


def test_the_largest_row_error_is_at_a_corner():
    # 0.001 x + 0.002 y - 0.1: the corner (639, 479) gives 0.639 + 0.958 - 0.1
    assert largest_row_error_px(np.array([0.001, 0.002, -0.1]), SIZE) == pytest.approx(1.497)
    assert largest_row_error_px(np.array([0.0, 0.0, -0.25]), SIZE) == pytest.approx(0.25)


def test_the_converged_offset_makes_the_disparities_at_least_one_pixel():
    assert offset_for_converged(np.linspace(0, 30, 100)) == 0.0
    assert offset_for_converged(np.linspace(-1, 30, 100)) == 0.0  # noise at infinity
    # lowest -1.5 (a tenth of the matches): 2 whole pixels, + 1
    assert offset_for_converged(np.r_[np.full(100, -1.5), np.linspace(0, 30, 900)]) == 3.0
    # lowest -12.3 (all but the lowest 2 %): 13 whole pixels, + 1
    disparities = np.r_[np.full(1000, -12.3), np.linspace(-12.3, 20, 1000)]
    assert offset_for_converged(disparities) == 14.0
    # one mismatch far below moves nothing
    assert offset_for_converged(np.r_[-80.0, np.linspace(2, 30, 999)]) == 0.0


def test_shifted_left_moves_x_only():
    assert transformed(shifted_left(np.eye(3), 7.0), [[10, 20]]) == pytest.approx(np.array([[3, 20]]))


def test_disparity_stats_of_rectified_matches():
    disparities, vertical = disparity_stats(np.eye(3), shifted_left(np.eye(3), 2.0),
                                            np.array([[10, 5.0]]), np.array([[4, 5.5]]))
    assert disparities == pytest.approx([8.0]) and vertical == pytest.approx([0.5])


def test_fit_model_recovers_a_turned_scaled_and_shifted_right_view():
    """Matches of a rectified scene (disparities 5..40 px), whose right view was then turned
    0.6 deg, scaled 1.5 % about its centre and shifted 2.5 px down: the fit puts every match
    on one row again, within 0.05 px."""
    rng = np.random.default_rng(0)
    left = rng.uniform([40, 20], [600, 460], size=(400, 2))
    right = left - np.c_[rng.uniform(5, 40, 400), np.zeros(400)]
    angle, scale, down = np.radians(0.6), 1.015, 2.5
    centre = np.array([319.5, 239.5])
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    perturbed = (right - centre) @ turn.T * scale + centre + [0, down]
    parameters = fit_model(left, perturbed, SIZE)
    left_h, right_h = homographies(parameters, SIZE, assumed_focal_px(SIZE))
    _, vertical = disparity_stats(left_h, right_h, left, perturbed)
    assert vertical.max() < 0.05
    # the fit turns the right view back: -0.6 deg; its focal ratio is the view's scale
    assert np.degrees(parameters[4]) == pytest.approx(-0.6, abs=0.05)
    assert np.exp(parameters[5]) == pytest.approx(1.015, abs=0.002)
