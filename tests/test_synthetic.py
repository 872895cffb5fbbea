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


def test_visibility_checks_both_right_pixels_around_a_fractional_match():
    left = np.full((1, 12), 2.5, np.float32)  # x - 2.5 falls between two right pixels
    right = np.full((1, 12), 2.5, np.float32)
    right[0, 6] = 7.0  # what the right view shows at x_r = 6 is nearer
    visible = visible_in_right(left, right)
    # x = 8 matches x_r = 5.5 (pixels 5 and 6), x = 9 matches 6.5 (pixels 6 and 7)
    assert not visible[0, 8] and not visible[0, 9]
    assert visible[0, 7] and visible[0, 10]  # 4.5 (4, 5) and 7.5 (7, 8)


def reference_views(layers, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """render_views' two disparity maps by its definition, pixel by pixel: each view pixel
    shows the nearest layer whose silhouette covers the surface point seen there (-1 where
    none does); in the right view that point's left x solves x_l - d(x_l, y) = x_r, found by
    bisection."""
    maps = []
    for side in ("left", "right"):
        best = np.full((height, width), -1.0)
        for y in range(height):
            for x in range(width):
                for layer in layers:
                    surface = layer.surface
                    x_left = float(x)
                    if side == "right":  # x_l - d(x_l) rises with x_l: bisect
                        low, high = float(x), float(x) + 200.0
                        for _ in range(60):
                            middle = (low + high) / 2
                            d = float(surface.disparity(np.float32(middle), np.float32(y)))
                            low, high = (middle, high) if middle - d < x else (low, middle)
                        x_left = (low + high) / 2
                    canvas_w = layer.mask.shape[1]
                    if not -0.5 <= x_left <= canvas_w - 0.5:
                        continue
                    column = min(max(int(np.rint(x_left)), 0), canvas_w - 1)
                    value = layer.mask[y, column]
                    if not (value == layer.label if layer.label is not None else value > 0):
                        continue
                    d = float(surface.disparity(np.float32(x_left), np.float32(y)))
                    best[y, x] = max(best[y, x], d)
        maps.append(best)
    return maps[0], maps[1]


def test_render_views_against_its_definition_pixel_by_pixel():
    from export.data.synthetic import Layer, Surface, render_views

    height, width = 10, 40
    rng = np.random.default_rng(6)

    def texture():
        return rng.random((height, width, 3)).astype(np.float32)
    background_mask = np.ones((height, width), np.uint8)
    background_mask[:, :3] = 0  # a strip no layer covers
    box = np.zeros((height, width), np.uint8)
    box[2:8, 12:22] = 1
    labels = np.zeros((height, width), np.uint8)
    labels[1:5, 26:34], labels[5:9, 24:30] = 1, 2  # two layers sharing one label map
    layers = [Layer(Surface(3.0, 0.02, 0.01, 0.0, 20, 5), background_mask, texture()),
              Layer(Surface(9.0, -0.05, 0.02, 0.001, 17, 5), box, texture()),
              Layer(Surface(6.5, 0.1, 0.0, 0.0, 30, 3), labels, texture(), label=1),
              Layer(Surface(12.0, 0.0, -0.1, 0.0, 27, 7), labels, texture(), label=2)]
    left, left_disparity, right, right_disparity = render_views(layers, height, width)
    expected_left, expected_right = reference_views(layers, height, width)
    assert np.allclose(left_disparity, expected_left, atol=1e-3)
    assert np.allclose(right_disparity, expected_right, atol=1e-3)
    # every layer shows somewhere, the right view's border (x_r + d beyond the canvas) and
    # the uncovered strip show nothing, and a pixel with a surface has its colour
    assert (expected_right[:, -2:] == -1).all() and (expected_left[:, :3] == -1).all()
    for value in (3.0, 9.0, 12.0):
        assert np.any(np.abs(left_disparity - value) < 1.5)
    assert (left[left_disparity >= 0].sum(axis=1) > 0).all()
