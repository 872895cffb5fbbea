"""--rectify auto and 3D photos (MPO, JPS), as a user runs them: pairs with ground truth made
here, their right view turned, shifted and scaled; converged, planar, textureless and already
rectified pairs; MPO and JPS files written by Pillow and OpenCV; every bad input's line."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from export.data.synthetic import SceneConfig, render_scene
from stereo_cli import predict
from stereo_cli.cameras.auto_rectify import (ROWS_AGREE_PX, estimate_rectification,
                                             read_saved)
from stereo_cli.cameras.uncalibrated import transformed
from stereo_cli.cli import main
from stereo_cli.io.files import read_disparity, read_image_rgb, write_rgb_png

WIDTH, HEIGHT = 640, 480


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def scene():
    """A textured scene of objects at several depths, with exact ground truth."""
    return render_scene(2, SceneConfig(height=HEIGHT, width=WIDTH, max_disparity_px=96))


def perturbation(degrees: float, down_px: float, scale: float) -> np.ndarray:
    """3x3: a turn of `degrees` (clockwise as seen) and a scale about the centre, then a
    shift down."""
    matrix = cv2.getRotationMatrix2D(((WIDTH - 1) / 2, (HEIGHT - 1) / 2), -degrees, scale)
    matrix[1, 2] += down_px
    return np.vstack([matrix, [0, 0, 1]])


def perturbed(view: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return cv2.warpPerspective(view, matrix, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR)


def end_point_error(disparity, truth, offset_free=True):
    """EPE over the valid ground truth, after the constant offset (the median difference)
    is taken out where `offset_free`."""
    valid = np.isfinite(truth) & (truth > 0) & np.isfinite(disparity)
    difference = disparity[valid] - truth[valid]
    if offset_free:
        difference = difference - np.median(difference)
    return float(np.mean(np.abs(difference)))


GRID = np.stack(np.meshgrid(np.arange(0, WIDTH, 16), np.arange(0, HEIGHT, 16)),
                axis=-1).reshape(-1, 2).astype(np.float64)


@pytest.mark.parametrize("degrees, down_px, scale", [(0.3, 1.5, 1.008), (-0.9, 3.5, 0.982)])
def test_a_turned_shifted_scaled_right_view_comes_back_onto_the_rows(scene, degrees, down_px,
                                                                     scale):
    matrix = perturbation(degrees, down_px, scale)
    right = perturbed(scene.right, matrix)
    rectification = estimate_rectification([(scene.left, right)])
    # every pixel of the true right view, through the perturbation and the rectification,
    # lands on the row its left pixel lands on
    left_rows = transformed(rectification.left_homography, GRID)[:, 1]
    right_rows = transformed(rectification.right_homography @ matrix, GRID)[:, 1]
    assert np.abs(left_rows - right_rows).max() < 0.3
    # the left view stays on its own grid (within 0.3 px everywhere)
    assert np.abs(transformed(rectification.left_homography, GRID) - GRID).max() < 0.3
    report = rectification.report
    assert report.right_roll_deg == pytest.approx(degrees, abs=0.1)
    assert report.right_scale == pytest.approx(scale, abs=0.003)
    assert report.rows_after_px[0] < 0.3 < report.rows_before_px[0]
    assert not report.already_rectified
    unperturbed = predict(scene.left, scene.right)
    rectified = predict(scene.left, right, rectify="auto")
    truth = scene.disparity_px
    assert end_point_error(rectified, truth) <= 1.1 * end_point_error(unperturbed, truth)


def test_a_converged_pair_gets_the_offset_and_no_negative_disparity(scene):
    """The right view shifted 30 px right, as a 3D camera shifts its views: the matches'
    disparities go negative; the offset brings every one of them back above 0."""
    shift = np.array([[1, 0, 30], [0, 1, 0], [0, 0, 1.0]])
    matrix = shift @ perturbation(0.4, 2.0, 1.01)
    rectification = estimate_rectification([(scene.left, perturbed(scene.right, matrix))])
    truth = scene.disparity_px
    assert np.nanmin(truth[truth > 0]) - 30 < 0  # converged: some disparities negative
    assert rectification.offset_px > 0
    # the true disparity once rectified: left x minus right x of each true match
    rows, columns = np.nonzero(np.isfinite(truth) & (truth > 0))
    left = np.c_[columns, rows].astype(np.float64)
    right = left - np.c_[truth[rows, columns], np.zeros(len(rows))]
    rectified = transformed(rectification.left_homography, left)[:, 0] - \
        transformed(rectification.right_homography @ matrix, right)[:, 0]
    assert rectified.min() >= 0
    assert "converged: right view shifted" in rectification.report.summary()


def test_depth_takes_the_offset_back_out(scene, tmp_path):
    shift = np.array([[1, 0, 30], [0, 1, 0], [0, 0, 1.0]])
    write_rgb_png(tmp_path / "l.png", scene.left.astype(np.uint8))
    write_rgb_png(tmp_path / "r.png", perturbed(scene.right, shift).astype(np.uint8))
    result = run([tmp_path / "l.png", tmp_path / "r.png", "-o", tmp_path / "d.pfm",
                  "--rectify", "auto", "--focal", 500, "--baseline", 0.1,
                  "--depth", tmp_path / "z.npy", "--method", "sgbm"])
    assert result.exit_code == 0, result.output
    offset = float(result.output.split("shifted ")[1].split(" px")[0])
    assert offset > 0
    disparity, depth = read_disparity(tmp_path / "d.pfm"), np.load(tmp_path / "z.npy")
    valid = np.isfinite(depth)
    assert valid.any()
    assert depth[valid] == pytest.approx(500 * 0.1 / (disparity[valid] - offset), rel=1e-5)


def test_an_already_rectified_pair_is_left_as_it_is(scene):
    rectification = estimate_rectification([(scene.left, scene.right)])
    assert rectification.report.already_rectified
    assert np.array_equal(rectification.left_homography, np.eye(3))
    assert np.array_equal(rectification.right_homography, np.eye(3))
    assert rectification.report.rows_after_px[1] < ROWS_AGREE_PX + 0.5
    left, right = rectification.rectify(scene.left, scene.right)
    assert left is scene.left and right is scene.right
    assert "already rectified" in rectification.report.summary()


def textured(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = cv2.resize(rng.uniform(0, 255, (HEIGHT // 4, WIDTH // 4)), (WIDTH, HEIGHT),
                       interpolation=cv2.INTER_CUBIC)
    return np.repeat(np.clip(noise, 0, 255)[:, :, None], 3, axis=2).astype(np.float32)


@pytest.mark.parametrize("which, line", [
    ("planar", "one plane explains"),
    ("textureless", "matches agree on the geometry"),
])
def test_a_planar_or_textureless_pair_is_refused_in_one_line(tmp_path, which, line):
    if which == "planar":  # a poster seen by a turned camera: one homography
        left = textured()
        right = cv2.warpPerspective(left, np.array([[1, 0.01, -12], [-0.005, 1.01, 2],
                                                    [1e-5, 0, 1]]), (WIDTH, HEIGHT))
    else:
        left = np.full((HEIGHT, WIDTH, 3), 128, np.float32)
        right = left.copy()
    write_rgb_png(tmp_path / "l.png", left.astype(np.uint8))
    write_rgb_png(tmp_path / "r.png", right.astype(np.uint8))
    result = run([tmp_path / "l.png", tmp_path / "r.png", "-o", tmp_path / "d.png",
                  "--rectify", "auto"])
    assert result.exit_code == 1
    assert line in result.output and len(result.output.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.png", "r.png"]


def write_mpo(path, *frames):
    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    images[0].save(path, format="MPO", save_all=True, append_images=images[1:], quality=95)


def test_an_mpo_is_one_pair_its_first_frame_left(scene, tmp_path):
    write_mpo(tmp_path / "photo.mpo", scene.left, scene.right)
    with Image.open(tmp_path / "photo.mpo") as photo:  # the frames as JPEG decoded them
        photo.seek(0)
        left = np.asarray(photo.convert("RGB"), np.float32)
        photo.seek(1)
        right = np.asarray(photo.convert("RGB"), np.float32)
    result = run([tmp_path / "photo.mpo", "-o", tmp_path / "d.pfm", "--method", "sgbm"])
    assert result.exit_code == 0, result.output
    expected = predict(left, right, method="sgbm")
    assert np.array_equal(read_disparity(tmp_path / "d.pfm"), expected, equal_nan=True)
    assert np.array_equal(predict(tmp_path / "photo.mpo", method="sgbm"), expected,
                          equal_nan=True)


def test_views_pick_the_frames_of_a_longer_mpo(scene, tmp_path):
    grey = np.full_like(scene.left, 90)
    write_mpo(tmp_path / "three.mpo", scene.left, grey, scene.right)
    picked = run([tmp_path / "three.mpo", "-o", tmp_path / "d.pfm", "--views", "0,2",
                  "--method", "sgbm"])
    assert picked.exit_code == 0, picked.output
    write_mpo(tmp_path / "two.mpo", scene.left, scene.right)
    assert run([tmp_path / "two.mpo", "-o", tmp_path / "e.pfm", "--method",
                "sgbm"]).exit_code == 0
    assert np.array_equal(read_disparity(tmp_path / "d.pfm"),
                          read_disparity(tmp_path / "e.pfm"), equal_nan=True)
    assert np.array_equal(predict(tmp_path / "three.mpo", views=(0, 2), method="sgbm"),
                          read_disparity(tmp_path / "e.pfm"), equal_nan=True)


def test_a_jps_holds_the_right_view_in_its_left_half(scene, tmp_path):
    frame = np.hstack([scene.right, scene.left]).astype(np.uint8)
    ok, jpeg = cv2.imencode(".jpg", frame[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
    (tmp_path / "photo.jps").write_bytes(jpeg.tobytes())
    decoded = read_image_rgb(tmp_path / "photo.jps")
    expected = predict(decoded[:, WIDTH:], decoded[:, :WIDTH], method="sgbm")
    result = run([tmp_path / "photo.jps", "-o", tmp_path / "d.pfm", "--method", "sgbm"])
    assert result.exit_code == 0, result.output
    assert np.array_equal(read_disparity(tmp_path / "d.pfm"), expected, equal_nan=True)


def test_a_saved_rectification_reads_back_to_the_same_views(scene, tmp_path):
    right = perturbed(scene.right, perturbation(0.5, 2.0, 1.01))
    write_mpo(tmp_path / "photo.mpo", scene.left, right)
    first = run([tmp_path / "photo.mpo", "-o", tmp_path / "a.png", "--rectify", "auto",
                 "--save-rectification", tmp_path / "rect.yml", "--write-rectified",
                 tmp_path / "A", "--method", "sgbm"])
    assert first.exit_code == 0, first.output
    assert "--rectify auto from" in first.output and "rows" in first.output
    saved = read_saved(tmp_path / "rect.yml")
    assert saved is not None and saved.size == (WIDTH, HEIGHT)
    again = run([tmp_path / "photo.mpo", "-o", tmp_path / "b.png", "--rectify",
                 tmp_path / "rect.yml", "--write-rectified", tmp_path / "B", "--method",
                 "sgbm"])
    assert again.exit_code == 0, again.output
    for view in ("left", "right"):
        assert np.array_equal(read_image_rgb(tmp_path / "A" / f"a_{view}.png"),
                              read_image_rgb(tmp_path / "B" / f"b_{view}.png"))
    assert np.array_equal(read_disparity(tmp_path / "a.png"), read_disparity(tmp_path / "b.png"))


def test_batch_estimates_one_rectification_from_the_pooled_pairs(scene, tmp_path):
    matrix = perturbation(0.6, 2.5, 1.012)
    folder = tmp_path / "photos"
    folder.mkdir()
    for index in range(3):
        left, right = np.roll(scene.left, 40 * index, axis=1), \
            np.roll(scene.right, 40 * index, axis=1)
        write_mpo(folder / f"p{index}.mpo", left, perturbed(right, matrix))
    result = run(["batch", folder, "-o", tmp_path / "out", "--rectify", "auto",
                  "--save-rectification", tmp_path / "rect.yml", "--method", "sgbm", "-q"])
    assert result.exit_code == 0, result.output
    assert "of 3 pairs" in result.output
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == \
        ["p0.png", "p0_color.png", "p1.png", "p1_color.png", "p2.png", "p2_color.png"]
    pooled = read_saved(tmp_path / "rect.yml")
    rows = transformed(pooled.left_homography, GRID)[:, 1] - \
        transformed(pooled.right_homography @ matrix, GRID)[:, 1]
    assert np.abs(rows).max() < 0.3


def test_bad_photo_inputs_are_one_line_and_write_nothing(scene, tmp_path):
    write_mpo(tmp_path / "one.mpo", scene.left)
    write_mpo(tmp_path / "two.mpo", scene.left, scene.right)
    (tmp_path / "damaged.mpo").write_bytes((tmp_path / "two.mpo").read_bytes()[:5000])
    write_rgb_png(tmp_path / "small.png", scene.left[:240, :320].astype(np.uint8))
    write_rgb_png(tmp_path / "l.png", scene.left.astype(np.uint8))
    before = sorted(p.name for p in tmp_path.iterdir())
    cases = [
        ([tmp_path / "one.mpo"], "holds two views or more, this one holds 1"),
        ([tmp_path / "damaged.mpo"], "damaged.mpo"),
        ([tmp_path / "two.mpo", "--views", "0,2"], "holds 2 views (0 to 1)"),
        ([tmp_path / "two.mpo", "--views", "1"], "two different frame numbers"),
        ([tmp_path / "l.png", tmp_path / "small.png", "--rectify", "auto"],
         "the views differ in size"),
        ([tmp_path / "two.mpo", "--save-rectification", tmp_path / "r.yml"],
         "--save-rectification saves what --rectify auto estimates"),
        ([tmp_path / "l.png", tmp_path / "l.png", "--views", "0,1"],
         "--views picks the frames of an MPO"),
        ([tmp_path / "two.mpo", tmp_path / "l.png"], "a 3D photo holds both views"),
    ]
    for args, line in cases:
        result = run([*args, "-o", tmp_path / "d.png", "--method", "sgbm"])
        assert result.exit_code != 0, (args, result.output)
        assert line in result.output, (args, result.output)
        assert len(result.output.strip().splitlines()) == 1, result.output
        assert "Traceback" not in result.output
        assert sorted(p.name for p in tmp_path.iterdir()) == before, args
