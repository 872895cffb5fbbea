"""Left-right consistency on maps worked out by hand."""
import numpy as np

from stereo_cli.consistency import (consistent_disparity, disagreement, left_right_checked,
                                    reconstruction_error, right_view_disparity)


def test_right_view_disparity_swaps_and_mirrors_the_views():
    left = np.arange(12, dtype=np.float32).reshape(2, 6, 1)
    right = 100 + left
    calls = []

    def match(a, b):
        calls.append((a.copy(), b.copy()))
        return a[..., 0] * 10 + b[..., 0]

    result = right_view_disparity(match, left, right)
    mirrored_right, mirrored_left = calls[0]
    assert np.array_equal(mirrored_right, right[:, ::-1])
    assert np.array_equal(mirrored_left, left[:, ::-1])
    assert np.array_equal(result, right[..., 0] * 10 + left[..., 0])


def test_disagreement_samples_the_right_map_where_each_left_pixel_lands():
    left = np.array([[0.5, 0.5, 1.5, 3.0]])
    right = np.array([[0.0, 1.0, 2.0, 3.0]])
    # x=0: lands at -0.5, outside; x=1: at 0.5 -> right 0.5; x=2: at 0.5 -> 0.5; x=3: at 0 -> 0
    assert np.allclose(disagreement(left, right), [[np.inf, 0.0, 1.0, 3.0]])


def test_consistent_disparity_refills_disagreeing_pixels_from_the_background():
    # a foreground (3 px) fattened by two pixels of 5 px that the right view does not confirm
    left = np.array([[1, 1, 1, 5, 5, 3, 3, 3]], np.float32)
    right = np.array([[1, 1, 3, 3, 3, 3, 3, 3]], np.float32)
    assert np.array_equal(consistent_disparity(left, right), [[1, 1, 1, 1, 1, 3, 3, 3]])


def test_the_tolerance_decides_what_is_kept():
    left = np.array([[0.5, 0.5, 1.5, 3.0]])
    right = np.array([[0.0, 1.0, 2.0, 3.0]])  # disagreements: inf, 0, 1, 3
    assert np.allclose(consistent_disparity(left, right, 1.0), [[0.5, 0.5, 1.5, 1.5]])
    assert np.allclose(consistent_disparity(left, right, 3.0), [[0.5, 0.5, 1.5, 3.0]])


def test_left_right_checked_keeps_a_map_both_views_agree_on():
    rng = np.random.default_rng(0)
    left, right = rng.random((4, 9, 3)), rng.random((4, 9, 3))
    constant = lambda a, b: np.full(a.shape[:2], 2.0)  # noqa: E731
    checked = left_right_checked(constant, left, right)
    assert checked.shape == (4, 9) and np.allclose(checked, 2.0)


def test_reconstruction_error_compares_each_left_pixel_with_its_match_in_the_right_view():
    left_grey = np.array([[10.0, 20.0, 30.0, 40.0]])
    right_grey = np.array([[20.0, 30.0, 40.0, 50.0]])
    disparity = np.array([[0.0, 1.0, 1.5, 3.5]])
    # x=0 -> right 0 (20): 10; x=1 -> right 0 (20): 0; x=2 -> right 0.5 (25): 5;
    # x=3 -> -0.5: outside
    assert np.allclose(reconstruction_error(left_grey, right_grey, disparity),
                       [[10.0, 0.0, 5.0, np.inf]])
