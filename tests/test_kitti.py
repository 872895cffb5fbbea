import re
import zipfile

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli.cli import main
from stereo_cli.evaluation.kitti import (MAX_ENTRIES, MAX_ENTRY_BYTES, SubmissionError,
                                         check_entries, check_members, expected_names, png_bytes,
                                         read_submission)
from stereo_cli.evaluation.kitti_layout import KITTI


def frame_shape(index):
    """(height, width) of frame `index` of the fake testing folder."""
    return (20, 36) if index % 2 else (18, 40)


def fake_testing_tree(root, benchmark):
    """A KITTI testing folder of tiny frames, in two sizes (as real ones vary)."""
    count, folders = (200, ("image_2", "image_3")) if benchmark == "2015" else \
        (195, ("colored_0", "colored_1"))
    rng = np.random.default_rng(0)
    for folder in folders:
        (root / folder).mkdir(parents=True)
    for i in range(count):
        size = frame_shape(i)
        image = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
        for folder in folders:
            cv2.imwrite(str(root / folder / f"{i:06d}_10.png"), image)
        cv2.imwrite(str(root / folders[0] / f"{i:06d}_11.png"), image)  # not stereo: ignored
    return root


@pytest.mark.parametrize("kind,count,prefix", [("2015", 200, "disp_0/"), ("2012", 195, "")])
def test_submission_zip_has_the_exact_structure(tmp_path, kind, count, prefix):
    testing = fake_testing_tree(tmp_path / "testing", kind)
    target = tmp_path / "submission.zip"
    result = CliRunner().invoke(main, ["kitti", str(testing), "-o", str(target), "--benchmark",
                                       kind, "--quiet"])
    assert result.exit_code == 0, result.output
    with zipfile.ZipFile(target) as archive:
        names = sorted(archive.namelist())
        assert names == [f"{prefix}{i:06d}_10.png" for i in range(count)]
        for i in (0, 1, count - 1):
            png = cv2.imdecode(np.frombuffer(archive.read(f"{prefix}{i:06d}_10.png"), np.uint8),
                               cv2.IMREAD_UNCHANGED)
            assert png.dtype == np.uint16 and png.ndim == 2
            assert png.shape == ((20, 36) if i % 2 else (18, 40))
    check = CliRunner().invoke(main, ["kitti", str(testing), "--check", str(target),
                                      "--benchmark", kind])
    assert check.exit_code == 0 and "valid" in check.output


@pytest.mark.parametrize("kind", ["2015", "2012"])
def test_each_entry_holds_the_prediction_of_its_own_frame(tmp_path, kind):
    """Contents, not only structure: entry i is the model's disparity of frame i's left and
    right views, in that order (a swap, a shift of the names or zeros all fail)."""
    from stereo_cli import predict
    from stereo_cli.io.files import decode_kitti_png, encode_kitti_png

    testing = fake_testing_tree(tmp_path / "testing", kind)
    rng = np.random.default_rng(3)
    left_dir, right_dir = ("image_2", "image_3") if kind == "2015" else ("colored_0", "colored_1")
    for i in range(0, 200 if kind == "2015" else 195, 40):  # frames whose views differ
        left = rng.integers(0, 255, (24, 48, 3), dtype=np.uint8)
        cv2.imwrite(str(testing / left_dir / f"{i:06d}_10.png"), left)
        cv2.imwrite(str(testing / right_dir / f"{i:06d}_10.png"), np.roll(left, -3, axis=1))
    target = tmp_path / "submission.zip"
    result = CliRunner().invoke(main, ["kitti", str(testing), "-o", str(target), "--benchmark",
                                       kind, "-q", "--runtime", "onnxruntime", "--threads", "1"])
    assert result.exit_code == 0, result.output
    prefix = "disp_0/" if kind == "2015" else ""
    with zipfile.ZipFile(target) as archive:
        for i in range(0, 200 if kind == "2015" else 195, 20):
            name = f"{i:06d}_10.png"
            stored = cv2.imdecode(np.frombuffer(archive.read(prefix + name), np.uint8),
                                  cv2.IMREAD_UNCHANGED)
            expected = predict(testing / left_dir / name, testing / right_dir / name,
                               runtime="onnxruntime", threads=1)
            np.testing.assert_array_equal(stored, encode_kitti_png(expected), err_msg=name)
            assert np.nanmax(decode_kitti_png(stored)) > 0


def write_zip(path, entries):
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)


def test_check_catches_a_missing_file_and_a_wrong_size(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2015")
    good = {f"disp_0/{i:06d}_10.png": png_bytes(np.ones((20, 36) if i % 2 else (18, 40)))
            for i in range(200)}
    missing = dict(good)
    del missing["disp_0/000123_10.png"]
    write_zip(tmp_path / "missing.zip", missing)
    result = CliRunner().invoke(main, ["kitti", "--check", str(tmp_path / "missing.zip"),
                                       "--benchmark", "2015"])
    assert result.exit_code == 1 and "1 of 200 files missing (first: disp_0/000123_10.png)" \
        in result.output
    wrong = dict(good)
    wrong["disp_0/000007_10.png"] = png_bytes(np.ones((18, 40)))
    write_zip(tmp_path / "wrong.zip", wrong)
    result = CliRunner().invoke(main, ["kitti", str(testing), "--check",
                                       str(tmp_path / "wrong.zip"), "--benchmark", "2015"])
    assert result.exit_code == 1 and "000007_10.png: is 40x18, its test image is 36x20" \
        in result.output
    assert "Traceback" not in result.output


def test_check_rejects_8_bit_files_and_a_wrapper_folder(tmp_path):
    entries = {f"{i:06d}_10.png": png_bytes(np.ones((4, 4))) for i in range(195)}
    entries["000010_10.png"] = cv2.imencode(".png", np.ones((4, 4), np.uint8))[1].tobytes()
    with pytest.raises(SubmissionError, match="16-bit"):
        check_entries(entries, "2012")
    wrapped = {f"results/{k}": v for k, v in entries.items()}
    with pytest.raises(SubmissionError, match="missing"):
        check_entries(wrapped, "2012")


def test_incomplete_testing_folder_is_refused_before_any_work(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2015")
    (testing / "image_3" / "000050_10.png").unlink()
    result = CliRunner().invoke(main, ["kitti", str(testing), "-o", str(tmp_path / "s.zip"),
                                       "--benchmark", "2015"])
    assert result.exit_code == 1 and "1 of 200 test pairs missing" in result.output
    assert not (tmp_path / "s.zip").exists()


def test_read_submission_refuses_a_non_zip(tmp_path):
    (tmp_path / "x.zip").write_text("no")
    with pytest.raises(SubmissionError, match="not a readable zip"):
        read_submission(tmp_path / "x.zip")


def zip_infos(*names, size=100):
    infos = []
    for name in names:
        info = zipfile.ZipInfo(name)
        info.file_size = size
        infos.append(info)
    return infos


@pytest.mark.parametrize("name", ["../x.png", "/x.png", "\\x.png", "disp_0\\..\\..\\x.png",
                                  "C:/x.png", "C:x.png", "disp_0/../../x.png"])
def test_entries_outside_the_archive_root_are_refused(name):
    with pytest.raises(SubmissionError) as caught:
        check_members(zip_infos("disp_0/000000_10.png", name))
    assert str(caught.value) == f"{name}: an entry outside the archive's root"


def test_member_limits_exactly_on_the_bounds():
    check_members(zip_infos("disp_0/a..b.png", "disp_0/x:y.png"))  # odd names, inside the root
    check_members(zip_infos(*(f"disp_0/{i}.png" for i in range(MAX_ENTRIES))))
    with pytest.raises(SubmissionError, match=f"^{MAX_ENTRIES + 1} entries: no submission has "
                                              f"more than {MAX_ENTRIES}$"):
        check_members(zip_infos(*(f"disp_0/{i}.png" for i in range(MAX_ENTRIES + 1))))
    check_members(zip_infos("disp_0/a.png", size=MAX_ENTRY_BYTES))
    with pytest.raises(SubmissionError, match=f"^disp_0/a.png: {MAX_ENTRY_BYTES + 1} bytes "
                                              "uncompressed, more than a disparity PNG can be$"):
        check_members(zip_infos("disp_0/a.png", size=MAX_ENTRY_BYTES + 1))
    with pytest.raises(SubmissionError, match="^disp_0/a.png: two entries of that name$"):
        check_members(zip_infos("disp_0/a.png", "disp_0/b.png", "disp_0/a.png"))


def good_entries(benchmark="2015", shape_of=lambda index: (4, 4)):
    """A submission the server accepts: every frame, ones of `shape_of(its index)`."""
    prefix = KITTI[benchmark].submission_prefix
    return {prefix + name: png_bytes(np.ones(shape_of(index)))
            for index, name in enumerate(expected_names(benchmark))}


def test_check_refuses_entries_beyond_the_frames_and_names_the_first():
    entries = good_entries()
    check_entries(entries, "2015")
    entries["disp_0/000000_11.png"] = entries["disp_0/000000_10.png"]
    entries["disp_0/000000_10.txt"] = b"notes"
    with pytest.raises(SubmissionError, match=r"^unexpected entries in the submission "
                                              r"\(first: disp_0/000000_10.txt\)$"):
        check_entries(entries, "2015")


@pytest.mark.parametrize("image, kind", [
    (np.ones((4, 4, 3), np.uint8), "uint8, 3 channel(s)"),
    (np.ones((4, 4), np.uint8), "uint8, 1 channel(s)"),
    (np.ones((4, 4, 3), np.uint16), "uint16, 3 channel(s)"),
])
def test_check_says_what_a_wrong_entry_is(image, kind):
    entries = good_entries("2012")
    entries["000010_10.png"] = cv2.imencode(".png", image)[1].tobytes()
    with pytest.raises(SubmissionError) as caught:
        check_entries(entries, "2012")
    assert str(caught.value) == f"000010_10.png: must be 16-bit greyscale, is {kind}"
    entries["000010_10.png"] = b"\x89PNG but not"
    with pytest.raises(SubmissionError, match="^000010_10.png: not a PNG$"):
        check_entries(entries, "2012")


def test_write_submission_checks_the_sizes_and_deflates(tmp_path):
    from stereo_cli.evaluation.kitti import write_submission

    sizes = dict.fromkeys(expected_names("2015"), (4, 4))
    entries = good_entries()
    write_submission(tmp_path / "s.zip", entries, "2015", sizes)
    with zipfile.ZipFile(tmp_path / "s.zip") as archive:
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_DEFLATED}
        assert read_submission(tmp_path / "s.zip") == entries
    sizes["000199_10.png"] = (5, 4)
    with pytest.raises(SubmissionError, match="^disp_0/000199_10.png: is 4x4, its test image "
                                              "is 5x4$"):
        write_submission(tmp_path / "t.zip", entries, "2015", sizes)
    assert not (tmp_path / "t.zip").exists()


def test_testing_folders_that_are_not_there_say_what_is_wanted(tmp_path):
    from stereo_cli.evaluation.kitti import testing_frames

    here = re.escape(str(tmp_path))
    with pytest.raises(SubmissionError, match=f"^{here}/none: not a folder$"):
        testing_frames(tmp_path / "none", "2015")
    (tmp_path / "image_2").mkdir()  # the left views without the right ones
    with pytest.raises(SubmissionError, match=f"^{here}: no image_2/ and image_3/ for KITTI "
                                              "2015$"):
        testing_frames(tmp_path, "2015")
    (tmp_path / "colored_1").mkdir()
    (tmp_path / "image_0").mkdir()
    with pytest.raises(SubmissionError, match=f"^{here}: no colored_0/ and colored_1/ or "
                                              "image_0/ and image_1/ for KITTI 2012$"):
        testing_frames(tmp_path, "2012")


def test_a_damaged_test_image_is_named(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2012")
    (testing / "colored_0" / "000007_10.png").write_bytes(b"\x89PNG\r\n\x1a\n damaged")
    from stereo_cli.evaluation.kitti import testing_frames

    with pytest.raises(SubmissionError) as caught:
        testing_frames(testing, "2012")
    assert str(caught.value).startswith(f"{testing / 'colored_0' / '000007_10.png'}: ")


def test_unreadable_zips_say_why(tmp_path):
    here = re.escape(str(tmp_path))
    (tmp_path / "x.zip").write_text("no")
    with pytest.raises(SubmissionError, match=f"^{here}/x.zip: not a readable zip "
                                              r"\(File is not a zip file\)$"):
        read_submission(tmp_path / "x.zip")
    with zipfile.ZipFile(tmp_path / "noname.zip", "w") as archive:
        archive.writestr(zipfile.ZipInfo(""), b"x")
    with pytest.raises(SubmissionError, match=f"^{here}/noname.zip: an entry without a name$"):
        read_submission(tmp_path / "noname.zip")
    write_zip(tmp_path / "crc.zip", {"disp_0/000000_10.png": b"x" * 64})
    data = bytearray((tmp_path / "crc.zip").read_bytes())
    data[data.index(b"x" * 64)] = ord("y")  # stored, so the byte is in the clear: a bad CRC
    (tmp_path / "crc.zip").write_bytes(bytes(data))
    with pytest.raises(SubmissionError, match=f"^{here}/crc.zip: not a readable zip "
                                              r"\(Bad CRC-32 for file 'disp_0/000000_10.png'\)$"):
        read_submission(tmp_path / "crc.zip")


def test_kitti_says_what_it_checked_and_what_it_needs(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2012")
    write_zip(tmp_path / "s.zip", good_entries("2012", frame_shape))
    alone = CliRunner().invoke(main, ["kitti", "--check", str(tmp_path / "s.zip"),
                                      "--benchmark", "2012"])
    assert alone.exit_code == 0
    assert alone.output == (f"{tmp_path / 's.zip'}: a valid KITTI 2012 submission (sizes not "
                            "checked: give TESTING_DIR)\n")
    sized = CliRunner().invoke(main, ["kitti", str(testing), "--check", str(tmp_path / "s.zip"),
                                      "--benchmark", "2012"])
    assert sized.output == f"{tmp_path / 's.zip'}: a valid KITTI 2012 submission\n"
    for args in ([str(testing)], ["-o", str(tmp_path / "t.zip")]):
        usage = CliRunner().invoke(main, ["kitti", *args, "--benchmark", "2012"],
                                   prog_name="stereo-disp")
        assert usage.exit_code == 2 and usage.output == (
            "Error: give TESTING_DIR and -o submission.zip (or --check ZIP) "
            "(see stereo-disp kitti --help)\n")


def test_a_submission_run_shows_its_progress_on_stderr_only(tmp_path):
    testing = fake_testing_tree(tmp_path / "testing", "2012")
    args = ["kitti", str(testing), "--benchmark", "2012", "--runtime", "onnxruntime"]
    shown = CliRunner().invoke(main, [*args, "-o", str(tmp_path / "a.zip")])
    assert shown.exit_code == 0 and shown.stderr == "frames\n"
    size_mb = (tmp_path / "a.zip").stat().st_size / 1e6
    assert shown.stdout.startswith(f"{tmp_path / 'a.zip'}: 195 disparity maps, "
                                   f"{size_mb:.1f} MB, checked  [sgbm-fused: OpenCV SGBM + "
                                   "iresnet-eighth-i2.onnx ")
    quiet = CliRunner().invoke(main, [*args, "-o", str(tmp_path / "b.zip"), "-q"])
    assert quiet.exit_code == 0 and quiet.output == ""


def test_a_prediction_of_the_wrong_size_stops_the_submission(tmp_path, monkeypatch):
    """The size check is the last guard against a padding or cropping bug: a map that is not
    its test image's size is refused and no zip is written."""
    from stereo_cli.methods.options import ModelOptions

    testing = fake_testing_tree(tmp_path / "testing", "2012")
    monkeypatch.setattr(ModelOptions, "predict", lambda self, model, left, right:
                        np.ones((left.shape[0], left.shape[1] - 1), np.float32))
    result = CliRunner().invoke(main, ["kitti", str(testing), "-o", str(tmp_path / "s.zip"),
                                       "--benchmark", "2012", "-q", "--runtime", "onnxruntime"])
    assert result.exit_code == 1 and not (tmp_path / "s.zip").exists()
    assert result.output == "Error: 000000_10.png: is 39x18, its test image is 40x18\n"
