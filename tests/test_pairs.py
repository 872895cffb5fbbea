import cv2
import numpy as np
import pytest

from stereo_cli.runs.pairs import find_pairs


def touch_image(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.zeros((4, 4), np.uint8))


def test_every_layout_is_found_with_unique_mirrored_keys(tmp_path):
    files = [
        "kitti15/training/image_2/000000_10.png", "kitti15/training/image_3/000000_10.png",
        "kitti12/testing/colored_0/000001_10.png", "kitti12/testing/colored_1/000001_10.png",
        "kitti12/testing/image_0/000001_10.png", "kitti12/testing/image_1/000001_10.png",
        "midd/Motorcycle/im0.png", "midd/Motorcycle/im1.png",
        "rig/a/desk_left.png", "rig/a/desk_right.png",
        "rig/b/desk_left.jpg", "rig/b/desk_right.jpg",
        "seq/left/0001.png", "seq/right/0001.png",
        "seq/left/0002.png",  # no right partner: not a pair
        "rig/a/lonely_left.png",
    ]
    for name in files:
        touch_image(tmp_path / name)
    pairs = {p.key: (p.left.relative_to(tmp_path).as_posix(),
                     p.right.relative_to(tmp_path).as_posix()) for p in find_pairs(tmp_path)}
    assert pairs == {
        "kitti15/training/000000_10": ("kitti15/training/image_2/000000_10.png",
                                       "kitti15/training/image_3/000000_10.png"),
        "kitti12/testing/000001_10": ("kitti12/testing/colored_0/000001_10.png",
                                      "kitti12/testing/colored_1/000001_10.png"),
        # the grey pair of the same frame would collide: it keeps its own folder in the key
        "kitti12/testing/image_0/000001_10": ("kitti12/testing/image_0/000001_10.png",
                                              "kitti12/testing/image_1/000001_10.png"),
        "midd/Motorcycle/disp0": ("midd/Motorcycle/im0.png", "midd/Motorcycle/im1.png"),
        "rig/a/desk": ("rig/a/desk_left.png", "rig/a/desk_right.png"),
        "rig/b/desk": ("rig/b/desk_left.jpg", "rig/b/desk_right.jpg"),
        "seq/0001": ("seq/left/0001.png", "seq/right/0001.png"),
    }


def test_root_itself_can_be_a_kitti_folder(tmp_path):
    touch_image(tmp_path / "image_2" / "000005_10.png")
    touch_image(tmp_path / "image_3" / "000005_10.png")
    assert [p.key for p in find_pairs(tmp_path)] == ["000005_10"]


def test_missing_folder_raises(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope: not a folder"):
        find_pairs(tmp_path / "nope")


def test_a_png_partner_is_preferred_over_other_suffixes(tmp_path):
    for name in ("desk_left.png", "desk_right.jpg", "desk_right.png", "desk_right.bmp"):
        touch_image(tmp_path / name)
    (pair,) = find_pairs(tmp_path)
    assert pair.right.name == "desk_right.png"


def test_halves_of_pairs_and_files_that_are_not_images_make_no_pairs(tmp_path):
    touch_image(tmp_path / "right_only" / "image_3" / "000000_10.png")  # no image_2 beside it
    touch_image(tmp_path / "half_scene" / "im0.png")  # Middlebury without im1
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "desk_left.txt").write_text("not an image")
    (tmp_path / "notes" / "desk_right.txt").write_text("not an image")
    (tmp_path / "notes" / "dir_left.png").mkdir()  # a folder with an image's name
    touch_image(tmp_path / "notes" / "dir_right.png")
    assert find_pairs(tmp_path) == []
