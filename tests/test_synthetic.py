import cv2
import numpy as np

from export.data.synthetic import SceneConfig, render_scene, visible_in_right


def warp_right_by(right, disparity):
    height, width = disparity.shape
    map_x = (np.arange(width)[None, :] - disparity).astype(np.float32)
    map_y = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, 1)
    return cv2.remap(right, map_x, map_y, cv2.INTER_LINEAR)


def test_warping_right_by_ground_truth_reproduces_left():
    config = SceneConfig(height=128, width=256, photometric=False)
    errors = []
    for seed in range(8):
        scene = render_scene(seed, config)
        warped = warp_right_by(scene.right, scene.disparity_px)
        errors.append(np.abs(warped - scene.left).mean(axis=2)[scene.non_occluded].mean())
        assert scene.non_occluded.mean() > 0.5
    assert np.mean(errors) < 1.0  # grey levels, on non-occluded pixels
    assert max(errors) < 2.0


def test_same_seed_same_scene_and_other_seed_other_scene():
    config = SceneConfig(height=64, width=128)
    a, b, c = render_scene(3, config), render_scene(3, config), render_scene(4, config)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.disparity_px, b.disparity_px)
    assert not np.array_equal(a.left, c.left)


def test_scenes_cover_small_and_large_disparities():
    config = SceneConfig(height=64, width=256, max_disparity_px=192)
    maxima = [render_scene(s, config).disparity_px.max() for s in range(30)]
    assert min(maxima) < 30 and max(maxima) > 90
    assert all(np.isfinite(render_scene(s, config).disparity_px).all() for s in range(3))


def test_visibility_of_a_hand_built_occlusion():
    # Left row: background at d=2 everywhere but a near object (d=6) at x = 10..13.
    left = np.full((1, 20), 2.0, np.float32)
    left[0, 10:14] = 6.0
    # The right view shows the object at x - 6 = 4..7, hiding background x_r 4..7.
    right = np.full((1, 20), 2.0, np.float32)
    right[0, 4:8] = 6.0
    visible = visible_in_right(left, right)
    assert visible[0, 10:14].all()  # the object is seen
    assert not visible[0, 6:9].any()  # background whose x - 2 lands on the object
    assert not visible[0, :2].any()  # x - d < 0: outside the right image
    assert visible[0, 15:].all()
