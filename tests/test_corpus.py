"""The image corpus: builder helpers, the corpus's scenes, and the training set on disk."""
import os
import zipfile

import cv2
import numpy as np
import pytest

from export.data import corpus as corpus_module
from export.data.corpus import (CorpusError, fit_within, has_alpha_silhouette,
                                largest_per_folder, package_images, store)
from export.data.corpus_scenes import bleed_colour, ground_plane, render_corpus_scene
from export.data.render import render_set
from export.data.rendered import RenderedSource, read_scene, rendered_indices
from export.data.synthetic import SceneConfig
from tests.test_synthetic import warp_right_by


def make_corpus(folder):
    """A corpus of the builder's layout: 3 photos, 3 materials, 3 cut-outs with alpha."""
    rng = np.random.default_rng(0)
    for role in ("photos", "textures", "objects"):
        (folder / role).mkdir(parents=True)
    for i in range(3):
        noise = cv2.resize(rng.uniform(0, 255, (24, 32)), (320, 240)).astype(np.uint8)
        cv2.imwrite(str(folder / "photos" / f"p{i}.jpg"), np.dstack([noise] * 3))
        # textures as a lens passes them (pixel noise would not survive interpolation)
        material = cv2.GaussianBlur(rng.uniform(0, 255, (64, 64, 3)), (0, 0), 1).astype(np.uint8)
        cv2.imwrite(str(folder / "textures" / f"t{i}.jpg"), material)
        cutout = np.zeros((80, 60, 4), np.uint8)
        cutout[:, :, :3] = cv2.GaussianBlur(rng.uniform(0, 255, (80, 60, 3)), (0, 0), 1)
        alpha = np.zeros((80, 60), np.uint8)
        cv2.ellipse(alpha, (30, 40), (25, 35), 0, 0, 360, 255, -1)
        cutout[:, :, 3] = alpha
        cv2.imwrite(str(folder / "objects" / f"o{i}.png"), cutout)
    return folder


def test_fit_within_shrinks_the_longer_side_and_never_enlarges():
    assert fit_within(np.zeros((100, 400, 3), np.uint8), 200).shape == (50, 200, 3)
    assert fit_within(np.zeros((30, 40, 3), np.uint8), 200).shape == (30, 40, 3)


def test_a_cutout_needs_both_transparent_and_opaque_pixels():
    rgba = np.zeros((10, 10, 4), np.uint8)
    assert not has_alpha_silhouette(rgba)  # all transparent
    rgba[:5, :, 3] = 255
    assert has_alpha_silhouette(rgba)
    assert not has_alpha_silhouette(rgba[:, :, :3])  # no alpha at all
    rgba[:, :, 3] = 255
    assert not has_alpha_silhouette(rgba)  # a plain rectangle


def test_wallpaper_folders_keep_their_largest_picture(tmp_path):
    images = tmp_path / "Autumn" / "contents" / "images"
    images.mkdir(parents=True)
    (images / "1280x800.png").write_bytes(b"x" * 10)
    (images / "5120x2880.png").write_bytes(b"x" * 99)
    single = tmp_path / "sunset.jpg"
    single.write_bytes(b"x")
    kept = largest_per_folder([images / "1280x800.png", images / "5120x2880.png", single])
    assert kept == sorted([images / "5120x2880.png", single])


def test_textures_come_from_the_pk3_archive(tmp_path):
    ok, encoded = cv2.imencode(".jpg", np.full((40, 40, 3), 100, np.uint8))
    with zipfile.ZipFile(tmp_path / "pak.pk3", "w") as archive:
        archive.writestr("textures/wall/brick.jpg", encoded.tobytes())
        archive.writestr("textures/wall/glow.tga", b"not read")
    found = package_images("textures", tmp_path)
    assert [name for name, _ in found] == ["textures/wall/brick.jpg"]
    assert store("textures", "pkg", found[0][0], found[0][1], tmp_path, 32)
    written = cv2.imread(str(tmp_path / "pkg__textures_wall_brick.jpg"))
    assert written.shape == (32, 32, 3)


def test_missing_apt_gives_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no apt-get, no dpkg-deb
    with pytest.raises(CorpusError, match="apt-get not found"):
        corpus_module.build_corpus(tmp_path / "corpus")
    assert corpus_module.main([str(tmp_path / "corpus")]) == 1


def test_bled_colour_fills_transparent_pixels_from_their_opaque_neighbours():
    rgba = np.zeros((9, 9, 4), np.uint8)
    rgba[:, :4, :3] = 200  # opaque left part, grey 200
    rgba[:, :4, 3] = 255
    bled = bleed_colour(rgba)
    assert (bled[:, :4] == rgba[:, :4]).all()  # the opaque pixels are untouched
    assert np.abs(bled[:, 4:7, :3].astype(int) - 200).max() <= 1  # no black seeps in


def test_ground_plane_grows_from_the_horizon_to_the_bottom_row():
    surface, horizon = ground_plane(np.random.default_rng(1), 90.0, 10.0, 100, 200)
    columns = np.full(2, 100.0, np.float32)
    at = surface.disparity(columns, np.array([horizon, 99], np.float32))
    assert np.allclose(at, [10.0, 90.0], atol=0.01)


def test_corpus_scenes_are_exact_and_deterministic(tmp_path):
    folder = str(make_corpus(tmp_path / "corpus"))
    config = SceneConfig(height=96, width=192, photometric=False, grayscale_chance=0.0,
                         min_objects=6, max_objects=12)
    errors = []
    for seed in range(6):
        scene = render_corpus_scene(seed, config, folder)
        warped = warp_right_by(scene.right, scene.disparity_px)
        errors.append(np.abs(warped - scene.left).mean(axis=2)[scene.non_occluded].mean())
        assert np.isfinite(scene.disparity_px).all()
    assert np.mean(errors) < 1.5 and max(errors) < 2.5  # grey levels, non-occluded pixels
    again = render_corpus_scene(3, config, folder)
    assert np.array_equal(again.left, render_corpus_scene(3, config, folder).left)


def test_the_rendered_set_resumes_and_reads_back_as_a_source(tmp_path):
    folder = tmp_path / "scenes"
    data = ["synthetic"]
    assert render_set(folder, 3, (64, 128), data) == 3
    os.remove(folder / "0000001_disp.png")  # a scene cut short: its disparity is missing
    assert render_set(folder, 4, (64, 128), data) == 2  # scenes 1 and 3 only
    assert rendered_indices(folder) == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="another recipe"):
        render_set(folder, 4, (64, 96), data)
    from export.data.sources import MixedStereo, parse_source

    expected = MixedStereo([parse_source("synthetic")], (64, 128), 0, augment=None).sample(2)
    stored = read_scene(folder, 2)
    error = stored.disparity_px - expected.disparity_px  # KITTI codes: floor(d * 256)
    assert error.max() <= 1e-6 and error.min() >= -1 / 256 - 1e-6
    assert np.abs(stored.left - expected.left).mean() < 3  # JPEG quality 95
    crop = RenderedSource(str(folder), (32, 64)).sample(np.random.default_rng(0))
    assert crop.left.shape == (32, 64, 3) and crop.disparity_px.shape == (32, 64)
