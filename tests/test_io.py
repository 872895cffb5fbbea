import re
import struct
import subprocess
import sys

import cv2
import numpy as np
import pytest

from stereo_cli.io.files import (ImageError, decode_kitti_png, encode_depth_png, encode_kitti_png,
                                read_disparity, read_image_rgb,
                                read_kitti_png, read_pfm,
                                write_depth, write_disparity,
                                write_kitti_png, to_rgb_float,
                                write_npy, write_pfm)
from stereo_cli.io.atomic import atomic_write, leftover_temporaries


def test_kitti_codec_follows_the_devkit():
    d = np.array([[0.0, 1.0, 2.5, 255.996, 300.0, -1.0, np.nan, np.inf, 0.001]])
    codes = encode_kitti_png(d)
    assert codes.dtype == np.uint16
    # 0 px stays valid (code 1); floor(d*256); clamp at 65535; invalid -> 0
    assert codes.tolist() == [[1, 256, 640, 65534, 65535, 0, 0, 0, 1]]
    back = decode_kitti_png(codes)
    assert back[0, 1] == 1.0 and back[0, 2] == 2.5 and np.isnan(back[0, 5])


def test_kitti_png_round_trip_is_16_bit_grey(tmp_path):
    d = np.array([[1.5, np.nan], [100.25, 7.0]], np.float32)
    write_kitti_png(tmp_path / "d.png", d)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.ndim == 2
    assert np.array_equal(read_kitti_png(tmp_path / "d.png"), d, equal_nan=True)


def test_pfm_is_little_endian_bottom_row_first(tmp_path):
    d = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, np.nan]], np.float32)
    write_pfm(tmp_path / "d.pfm", d)
    data = (tmp_path / "d.pfm").read_bytes()
    assert data.startswith(b"Pf\n3 2\n-1\n")
    body = struct.unpack("<6f", data[len(b"Pf\n3 2\n-1\n"):])
    assert body[:3] == (4.0, 5.0, float("inf"))  # bottom row first, NaN written as inf
    assert body[3:] == (1.0, 2.0, 3.0)
    back = read_pfm(tmp_path / "d.pfm")
    assert back[0].tolist() == [1.0, 2.0, 3.0] and np.isinf(back[1, 2])


def test_big_endian_pfm_reads(tmp_path):
    path = tmp_path / "be.pfm"
    path.write_bytes(b"Pf\n2 1\n1.0\n" + struct.pack(">2f", 7.0, 8.0))
    assert read_pfm(path).tolist() == [[7.0, 8.0]]


def test_read_disparity_by_suffix(tmp_path):
    d = np.array([[1.0, np.nan]], np.float32)
    write_npy(tmp_path / "d.npy", d)
    write_pfm(tmp_path / "d.pfm", d)
    for name in ("d.npy", "d.pfm"):
        assert np.array_equal(read_disparity(tmp_path / name), d, equal_nan=True)
    with pytest.raises(ImageError):
        read_disparity(tmp_path / "missing.png")


@pytest.mark.parametrize("make", [
    lambda: np.full((4, 5), 200, np.uint8),  # grey
    lambda: np.full((4, 5), 200 * 257, np.uint16),  # 16-bit grey
    lambda: np.dstack([np.full((4, 5), v, np.uint8) for v in (10, 20, 200, 255)]),  # BGRA
    lambda: np.dstack([np.full((4, 5), v * 257, np.uint16) for v in (10, 20, 200)]),
])
def test_any_png_becomes_rgb_float_0_255(tmp_path, make):
    cv2.imwrite(str(tmp_path / "i.png"), make())
    rgb = read_image_rgb(tmp_path / "i.png")
    assert rgb.shape == (4, 5, 3) and rgb.dtype == np.float32
    assert np.isclose(rgb[0, 0, 0], 200.0)  # R: cv2 stores BGR, so R is the third plane
    assert rgb.max() <= 255.0


def test_jpeg_and_bad_files(tmp_path):
    cv2.imwrite(str(tmp_path / "i.jpg"), np.full((8, 8, 3), 100, np.uint8))
    assert read_image_rgb(tmp_path / "i.jpg").shape == (8, 8, 3)
    (tmp_path / "bad.png").write_bytes(b"not an image")
    with pytest.raises(ImageError, match="not a readable image"):
        read_image_rgb(tmp_path / "bad.png")
    with pytest.raises(ImageError, match="no such file"):
        read_image_rgb(tmp_path / "nope.png")


def test_atomic_write_leaves_nothing_when_interrupted(tmp_path):
    target = tmp_path / "out.png"
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as temporary:
            temporary.write_bytes(b"half")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with atomic_write(target) as temporary:
        temporary.write_bytes(b"whole")
    assert target.read_bytes() == b"whole" and len(list(tmp_path.iterdir())) == 1


def killed_in_the_middle_of_writing(target):
    """What a writer killed by SIGKILL leaves: atomic_write's temporary, never renamed."""
    script = ("import os, sys\nfrom stereo_cli.io.atomic import atomic_write\n"
              "with atomic_write(sys.argv[1]) as temporary:\n"
              "    temporary.write_bytes(b'half')\n    os._exit(0)\n")
    subprocess.run([sys.executable, "-c", script, str(target)], check=True)


def test_leftover_temporaries_are_the_killed_writers_files_only(tmp_path):
    target = tmp_path / "desk.png"
    killed_in_the_middle_of_writing(target)
    killed_in_the_middle_of_writing(target)
    killed_in_the_middle_of_writing(tmp_path / "desk.ply")  # another output of the same stem
    (tmp_path / ".desk.notes").write_text("the user's own")
    (tmp_path / ".desk.abcdefgh.png").mkdir()  # a folder is never ours
    found = leftover_temporaries(target)
    assert len(found) == 2 and all(p.read_bytes() == b"half" for p in found)
    assert all(p.name.startswith(".desk.") and p.suffix == ".png" for p in found)
    assert len(leftover_temporaries(tmp_path / "desk.ply")) == 1
    assert leftover_temporaries(tmp_path / "other.png") == []
    assert leftover_temporaries(tmp_path / "missing" / "desk.png") == []


def write_raw_pfm(path, header, values, dtype="<f4", tail=b""):
    path.write_bytes(header + np.asarray(values, dtype).tobytes() + tail)


def test_pfm_colour_width_one_scales_and_trailing_bytes(tmp_path):
    colour = np.arange(12, dtype=np.float32).reshape(2, 2, 3)
    write_pfm(tmp_path / "c.pfm", colour)
    assert (tmp_path / "c.pfm").read_bytes().startswith(b"PF\n2 2\n-1\n")
    assert (read_pfm(tmp_path / "c.pfm") == colour).all()
    write_raw_pfm(tmp_path / "one.pfm", b"Pf\n1 2\n-1\n", [[5.0], [7.0]], tail=b"\n")
    assert read_pfm(tmp_path / "one.pfm").tolist() == [[7.0], [5.0]]  # bottom row first
    write_raw_pfm(tmp_path / "big.pfm", b"Pf\n2 1\n0.5\n", [1.5, 2.5], dtype=">f4")
    assert read_pfm(tmp_path / "big.pfm").tolist() == [[1.5, 2.5]]  # any scale > 0: big-endian
    with pytest.raises(ValueError, match="PFM holds 1 or 3 channels"):
        write_pfm(tmp_path / "four.pfm", np.zeros((2, 2, 4), np.float32))


@pytest.mark.parametrize("content, message", [
    (b"pf\n1 1\n-1\n\0\0\0\0", "not a PFM file"),
    (b"Pf\n1\n", "a PFM header needs width, height and scale"),
    (b"Pf\n0 2\n-1\n", "a PFM of 0x2, scale -1.0"),
    (b"Pf\n2 0\n-1\n", "a PFM of 2x0, scale -1.0"),
    (b"Pf\n2 2\nnan\n", "a PFM of 2x2, scale nan"),
    (b"PF\n15000 10000\n-1\n", "the header claims 15000x10000 pixels"),  # 450 M values
    (b"Pf\n20000 20000\n-1\n", "truncated PFM"),  # 400 M values: allowed, then short
])
def test_bad_pfm_files_say_what_is_wrong(tmp_path, content, message):
    path = tmp_path / "d.pfm"
    path.write_bytes(content)
    with pytest.raises(ImageError) as caught:
        read_pfm(path)
    assert str(caught.value) == f"{path}: {message}"


def test_kitti_png_must_be_16_bit_grey(tmp_path):
    for name, image in (("grey8.png", np.full((2, 2), 7, np.uint8)),
                        ("rgb16.png", np.full((2, 2, 3), 7, np.uint16))):
        cv2.imwrite(str(tmp_path / name), image)
        with pytest.raises(ImageError) as caught:
            read_kitti_png(tmp_path / name)
        assert str(caught.value) == f"{tmp_path / name}: not a 16-bit grey KITTI disparity PNG"


def test_npy_readers_take_numbers_and_bools_and_refuse_the_rest(tmp_path):
    np.save(tmp_path / "flags.npy", np.array([[True, False]]))
    assert read_disparity(tmp_path / "flags.npy").tolist() == [[1.0, 0.0]]
    np.save(tmp_path / "words.npy", np.array([["a", "b"]]))
    with pytest.raises(ImageError, match=r"words.npy: a .npy of <U1, not numbers"):
        read_disparity(tmp_path / "words.npy")
    np.save(tmp_path / "pickle.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ImageError, match=r"pickle.npy: not a readable .npy \(Object arrays"):
        read_disparity(tmp_path / "pickle.npy")


def test_npy_outputs_hold_float32_whatever_they_are_given(tmp_path):
    write_npy(tmp_path / "d.npy", np.array([[1.5, 2.0]], np.float64))
    stored = np.load(tmp_path / "d.npy")
    assert stored.dtype == np.float32 and stored.tolist() == [[1.5, 2.0]]


def test_depth_png_codes_by_hand():
    depth_m = np.array([[np.nan, np.inf, -1.0, 0.0, 0.001, 0.003],
                        [10.0, 255.99, 65535 / 256, 256.0, 0.5, -np.inf]])
    # round(Z * 256); 0 where invalid, where it rounds to 0, and beyond 65535
    assert encode_depth_png(depth_m).tolist() == [[0, 0, 0, 0, 0, 1],
                                                  [2560, 65533, 65535, 0, 128, 0]]


def test_depth_pfm_marks_invalid_as_inf_and_disparity_readers_say_what_is_wrong(tmp_path):
    write_depth(tmp_path / "z.pfm", np.array([[1.5, np.nan]], np.float32))
    assert read_pfm(tmp_path / "z.pfm").tolist() == [[1.5, np.inf]]
    for name, message in (("missing.png", "no such file"),
                          ("notes.txt", "unknown disparity file type (use .png, .pfm or .npy)"),
                          ("colour.pfm", "expected a single-channel disparity map")):
        if name == "notes.txt":
            (tmp_path / name).write_text("x")
        if name == "colour.pfm":
            write_pfm(tmp_path / name, np.zeros((2, 2, 3), np.float32))
        with pytest.raises(ImageError) as caught:
            read_disparity(tmp_path / name)
        assert str(caught.value) == f"{tmp_path / name}: {message}"
    write_pfm(tmp_path / "d.pfm", np.array([[1.0, np.inf]], np.float32))
    read = read_disparity(tmp_path / "d.pfm")
    assert read.dtype == np.float32 and read[0, 0] == 1.0 and np.isnan(read[0, 1])


def test_kitti_png_reads_float32_and_depth_goes_to_three_formats_only(tmp_path):
    write_kitti_png(tmp_path / "d.png", np.array([[1.5, np.nan]]))
    read = read_kitti_png(tmp_path / "d.png")
    assert read.dtype == np.float32 and read[0, 0] == 1.5 and np.isnan(read[0, 1])
    with pytest.raises(ImageError) as caught:
        write_depth(tmp_path / "z.txt", np.ones((2, 2)))
    assert str(caught.value) == f"{tmp_path / 'z.txt'}: depth goes to .png, .pfm or .npy"


def test_write_disparity_by_format_and_damaged_kitti_pngs_named(tmp_path):
    write_disparity(tmp_path / "d.npy", np.array([[1.5]], np.float32), "npy")
    assert np.load(tmp_path / "d.npy").tolist() == [[1.5]]
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    with pytest.raises(ImageError) as caught:
        read_kitti_png(tmp_path / "bad.png")
    assert str(caught.value).startswith(f"{tmp_path / 'bad.png'}: ")


def test_to_rgb_float_by_hand():
    grey16 = to_rgb_float(np.array([[257 * 10, 65535]], np.uint16))
    assert grey16.dtype == np.float32 and grey16.shape == (1, 2, 3)
    np.testing.assert_array_equal(grey16[0], [[10, 10, 10], [255, 255, 255]])
    np.testing.assert_array_equal(to_rgb_float(np.full((1, 1, 1), 7, np.uint8)), [[[7, 7, 7]]])
    floats = to_rgb_float(np.array([[[12.5, 0.25, 300.0]]]))  # float64: kept as given, 0..255
    assert floats.dtype == np.float32
    np.testing.assert_array_equal(floats, [[[12.5, 0.25, 300.0]]])
    rgba = np.array([[[1, 2, 3, 4]]], np.uint8)
    np.testing.assert_array_equal(to_rgb_float(rgba), [[[1, 2, 3]]])
    np.testing.assert_array_equal(to_rgb_float(rgba, bgr=True), [[[3, 2, 1]]])
    np.testing.assert_array_equal(to_rgb_float(np.array([[[1.0, 2.0, 3.0]]], np.float16),
                                               bgr=True), [[[3, 2, 1]]])


@pytest.mark.parametrize("image, message", [
    (np.zeros((2, 2), np.int32), "unsupported pixel type int32"),
    (np.zeros((2, 2), bool), "unsupported pixel type bool"),
    (np.zeros((2, 2, 2), np.uint8), r"unsupported image shape \(2, 2, 2\)"),
    (np.zeros((2, 2, 3, 1), np.uint8), r"unsupported image shape \(2, 2, 3, 1\)"),
    (np.zeros(4, np.uint8), r"unsupported image shape \(4,\)"),
])
def test_to_rgb_float_refuses_what_is_not_an_image(image, message):
    with pytest.raises(ImageError, match=f"^{message}$"):
        to_rgb_float(image)


def test_a_npy_is_read_as_float32_numbers_only(tmp_path):
    np.save(tmp_path / "d.npy", np.array([[1.5, 2.25]], np.float64))
    read = read_disparity(tmp_path / "d.npy")
    assert read.dtype == np.float32 and read.tolist() == [[1.5, 2.25]]
    np.save(tmp_path / "s.npy", np.array(["abc"]))
    with pytest.raises(ImageError) as caught:
        read_disparity(tmp_path / "s.npy")
    assert str(caught.value) == f"{tmp_path / 's.npy'}: a .npy of <U3, not numbers"


def test_the_writers_name_what_they_cannot_write(tmp_path):
    with pytest.raises(ValueError, match="^PFM holds 1 or 3 channels$"):
        write_pfm(tmp_path / "x.pfm", np.zeros((2, 2, 2), np.float32))
    with pytest.raises(ValueError, match="^unknown disparity format 'tif'$"):
        write_disparity(tmp_path / "x.tif", np.zeros((2, 2), np.float32), "tif")
    assert list(tmp_path.iterdir()) == []


def test_a_zip_of_arrays_named_npy_is_refused_in_one_line(tmp_path):
    with open(tmp_path / "z.npy", "wb") as handle:
        np.savez(handle, a=np.zeros(2))
    with pytest.raises(ImageError) as caught:
        read_disparity(tmp_path / "z.npy")
    named = re.escape(str(tmp_path / "z.npy"))
    assert re.fullmatch(rf"{named}: a \.npy of <class '[\w.]*NpzFile'>, not numbers",
                        str(caught.value)), str(caught.value)
