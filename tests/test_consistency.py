"""Left-right consistency on maps worked out by hand."""
import numpy as np

from stereo_cli.consistency import (consistent_disparity, disagreement, left_right_checked,
                                    reconstruction_error, right_view_disparity, sample_at_match)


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


def test_sample_at_match_by_hand_at_both_edges_and_with_channels():
    right = np.array([[10.0, 20.0, 30.0, 40.0]])
    # targets x - d: 0 - 0.5 = -0.5 (outside), 1 + 0.5 = 1.5, 2 + 1 = 3 (the last column,
    # inside), 3 + 2 = 5 (outside, beyond the width)
    left_px = np.array([[0.5, -0.5, -1.0, -2.0]])
    sampled, outside = sample_at_match(right, left_px)
    assert outside.tolist() == [[True, False, False, True]]
    assert sampled.tolist() == [[10.0, 25.0, 40.0, 40.0]]  # outside: the nearest edge
    sampled, outside = sample_at_match(right, np.array([[0.0, -1.5, -0.5, 0.0]]))
    assert outside.tolist() == [[False, False, False, False]]
    assert sampled.tolist() == [[10.0, 35.0, 35.0, 40.0]]  # 2.5 between columns 2 and 3
    colours = np.stack([right, 100 + right], axis=2)  # (1, 4, 2)
    sampled, _ = sample_at_match(colours, np.array([[0.0, -1.5, -0.5, 0.0]]))
    assert sampled.tolist() == [[[10.0, 110.0], [35.0, 135.0], [35.0, 135.0], [40.0, 140.0]]]


def test_the_default_tolerance_is_one_pixel_and_the_result_float32():
    left = np.array([[2.0, 2.0, 2.0, 2.0]])
    right = np.array([[2.0, 2.0, 3.5, 2.0]])  # x=3 lands on right 1: 2 (agrees)
    checked = consistent_disparity(left, right)
    assert checked.dtype == np.float32
    # x=2 lands at 0 (2.0, agrees); x=3 lands at 1 (2.0); x=0, 1 land outside
    assert np.allclose(checked, [[2.0, 2.0, 2.0, 2.0]])
    left = np.array([[0.0, 0.0, 0.0, 0.0]])
    right = np.array([[0.0, 0.0, 1.5, 0.0]])  # x=2 disagrees by 1.5 > 1: refilled
    assert consistent_disparity(left, right).tolist() == [[0.0, 0.0, 0.0, 0.0]]
    assert consistent_disparity(left, right + 2.0, tolerance_px=4.0).tolist() == \
        [[0.0, 0.0, 0.0, 0.0]]


def test_a_row_nothing_agrees_on_between_agreeing_rows_keeps_the_left_map():
    # the devkit's filling leaves a row without valid pixels between valid rows as a hole
    left = np.array([[1.0, 1.0, 1.0], [1.0, 2.0, 3.0], [1.0, 1.0, 1.0]])
    right = np.array([[1.0, 1.0, 1.0], [9.0, 9.0, 9.0], [1.0, 1.0, 1.0]])
    checked = consistent_disparity(left, right)
    assert checked.tolist() == [[1.0, 1.0, 1.0], [1.0, 2.0, 3.0], [1.0, 1.0, 1.0]]


def test_left_right_checked_passes_both_views_and_the_tolerance():
    seen = []
    left_map = np.array([[1.0, 1.0, 1.0, 1.0, 2.5, 1.0]] * 2)  # x=4 lands at 1.5 in the right

    def match(a, b):
        seen.append((a[0, 0, 0], b[0, 0, 0]))
        return left_map if a[0, 0, 0] == 0 else np.ones(a.shape[:2])  # right view: 1 px

    left, right = np.zeros((2, 6, 3)), np.ones((2, 6, 3))
    right[:, -1] = 7.0  # the mirrored right image starts with 7
    strict = left_right_checked(match, left, right)
    loose = left_right_checked(match, left, right, tolerance_px=2.0)
    assert seen[:2] == [(0.0, 1.0), (7.0, 0.0)]  # (left, right), then (mirrored right, left)
    # x=4 disagrees by 1.5: refilled from its neighbours at 1 px, or kept with tolerance 2
    assert strict.tolist() == [[1.0] * 6] * 2
    assert loose.tolist() == left_map.tolist()
