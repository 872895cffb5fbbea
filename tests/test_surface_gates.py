"""bench.surface_gates: the fifth surface A/B's data-term gate, on hand-made pairs whose
right view matches the left exactly at a known disparity."""
import cv2
import numpy as np
import pytest

from bench.surface_gates import gated_planes_taken, rebuilds_no_worse, region_means
from stereo_cli.methods.surfaces import surfaces_taken

HEIGHT, WIDTH = 40, 72
BACKGROUND_PX, BLOB_PX = 5.0, 9.0
BLOB = (slice(14, 22), slice(30, 38))  # 64 of the region's pixels: fewer than half


def pair_at(truth_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) RGB float32 0..255: a random texture as the right view and the left view
    made from it, left(x) = right(x - truth(x)), so every left pixel's match is exact."""
    right = np.random.default_rng(4).uniform(0, 255, (HEIGHT, WIDTH)).astype(np.float32)
    columns = np.arange(WIDTH, dtype=np.float32)[None, :] - truth_px
    rows = np.repeat(np.arange(HEIGHT, dtype=np.float32)[:, None], WIDTH, axis=1)
    left = cv2.remap(right, columns, rows, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    return np.repeat(left[..., None], 3, -1), np.repeat(right[..., None], 3, -1)


def one_region() -> np.ndarray:
    """Label 1 over a 20x20 square away from the image's sides (where x - d stays inside),
    0 elsewhere."""
    labels = np.zeros((HEIGHT, WIDTH), np.int32)
    labels[8:28, 24:44] = 1
    return labels


def with_blob(background_px: float, blob_px: float) -> np.ndarray:
    disparity = np.full((HEIGHT, WIDTH), background_px, np.float32)
    disparity[BLOB] = blob_px
    return disparity


@pytest.mark.parametrize("cost", ["photo", "census"])
def test_a_true_small_surface_that_the_plane_would_flatten_is_kept(cost):
    truth = with_blob(BACKGROUND_PX, BLOB_PX)
    left, right = pair_at(truth)
    kept = np.ones_like(truth, bool)
    flattened = surfaces_taken(one_region(), truth, kept)
    assert flattened[BLOB] == pytest.approx(BACKGROUND_PX, abs=1e-4)  # what `all` does
    gated = gated_planes_taken(one_region(), truth, kept, left, right, cost)
    np.testing.assert_allclose(gated, truth, atol=1e-4)


@pytest.mark.parametrize("cost", ["photo", "census"])
def test_a_wrong_blob_in_a_true_plane_takes_the_plane(cost):
    left, right = pair_at(np.full((HEIGHT, WIDTH), BACKGROUND_PX, np.float32))
    fused = with_blob(BACKGROUND_PX, BLOB_PX)  # a fattened foreground, say
    gated = gated_planes_taken(one_region(), fused, np.ones_like(fused, bool), left, right, cost)
    np.testing.assert_allclose(gated[one_region() == 1], BACKGROUND_PX, atol=1e-4)
    outside = one_region() == 0
    np.testing.assert_array_equal(gated[outside], fused[outside])


def test_region_means_and_the_no_worse_test():
    labels = np.array([[0, 1, 1], [2, 2, 2]])
    values = np.array([[7.0, 1.0, 3.0], [4.0, 5.0, 9.0]])
    np.testing.assert_allclose(region_means(labels, values, 4), [7.0, 2.0, 6.0, 0.0])
    other = np.array([[0.0, 2.0, 2.0], [6.0, 6.0, 6.0]])
    # region 1: 2 <= 2 (ties pass); region 2: 6 <= 6; region 0: 7 > 0; region 3: empty
    np.testing.assert_array_equal(rebuilds_no_worse(labels, values, other, 4),
                                  [False, True, True, True])
    np.testing.assert_array_equal(rebuilds_no_worse(labels, values + 0.5, other, 4),
                                  [False, False, False, True])
