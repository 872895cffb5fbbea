"""stereo_cli.methods.fusion: SGBM where kept; in its holes the network, never nearer than
the background."""
import numpy as np

from stereo_cli.methods.classical import ClassicalMatches
from stereo_cli.methods.fusion import fused_disparity

NAN = np.nan


def matches(row):
    disparity = np.array([row], np.float32)
    return ClassicalMatches(disparity, np.isfinite(disparity), 16)


def test_the_rule_by_hand():
    classical = matches([10, NAN, NAN, 4, NAN])
    network = np.array([[30, 30, 2, 30, 7]], np.float32)
    # kept: SGBM; the hole between 10 and 4 has background 4: min(30, 4), min(2, 4);
    # after the last kept pixel the background is 4: min(7, 4)
    np.testing.assert_array_equal(fused_disparity(classical, network), [[10, 4, 2, 4, 4]])


def test_nothing_kept_leaves_the_network():
    network = np.array([[1.5, 2.5]], np.float32)
    fused = fused_disparity(matches([NAN, NAN]), network)
    np.testing.assert_array_equal(fused, network)
    assert fused.dtype == np.float32


def test_a_hole_that_no_kept_pixel_bounds_keeps_the_network():
    disparity = np.array([[3, 3], [NAN, NAN], [NAN, NAN]], np.float32)
    network = np.array([[9, 9], [1, 8], [2, 2]], np.float32)
    classical = ClassicalMatches(disparity, np.isfinite(disparity), 16)
    # the rows below the last kept row take its values, 3, as the background
    np.testing.assert_array_equal(fused_disparity(classical, network),
                                  [[3, 3], [1, 3], [2, 2]])
