"""The command as a user runs it: the installed `stereo-disp` and its errors."""
import re
import shutil
import subprocess
import sys

import click
import cv2
import numpy as np
import onnx
import pytest
from click.testing import CliRunner
from onnx import TensorProto, helper

from export.onnx_stamp import stamped_model
from stereo_cli import predict
from stereo_cli.cli import PairByDefault, main
from stereo_cli.colormap import colorize
from stereo_cli.io.files import read_disparity, read_pfm
from stereo_cli.runs.manifest import read_records
from stereo_cli.methods.options import ModelOptions, cached_method
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def run(args):
    """The command as a user runs it, named as the console script names it."""
    return CliRunner().invoke(main, [str(a) for a in args], prog_name="stereo-disp")


def test_installed_command_on_the_sample_pair(tmp_path):
    exe = shutil.which("stereo-disp")
    assert exe, "stereo-disp is not installed (pip install -e .)"
    out = tmp_path / "disp.png"
    result = subprocess.run([exe, SAMPLE_LEFT, SAMPLE_RIGHT, "-o", out], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1 and "640x480" in lines[0] and "i2" in lines[0]
    codes = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert codes.dtype == np.uint16 and codes.shape == (480, 640)
    colour = cv2.imread(str(tmp_path / "disp_color.png"), cv2.IMREAD_UNCHANGED)
    assert colour.dtype == np.uint8 and colour.shape == (480, 640, 3)
    disparity = read_disparity(out)
    assert np.isfinite(disparity).all() and disparity.std() > 0.1  # a real, varied map


def test_formats_iterations_and_quiet(tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.pfm", "--iters", "3",
                  "--no-color", "--quiet", "--threads", "1"])
    assert result.exit_code == 0 and result.output == ""
    pfm = read_pfm(tmp_path / "d.pfm")
    assert pfm.shape == (480, 640) and not (tmp_path / "d_color.png").exists()
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d", "--format", "npy",
                  "--color", tmp_path / "c.png", "--iters", "1"])
    assert result.exit_code == 0 and "i1" in result.output
    assert np.load(tmp_path / "d").shape == (480, 640) and (tmp_path / "c.png").is_file()


def test_max_disp_runs_downscaled_and_scales_back(tmp_path):
    left = cv2.imread(str(SAMPLE_LEFT)).astype(np.float32)
    right = cv2.imread(str(SAMPLE_RIGHT)).astype(np.float32)
    full = predict(left, right, method="iresnet")
    half = predict(left, right, max_disp=320, method="iresnet")  # twice the network's range
    assert half.shape == full.shape == (480, 640)
    small = predict(cv2.resize(left, (320, 240), interpolation=cv2.INTER_AREA),
                    cv2.resize(right, (320, 240), interpolation=cv2.INTER_AREA),
                    method="iresnet")
    expected = cv2.resize(small, (640, 480), interpolation=cv2.INTER_LINEAR) * 2
    assert np.allclose(half, expected, atol=1e-3)


def test_lr_check_refills_what_the_right_view_does_not_confirm(tmp_path):
    from stereo_cli.consistency import consistent_disparity, right_view_disparity
    from stereo_cli.io.files import read_image_rgb

    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.npy", "--lr-check",
                  "--no-color", "--quiet", "--runtime", "onnxruntime", "--method", "iresnet"])
    assert result.exit_code == 0, result.output
    model = cached_method(ModelOptions(runtime="onnxruntime", method="iresnet"))  # same engine
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    plain = model.run(left, right)
    expected = consistent_disparity(plain, right_view_disparity(model.run, left, right))
    checked = np.load(tmp_path / "d.npy")
    assert np.allclose(checked, expected, atol=1e-4)
    assert 0 < np.mean(np.abs(checked - plain) > 1e-3) < 0.9  # some pixels refilled, not all


def test_python_api_takes_paths_or_arrays_and_reuses_the_session():
    from_paths = predict(SAMPLE_LEFT, SAMPLE_RIGHT)
    grey_left = cv2.imread(str(SAMPLE_LEFT), cv2.IMREAD_GRAYSCALE)
    grey_right = cv2.imread(str(SAMPLE_RIGHT), cv2.IMREAD_GRAYSCALE)
    from_arrays = predict(grey_left, grey_right)
    assert from_paths.dtype == np.float32 and from_paths.shape == (480, 640)
    assert np.array_equal(from_paths, from_arrays)
    assert cached_method(ModelOptions()) is cached_method(ModelOptions())


def not_our_onnx(path):
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    onnx.save(stamped_model(graph), str(path))
    return path


@pytest.fixture
def bad_inputs(tmp_path):
    (tmp_path / "text.png").write_text("hello")
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((8, 8), np.uint8))
    cv2.imwrite(str(tmp_path / "other_size.png"), np.zeros((100, 120), np.uint8))
    (tmp_path / "model.onnx").write_text("not a model")
    return tmp_path


@pytest.mark.parametrize("case,message", [
    (lambda d: [d / "missing.png", SAMPLE_RIGHT], "no such file"),
    (lambda d: [d / "text.png", SAMPLE_RIGHT], "not a readable image"),
    (lambda d: [SAMPLE_LEFT, d / "other_size.png"], "a rectified pair has one size"),
    (lambda d: [d / "small.png", d / "small.png"], "needs at least 16x16"),
    (lambda d: [SAMPLE_LEFT, SAMPLE_RIGHT, "--model", d / "model.onnx"], "not a loadable ONNX"),
    (lambda d: [SAMPLE_LEFT, SAMPLE_RIGHT, "--model", not_our_onnx(d / "id.onnx")],
     "not a stereo-disp model"),
    (lambda d: [SAMPLE_LEFT, SAMPLE_RIGHT, "--model", d / "none.onnx"], "no such model file"),
])
def test_bad_input_is_one_clear_line(bad_inputs, case, message):
    args = case(bad_inputs)
    if "-o" not in args:
        args += ["-o", bad_inputs / "out.png"]
    result = run(args)
    assert result.exit_code == 1
    assert message in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output
    assert not (bad_inputs / "out.png").exists()


def test_unwritable_output_is_one_line_and_leaves_nothing(tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "no" / "such" / "dir.png"])
    assert result.exit_code == 1 and "does not exist" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def make_batch_folder(root):
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    small_l, small_r = cv2.resize(left, (160, 120)), cv2.resize(right, (160, 120))
    for scene in ("a", "b"):  # same file names in two folders: outputs must not collide
        (root / scene).mkdir(parents=True)
        cv2.imwrite(str(root / scene / "desk_left.png"), small_l)
        cv2.imwrite(str(root / scene / "desk_right.png"), small_r)
    (root / "broken").mkdir()
    (root / "broken" / "x_left.png").write_bytes(b"\x89PNG corrupt")
    cv2.imwrite(str(root / "broken" / "x_right.png"), small_r)
    cv2.imwrite(str(root / "broken" / "y_left.png"), small_l)
    cv2.imwrite(str(root / "broken" / "y_right.png"), cv2.resize(right, (150, 120)))


def test_batch_carries_on_past_bad_pairs_and_skips_done_ones(tmp_path):
    make_batch_folder(tmp_path / "in")
    out = tmp_path / "out"
    result = run(["batch", tmp_path / "in", "-o", out, "--quiet"])
    assert result.exit_code == 1
    assert "failed broken/x: " in result.output and "not a readable image" in result.output
    assert "failed broken/y: " in result.output and "one size" in result.output
    assert "4 pairs: 2 written, 0 skipped (output exists), 2 failed" in result.output
    for scene in ("a", "b"):
        assert cv2.imread(str(out / scene / "desk.png"), cv2.IMREAD_UNCHANGED).shape == (120, 160)
        assert (out / scene / "desk_color.png").is_file()
    assert not (out / "broken").exists() or not any((out / "broken").glob("*.png"))
    leftovers = [p for p in out.rglob("*") if p.name.startswith(".")]
    assert leftovers == []
    again = run(["batch", tmp_path / "in", "-o", out, "--quiet"])
    assert "2 skipped" in again.output and "0 written" in again.output
    redo = run(["batch", tmp_path / "in", "-o", out, "--quiet", "--overwrite", "--format", "pfm"])
    assert "2 written" in redo.output and (out / "a" / "desk.pfm").is_file()


def test_batch_on_a_folder_without_pairs(tmp_path):
    (tmp_path / "empty").mkdir()
    result = run(["batch", tmp_path / "empty", "-o", tmp_path / "out"])
    assert result.exit_code == 1 and "no stereo pairs found" in result.output


def test_the_command_never_imports_torch(tmp_path):
    code = ("import sys; from click.testing import CliRunner; from stereo_cli.cli import main; "
            f"r = CliRunner().invoke(main, [{str(SAMPLE_LEFT)!r}, {str(SAMPLE_RIGHT)!r}, '-o', "
            f"{str(tmp_path / 'd.png')!r}]); assert r.exit_code == 0, r.output; "
            "assert 'torch' not in sys.modules, 'torch was imported'")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-1000:]


def test_ctrl_c_in_a_batch_leaves_no_partial_file(tmp_path, monkeypatch):
    from stereo_cli.network import session

    make_batch_folder(tmp_path / "in")
    calls = []

    def interrupted(self, left, right, max_disp=None, lr_check=False, max_memory_bytes=None):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return np.ones(left.shape[:2], np.float32)
    monkeypatch.setattr(session.StereoModel, "predict", interrupted)
    result = run(["batch", tmp_path / "in", "-o", tmp_path / "out", "--quiet"])
    assert result.exit_code == 130 and "interrupted" in result.output
    written = sorted(p.relative_to(tmp_path / "out").as_posix()
                     for p in (tmp_path / "out").rglob("*") if p.is_file())
    assert written == ["a/desk.png", "a/desk_color.png", "manifest.jsonl"]  # the first pair
    assert [r.pair for r in read_records(tmp_path / "out")] == ["a/desk"]  # whole; nothing else


@pytest.mark.parametrize("name", ["out.txt", "out.jpg", "out.tiff"])
def test_unknown_output_suffixes_are_refused_before_anything_runs(tmp_path, name):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / name])
    assert result.exit_code == 1 and "ends in .png, .pfm or .npy" in result.output
    assert len(result.output.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--format", "pfm"])
    assert result.exit_code == 1 and "--format says pfm" in result.output
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--color",
                  tmp_path / "c.jpg"])
    assert result.exit_code == 1 and "is a .png" in result.output
    assert list(tmp_path.iterdir()) == []


def png_claiming(width, height):
    """A small PNG whose header says width x height (the CRC fixed to match)."""
    import struct
    import zlib

    data = bytearray(cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes())
    ihdr = 8 + 8  # signature, then length and type of the IHDR chunk
    data[ihdr:ihdr + 8] = struct.pack(">II", width, height)
    crc = zlib.crc32(bytes(data[12:ihdr + 13]))
    data[ihdr + 13:ihdr + 17] = struct.pack(">I", crc)
    return bytes(data)


def test_a_decompression_bomb_header_is_one_line(tmp_path):
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_claiming(60000, 60000))
    result = run([bomb, bomb, "-o", tmp_path / "d.png"])
    assert result.exit_code == 1 and "bomb.png: the header claims 60000x60000" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "d.png").exists()


def test_a_failing_colour_image_takes_the_disparity_file_with_it(tmp_path, monkeypatch):
    from stereo_cli.commands import predict_command

    def disk_full(path, rgb):
        raise OSError(28, "No space left on device", str(path))
    monkeypatch.setattr(predict_command, "write_rgb_png", disk_full)
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png"])
    assert result.exit_code == 1 and "d_color.png: No space left on device" in result.output
    assert len(result.output.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--color",
                  tmp_path / "no" / "c.png"])
    assert result.exit_code == 1 and "output folder" in result.output
    assert list(tmp_path.iterdir()) == []


def test_a_foreign_graph_dressed_as_ours_is_refused(tmp_path):
    from tests.test_fuzz import onnx_seed

    (tmp_path / "foreign.onnx").write_bytes(onnx_seed())  # our inputs and metadata, 3 channels out
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--model",
                  tmp_path / "foreign.onnx"])
    assert result.exit_code == 1 and "not a stereo-disp model" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.onnx"]


def test_the_group_parses_a_pair_as_predict_and_its_own_options_as_its_own(tmp_path):
    overview = run(["--help"])
    assert overview.exit_code == 0
    assert all(name in overview.output for name in ("batch", "kitti", "eval", "predict"))
    assert "--iters" not in overview.output  # the group's help, not predict's
    assert run(["-h"]).output == overview.output
    assert run(["--version"]).output.startswith("stereo-disp, version ")
    one_view = run([SAMPLE_LEFT])
    assert one_view.exit_code == 2 and one_view.output.splitlines() == [
        "Error: Missing argument 'RIGHT' (or --sbs / --top-bottom for one frame holding both "
        "views). (see stereo-disp predict --help)"]
    bad = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--iters", "4"])
    assert bad.exit_code == 2 and bad.stdout == "" and len(bad.stderr.splitlines()) == 1
    assert bad.stderr.endswith("(see stereo-disp predict --help)\n")
    options_first = run(["--iters", "1", "-q", SAMPLE_LEFT, SAMPLE_RIGHT, "-o",
                            tmp_path / "d.png"])
    assert options_first.exit_code == 0 and (tmp_path / "d.png").is_file()
    with pytest.raises(click.UsageError, match="Missing parameter: gt"):  # no exit, no message
        main.main(["eval", "pred.png"], standalone_mode=False)


def test_ctrl_c_while_the_arguments_are_parsed_is_one_line(monkeypatch):
    def interrupted(self, ctx, args):
        raise KeyboardInterrupt
    monkeypatch.setattr(PairByDefault, "parse_args", interrupted)
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT])
    assert result.exit_code == 1 and result.stdout == ""
    assert result.stderr.strip().splitlines() == ["Aborted!"]


@pytest.mark.parametrize("args, magic", [([], b"\x89PNG"), (["--format", "pfm"], b"Pf\n")])
def test_an_output_without_suffix_is_in_the_format_given_else_png(tmp_path, args, magic):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "disparity", "-q", *args])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "disparity").read_bytes().startswith(magic)


@pytest.mark.parametrize("args, written", [
    ([], ["desk_left_disp.png", "desk_left_disp_color.png"]),
    (["--format", "pfm"], ["desk_left_disp.pfm", "desk_left_disp_color.png"]),
    (["--no-color", "--format", "npy"], ["desk_left_disp.npy"]),
])
def test_without_an_output_name_the_files_go_to_the_current_folder(tmp_path, monkeypatch, args,
                                                                   written):
    monkeypatch.chdir(tmp_path)
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "--iters", "1", *args])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == written
    assert result.output.endswith(f"-> {', '.join(written)}\n")
    disparity = read_disparity(tmp_path / written[0])
    assert disparity.shape == (480, 640)
    if "--format" in args and "npy" not in args:  # float32 kept: the colours are of that map
        colour = cv2.cvtColor(cv2.imread(str(tmp_path / written[1])), cv2.COLOR_BGR2RGB)
        np.testing.assert_array_equal(colour, colorize(disparity))


def test_the_line_printed_names_the_pair_the_model_and_the_seconds_it_took(tmp_path):
    import time

    started = time.perf_counter()
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--iters", "1",
                  "--runtime", "onnxruntime", "--no-color", "--method", "iresnet"])
    took = time.perf_counter() - started
    assert result.exit_code == 0, result.output
    line = re.fullmatch(r"desk_left\.png 640x480  iresnet-eighth-i1\.onnx \(eighth, i1, fp32, "
                        r"onnxruntime\)  (\d+\.\d\d) s  -> (.*)\n", result.output)
    assert line, result.output
    assert 0 < float(line[1]) <= took + 0.005 and line[2] == str(tmp_path / "d.png")


def test_a_command_run_outside_the_main_thread_leaves_the_signals_alone(tmp_path):
    """Python allows signal handlers in the main thread only: a command run in another thread
    (an application's worker) must not try to install its SIGTERM handler there."""
    import threading

    from stereo_cli.io.files import write_pfm

    write_pfm(tmp_path / "gt.pfm", np.full((4, 4), 2.0, np.float32))
    results = []
    worker = threading.Thread(target=lambda: results.append(
        run(["eval", tmp_path / "gt.pfm", tmp_path / "gt.pfm", "--benchmark", "sceneflow"])))
    worker.start()
    worker.join()
    assert results[0].exit_code == 0, results[0].output
    assert results[0].output.startswith("sceneflow: 1 image(s)\n")
