"""Every input class and every output path of the installed command (docs/reliability.md):
one line on stderr, a non-zero exit, no traceback, no partial file; signals and full disks
included."""
import io
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import warnings
import zipfile
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from stereo_cli.io.image_header import claimed_size
from stereo_cli.io.files import read_disparity, read_image_rgb
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT
from tests.test_kitti import fake_testing_tree

EXE = shutil.which("stereo-disp")


def command(*args, timeout=300):
    assert EXE, "stereo-disp is not installed (pip install -e .)"
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def assert_one_line_failure(result, message, exit_code=1):
    assert result.returncode == exit_code, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def files_under(folder):
    return sorted(p.relative_to(folder).as_posix() for p in Path(folder).rglob("*")
                  if p.is_file())


def png_claiming(width, height):
    data = bytearray(cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes())
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return bytes(data)


def jpeg_claiming(width, height):
    data = bytearray(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    frame = data.find(b"\xff\xc0")
    data[frame + 5:frame + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def bmp_claiming(width, height):
    data = bytearray(cv2.imencode(".bmp", np.zeros((4, 4, 3), np.uint8))[1].tobytes())
    data[18:26] = struct.pack("<ii", width, height)
    return bytes(data)


def tiff_claiming(width, height):
    entries = [(256, 4, 1, width), (257, 4, 1, height), (258, 3, 1, 8)]
    ifd = struct.pack("<H", len(entries)) + b"".join(struct.pack("<HHII", *e) for e in entries)
    return b"II*\x00" + struct.pack("<I", 8) + ifd + b"\x00\x00\x00\x00"


# --- the header reader, by hand -------------------------------------------------------

def test_claimed_size_of_hand_made_headers():
    assert claimed_size(png_claiming(1242, 375)) == (1242, 375)
    assert claimed_size(jpeg_claiming(640, 480)) == (640, 480)
    assert claimed_size(bmp_claiming(300, -200)) == (300, 200)  # top-down rows
    assert claimed_size(b"P6\n# made by hand\n 640  480\n255\n") == (640, 480)
    assert claimed_size(b"P5 7 3 255 ") == (7, 3)
    assert claimed_size(b"P6 640 480") == (640, 480)  # the two numbers, nothing after
    assert claimed_size(jpeg_claiming(60000, 40000)) == (60000, 40000)  # unsigned 16-bit
    # fill bytes and a standalone marker (RST0) before the frame header
    padded = jpeg_claiming(100, 50)
    padded = padded[:2] + b"\xff\xff\xd0" + padded[2:]  # a fill byte, then RST0
    assert claimed_size(padded) == (100, 50)
    big_segment = b"\xff\xe2" + struct.pack(">H", 40002) + bytes(40000)  # an ICC-sized APP2
    assert claimed_size(padded[:2] + big_segment + padded[2:]) == (100, 50)
    assert claimed_size(tiff_claiming(70000, 40000)) == (70000, 40000)  # LONG values
    assert claimed_size(tiff_claiming(3_000_000_000, 10)) == (3_000_000_000, 10)  # unsigned
    short = b"II*\x00" + struct.pack("<IH", 8, 2) + struct.pack("<HHIHH", 256, 3, 1, 40000, 0) \
        + struct.pack("<HHIHH", 257, 3, 1, 50000, 0) + b"\x00" * 4
    assert claimed_size(short) == (40000, 50000)  # SHORT values above 32767
    unknown_kind = b"II*\x00" + struct.pack("<IH", 8, 2) + struct.pack("<HHII", 256, 2, 1, 7) \
        + struct.pack("<HHII", 257, 4, 1, 9) + b"\x00" * 4
    assert claimed_size(unknown_kind) is None  # an ASCII-typed width is not a size
    assert claimed_size(tiff_claiming(5000, 4000)) == (5000, 4000)
    big_endian = b"MM\x00*" + struct.pack(">IH", 8, 2) + struct.pack(">HHIHH", 256, 3, 1, 70, 0) \
        + struct.pack(">HHII", 257, 4, 1, 90) + b"\x00" * 4
    assert claimed_size(big_endian) == (70, 90)
    for damaged in (b"", b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff\xe0\x00", b"BM12", b"P6 640",
                    b"II*\x00\xff\xff\xff\xff", b"not an image at all"):
        assert claimed_size(damaged) is None


def test_a_real_jpeg_states_its_size_after_its_app_segments():
    image = Image.new("RGB", (123, 45))
    buffer = io.BytesIO()
    image.save(buffer, "JPEG", exif=Image.Exif(), icc_profile=b"\x00" * 300, progressive=True)
    assert claimed_size(buffer.getvalue()) == (123, 45)


# --- every input class ------------------------------------------------------------------

@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "empty.png").write_bytes(b"")
    png = SAMPLE_LEFT.read_bytes()
    (folder / "truncated.png").write_bytes(png[:len(png) // 3])
    jpeg = cv2.imencode(".jpg", cv2.imread(str(SAMPLE_LEFT)))[1].tobytes()
    (folder / "truncated.jpg").write_bytes(jpeg[:600])
    (folder / "text.png").write_text("not an image\n")
    (folder / "a_folder.png").mkdir()
    os.symlink(folder / "loop.png", folder / "loop.png")
    os.symlink(folder / "gone.png", folder / "dangling.png")
    for name, data in (("bomb.png", png_claiming(30000, 30000)),
                       ("bomb.jpg", jpeg_claiming(30000, 30000)),
                       ("bomb.bmp", bmp_claiming(20000, 20000)),
                       ("bomb.ppm", b"P6 20000 20000 255\n" + b"\x00" * 64),
                       ("bomb.tif", tiff_claiming(20000, 20000))):
        (folder / name).write_bytes(data)
    model = (REPO / "models" / "iresnet-eighth-i2.onnx").read_bytes()
    (folder / "truncated.onnx").write_bytes(model[:len(model) // 2])
    return folder


@pytest.mark.parametrize("left, message", [
    ("missing.png", "missing.png: no such file"),
    ("empty.png", "empty.png: not a readable image"),
    ("truncated.png", "truncated.png: not a readable image"),
    ("truncated.jpg", "truncated.jpg: not a readable image"),
    ("text.png", "text.png: not a readable image"),
    ("a_folder.png", "a_folder.png: a folder, not an image file"),
    ("loop.png", "loop.png: a broken symbolic link (or a loop)"),
    ("dangling.png", "dangling.png: a broken symbolic link"),
    ("bomb.png", "claims 30000x30000 pixels"),
    ("bomb.jpg", "claims 30000x30000 pixels"),
    ("bomb.bmp", "claims 20000x20000 pixels"),
    ("bomb.ppm", "claims 20000x20000 pixels"),
    ("bomb.tif", "claims 20000x20000 pixels"),
])
def test_each_bad_image_is_one_line_and_leaves_nothing(inputs, tmp_path, left, message):
    result = command(inputs / left, SAMPLE_RIGHT, "-o", tmp_path / "d.png")
    assert_one_line_failure(result, message)
    assert files_under(tmp_path) == []


def test_the_header_check_refuses_only_sizes_over_the_limit():
    """In this process, exactly on MAX_IMAGE_PIXELS: 10000x10000 passes the header check
    (and then fails to decode, the pixels are not there), 10000x10001 is refused by it."""
    from stereo_cli.io.files import MAX_IMAGE_PIXELS, ImageError, decode_image

    assert MAX_IMAGE_PIXELS == 10000 * 10000
    with pytest.raises(ImageError, match="^at.png: not a readable image"):
        decode_image(np.frombuffer(png_claiming(10000, 10000), np.uint8), "at.png")
    with pytest.raises(ImageError) as caught:
        decode_image(np.frombuffer(png_claiming(10000, 10001), np.uint8), "over.png")
    assert str(caught.value) == ("over.png: the header claims 10000x10001 pixels, more than "
                                 "100 megapixels")
    with pytest.raises(ImageError, match="^wide.png: the header claims 100001x1000 pixels"):
        decode_image(np.frombuffer(png_claiming(100001, 1000), np.uint8), "wide.png")
    with pytest.raises(ImageError) as caught:  # no bytes: not handed to the decoder at all
        decode_image(np.zeros(0, np.uint8), "empty.png")
    assert str(caught.value) == "empty.png: not a readable image"


def test_decompression_bombs_are_refused_before_any_large_allocation(inputs, tmp_path):
    probe = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:]); "
             "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    for name in ("bomb.jpg", "bomb.png", "bomb.bmp", "bomb.tif"):
        done = subprocess.run([sys.executable, "-c", probe, EXE, inputs / name, inputs / name,
                               "-o", tmp_path / "d.png"], capture_output=True, text=True)
        peak_mb = int(done.stdout.strip()) / 1024
        assert peak_mb < 400, (name, peak_mb)  # the JPEG took 23 GB before the header check


def test_an_unreadable_file_is_one_line():
    folder = Path(tempfile.mkdtemp(dir="/tmp"))
    try:
        os.chmod(folder, 0o777)
        secret = folder / "left.png"
        shutil.copy(SAMPLE_LEFT, secret)
        os.chmod(secret, 0)
        out = folder / "d.png"
        if os.geteuid() == 0:  # root reads anything: read as nobody (in this process)
            from click.testing import CliRunner

            from stereo_cli.cli import main
            os.seteuid(65534)
            try:
                result = CliRunner().invoke(main, [str(secret), str(SAMPLE_RIGHT), "-o", str(out)])
            finally:
                os.seteuid(0)
            lines = result.output.strip().splitlines()
            assert result.exit_code == 1 and len(lines) == 1, result.output
            assert "left.png: Permission denied" in lines[0]
        else:
            assert_one_line_failure(command(secret, SAMPLE_RIGHT, "-o", out),
                                    "left.png: Permission denied")
        assert not out.exists()
    finally:
        shutil.rmtree(folder)


def stored_disparity(left, right, tmp_path):
    out = tmp_path / f"{Path(left).stem}-{Path(left).suffix[1:]}.npy"
    result = command(left, right, "-o", out, "--no-color", "-q", "--threads", "1", "--method",
                     "sgbm")  # the readers are under test: the fastest method will do
    assert result.returncode == 0, result.stderr
    return np.load(out)


def test_every_pixel_format_of_the_grey_pair_gives_its_disparity(tmp_path):
    left, right = (cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in (SAMPLE_LEFT, SAMPLE_RIGHT))
    expected = stored_disparity(SAMPLE_LEFT, SAMPLE_RIGHT, tmp_path)
    variants = {
        "grey.png": lambda g: cv2.imencode(".png", g)[1].tobytes(),
        "rgb16.png": lambda g: cv2.imencode(".png", np.dstack([g] * 3).astype(np.uint16) * 257)[1]
        .tobytes(),
        "rgba.png": lambda g: cv2.imencode(".png", cv2.cvtColor(g, cv2.COLOR_GRAY2BGRA))[1]
        .tobytes(),
        "palette.png": lambda g: pil_bytes(Image.fromarray(g).convert("RGB").quantize(256), "PNG"),
        "png_named.jpg": lambda g: cv2.imencode(".png", g)[1].tobytes(),  # wrong extension
        "grey.bmp": lambda g: cv2.imencode(".bmp", g)[1].tobytes(),
        "grey.tif": lambda g: cv2.imencode(".tif", g)[1].tobytes(),
    }
    for name, encode in variants.items():
        paths = []
        for side, grey in (("l", left), ("r", right)):
            path = tmp_path / f"{side}_{name}"
            path.write_bytes(encode(grey))
            paths.append(path)
        if name == "palette.png":
            assert Image.open(paths[0]).mode == "P"
            palette_grey = np.asarray(Image.open(paths[0]).convert("L"))
            if not np.array_equal(palette_grey, left):
                continue  # the quantiser merged two levels: not the same pair any more
        np.testing.assert_array_equal(stored_disparity(*paths, tmp_path), expected, err_msg=name)


def pil_bytes(image, fmt, **options):
    buffer = io.BytesIO()
    image.save(buffer, fmt, **options)
    return buffer.getvalue()


def test_exif_orientation_is_not_applied_to_a_rectified_view(tmp_path):
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 degrees clockwise to display"
    for side, source in (("left", SAMPLE_LEFT), ("right", SAMPLE_RIGHT)):
        (tmp_path / f"{side}.jpg").write_bytes(
            pil_bytes(Image.open(source).convert("RGB"), "JPEG", exif=exif, quality=95))
    rotated = cv2.imread(str(tmp_path / "left.jpg"))  # OpenCV's default honours the tag
    assert rotated.shape[:2] == (640, 480)
    assert read_image_rgb(tmp_path / "left.jpg").shape == (480, 640, 3)  # as stored
    result = command(tmp_path / "left.jpg", tmp_path / "right.jpg", "-o", tmp_path / "d.png")
    assert result.returncode == 0 and "640x480" in result.stdout
    assert read_disparity(tmp_path / "d.png").shape == (480, 640)


def test_a_truncated_model_is_one_line(inputs, tmp_path):
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "--model", inputs / "truncated.onnx",
                     "-o", tmp_path / "d.png")
    assert_one_line_failure(result, "not a loadable ONNX")
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("args, message", [
    (["--format", "jpg"], "Invalid value for '--format'"),
    (["--iters", "4"], "Invalid value for '--iters'"),
    (["--threads", "0"], "Invalid value for '--threads'"),
    (["--no-such-option"], "No such option"),
])
def test_usage_errors_are_one_line(tmp_path, args, message):
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", *args)
    assert_one_line_failure(result, message, exit_code=2)
    assert files_under(tmp_path) == []


# --- batch folders ----------------------------------------------------------------------

def make_pairs(root, names, size=(160, 120)):
    left, right = (cv2.resize(cv2.imread(str(p)), size) for p in (SAMPLE_LEFT, SAMPLE_RIGHT))
    for name in names:
        (root / name).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / name / "desk_left.png"), left)
        cv2.imwrite(str(root / name / "desk_right.png"), right)


def test_symlink_loops_in_a_batch_folder_are_not_followed(tmp_path):
    make_pairs(tmp_path / "in", ["a", "b"])
    os.symlink(tmp_path / "in", tmp_path / "in" / "a" / "up")  # a/up/a/up/...
    os.symlink("x_left.png", tmp_path / "in" / "b" / "x_left.png")  # a file loop
    shutil.copy(SAMPLE_RIGHT, tmp_path / "in" / "b" / "x_right.png")
    result = command("batch", tmp_path / "in", "-o", tmp_path / "out", "-q", timeout=120)
    assert result.returncode == 0, result.stderr
    assert "2 pairs: 2 written" in result.stdout
    assert [f for f in files_under(tmp_path / "out") if f.endswith("desk.png")] == \
        ["a/desk.png", "b/desk.png"]


def test_a_pair_deleted_mid_run_is_reported_and_the_rerun_finishes(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from stereo_cli.network import session
    from stereo_cli.cli import main

    make_pairs(tmp_path / "in", ["a", "b", "c", "d"])
    real_predict = session.StereoModel.predict

    def deleting(self, left, right, *args):
        for side in ("left", "right"):
            (tmp_path / "in" / "d" / f"desk_{side}.png").unlink(missing_ok=True)
        return real_predict(self, left, right, *args)
    monkeypatch.setattr(session.StereoModel, "predict", deleting)
    result = CliRunner().invoke(main, ["batch", str(tmp_path / "in"), "-o",
                                       str(tmp_path / "out"), "-q"])
    assert result.exit_code == 1
    assert "failed d/desk: " in result.output and "no such file" in result.output
    assert "4 pairs: 3 written, 0 skipped (output exists), 1 failed" in result.output
    monkeypatch.setattr(session.StereoModel, "predict", real_predict)
    make_pairs(tmp_path / "in", ["d"])
    again = CliRunner().invoke(main, ["batch", str(tmp_path / "in"), "-o",
                                      str(tmp_path / "out"), "-q"])
    assert again.exit_code == 0 and "1 written, 3 skipped" in again.output


# --- submissions for kitti --check ------------------------------------------------------

def zip_of(path, entries):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries:
            archive.writestr(name, data)
    return path


@pytest.mark.parametrize("make, message", [
    (lambda d: written(d / "damaged.zip", damaged_zip()), "not a readable zip"),
    (lambda d: zip_of(d / "foreign.zip", [("README.txt", b"hello")]), "200 of 200 files missing"),
    (lambda d: zip_of(d / "slip.zip", [("../x.png", b"1")]), "../x.png: an entry outside"),
    (lambda d: zip_of(d / "abs.zip", [("/etc/x.png", b"1")]), "an entry outside"),
    (lambda d: zip_of(d / "twice.zip", [("disp_0/000000_10.png", b"1")] * 2), "two entries"),
    (lambda d: zip_of(d / "bomb.zip", [("disp_0/000000_10.png", bytes(70 * 2 ** 20))]),
     "more than a disparity PNG can be"),
    (lambda d: written(d / "text.zip", b"no zip"), "not a readable zip"),
])
def test_bad_submissions_are_one_line(tmp_path, make, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name it writes
        path = make(tmp_path)
    result = command("kitti", "--check", path, "--benchmark", "2015")
    assert_one_line_failure(result, message)


def written(path, data):
    path.write_bytes(data)
    return path


def damaged_zip():
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("disp_0/000000_10.png", np.random.default_rng(0).bytes(4000) * 3)
    data = bytearray(buffer.getvalue())
    data[80:200] = bytes(120)  # inside the deflate stream
    return bytes(data)


# --- every output path ------------------------------------------------------------------

def test_read_only_output_folder(mount_point, tmp_path):
    folder = mount_point("ro,size=1m")
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", folder / "d.png")
    assert_one_line_failure(result, f"{folder / 'd.png'}: Read-only file system")
    make_pairs(tmp_path / "in", ["a"])
    result = command("batch", tmp_path / "in", "-o", folder / "out", "-q")
    assert_one_line_failure(result, "Read-only file system")
    assert files_under(folder) == []


def test_disk_full_leaves_no_partial_file_and_the_rerun_finishes(mount_point, tmp_path):
    folder = mount_point("size=120k")
    result = command(SAMPLE_LEFT, SAMPLE_RIGHT, "-o", folder / "d.png")
    assert_one_line_failure(result, f"{folder / 'd.png'}: No space left on device")
    assert files_under(folder) == []
    make_pairs(tmp_path / "in", ["a", "b", "c"], size=(320, 240))  # ~60 kB of outputs each
    result = command("batch", tmp_path / "in", "-o", folder / "out", "-q")
    assert result.returncode == 1 and "No space left on device" in result.stderr
    assert "Traceback" not in result.stderr
    for name in files_under(folder / "out"):  # what was written is whole
        if name.endswith(".png"):
            assert cv2.imread(str(folder / "out" / name), cv2.IMREAD_UNCHANGED) is not None
        assert not Path(name).name.startswith(".")
    mount_point("size=10m")
    again = command("batch", tmp_path / "in", "-o", folder / "out", "-q")
    assert again.returncode == 0, again.stderr
    assert sum(f.endswith("desk.png") for f in files_under(folder / "out")) == 3


def test_two_batches_on_one_output_folder_at_once(tmp_path):
    names = [f"s{i}" for i in range(8)]
    make_pairs(tmp_path / "in", names)
    same = ["-q", "--threads", "1", "--runtime", "onnxruntime"]
    alone = command("batch", tmp_path / "in", "-o", tmp_path / "alone", *same)
    assert alone.returncode == 0
    both = [subprocess.Popen([EXE, "batch", tmp_path / "in", "-o", tmp_path / "shared", *same],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    for process in both:
        process.communicate(timeout=300)
        assert process.returncode == 0
    outputs = [f for f in files_under(tmp_path / "shared") if not f.startswith("manifest")]
    assert outputs == [f for f in files_under(tmp_path / "alone") if f != "manifest.jsonl"]
    for name in outputs:  # each whole, whichever process renamed it last
        assert (tmp_path / "shared" / name).read_bytes() == (tmp_path / "alone" / name).read_bytes()
    lines = (tmp_path / "shared" / "manifest.jsonl").read_text().splitlines()
    assert len(lines) >= len(names) and all(line.startswith("{") for line in lines)


def as_from_a_terminal():
    """Ctrl-C back to its default in the child: a suite started in the background (`cmd &`)
    hands its children SIGINT ignored, and Python then leaves it ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for(condition, timeout_s=120):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.05)


@pytest.mark.parametrize("sent, exit_code, word", [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])
def test_a_signal_in_the_middle_of_a_batch(tmp_path, sent, exit_code, word):
    names = [f"s{i:02d}" for i in range(24)]
    make_pairs(tmp_path / "in", names, size=(320, 240))
    out = tmp_path / "out"
    process = subprocess.Popen([EXE, "batch", tmp_path / "in", "-o", out, "-q", "--threads", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=as_from_a_terminal)
    wait_for(lambda: len(list(out.rglob("desk.png"))) >= 2)
    process.send_signal(sent)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == exit_code and stderr.strip().splitlines() == \
        [f"{word}; no partial file was left"]
    written = files_under(out)
    assert not any(Path(f).name.startswith(".") for f in written)
    done = [f for f in written if f.endswith("desk.png")]
    assert 2 <= len(done) < len(names)
    for name in done:  # whole, with their colour images
        assert read_disparity(out / name).shape == (240, 320)
        assert (out / name.replace("desk.png", "desk_color.png")).is_file()
    again = command("batch", tmp_path / "in", "-o", out, "-q")
    assert again.returncode == 0
    assert f"{len(names) - len(done)} written, {len(done)} skipped" in again.stdout


@pytest.mark.parametrize("sent, exit_code, word", [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])
def test_a_signal_in_the_middle_of_a_kitti_submission(tmp_path, sent, exit_code, word):
    testing = fake_testing_tree(tmp_path / "testing", "2015")
    for image in (testing / "image_2").glob("*.png"):  # frames big enough to take a while
        big = cv2.resize(cv2.imread(str(image)), (320, 160))
        cv2.imwrite(str(image), big)
        cv2.imwrite(str(testing / "image_3" / image.name), big)
    out = tmp_path / "out"
    out.mkdir()
    process = subprocess.Popen([EXE, "kitti", testing, "-o", out / "sub.zip", "--benchmark",
                                "2015", "-q", "--threads", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=as_from_a_terminal)
    time.sleep(2.0)
    assert process.poll() is None, "finished before the signal: make the frames bigger"
    process.send_signal(sent)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == exit_code
    assert stderr.strip().splitlines() == [f"{word}; no partial file was left"]
    assert files_under(out) == []


def test_a_zip_entry_without_a_name_is_one_line(tmp_path):
    """Found by the long fuzz run: zipfile's is_dir() raised IndexError on an empty name."""
    data = bytearray(zip_of(tmp_path / "ok.zip", [("x", b"png")]).read_bytes())
    central, end = data.rfind(b"PK\x01\x02"), data.rfind(b"PK\x05\x06")
    data[central + 28:central + 30] = b"\x00\x00"  # the directory's name length: 0 ...
    del data[central + 46]  # ... without the name 'x'
    size = struct.unpack("<I", data[end - 1 + 12:end - 1 + 16])[0]
    data[end - 1 + 12:end - 1 + 16] = struct.pack("<I", size - 1)  # the directory's size
    (tmp_path / "unnamed.zip").write_bytes(bytes(data))
    result = command("kitti", "--check", tmp_path / "unnamed.zip", "--benchmark", "2015")
    assert_one_line_failure(result, "an entry without a name")
