import cv2
import numpy as np

from export.data.photo_scenes import render_photo_scene
from export.data.sources import MixedStereo, parse_source
from export.data.synthetic import SceneConfig


def test_photo_pairs_have_exact_geometry(tmp_path):
    config = SceneConfig(height=96, width=192, photometric=False, grayscale_chance=0.0)
    errors = []
    for seed in range(6):
        scene = render_photo_scene(seed, config)
        height, width = scene.disparity_px.shape
        map_x = (np.arange(width)[None, :] - scene.disparity_px).astype(np.float32)
        map_y = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, 1)
        warped = cv2.remap(scene.right, map_x, map_y, cv2.INTER_LINEAR)
        errors.append(np.abs(warped - scene.left).mean(axis=2)[scene.non_occluded].mean())
        assert np.isfinite(scene.disparity_px).all() and scene.disparity_px.min() >= 0
    assert np.mean(errors) < 1.5  # grey levels; photos are sharper than our textures


def test_photo_folders_are_used_and_seeds_repeat(tmp_path):
    cv2.imwrite(str(tmp_path / "flat.png"), np.full((120, 200, 3), 77, np.uint8))
    config = SceneConfig(height=64, width=128, photometric=False, grayscale_chance=0.0)
    a = render_photo_scene(1, config, (str(tmp_path),))
    b = render_photo_scene(1, config, (str(tmp_path),))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.disparity_px, b.disparity_px)
    seen = [render_photo_scene(s, config, (str(tmp_path),)).left for s in range(40)]
    assert any(np.allclose(left, 77, atol=1.0) for left in seen)  # our flat photo was drawn
    mix = MixedStereo([parse_source(f"photos:{tmp_path}")], (64, 128))
    assert mix[0]["left"].shape == (3, 64, 128)
