"""The options the commands share (stereo_cli/commands/common.py): what each one parses to,
where its bounds are, and that --help documents it."""
import dataclasses
import json
import re

import click
import pytest
from click.testing import CliRunner

from stereo_cli.cameras.calibration import CalibrationError
from stereo_cli.commands.camera_group import camera_options
from stereo_cli.commands.common import model_options, output_options
from stereo_cli.runs.options import CameraOptions, OutputOptions
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.commands.predict_command import predict_command
from stereo_cli.methods.options import ModelOptions


@click.command()
@output_options(quiet_help="Print nothing.")
@camera_options
@model_options
def echo_options(model_options, camera, outputs):
    """Prints what the decorators hand a command: one object per group."""
    assert isinstance(camera, CameraOptions) and isinstance(outputs, OutputOptions)
    click.echo(json.dumps({"model": dataclasses.asdict(model_options),
                           "explicit": camera.explicit_calibration,
                           "calibration": {"calib_path": camera.calib_path,
                                           "max_depth_m": outputs.max_depth_m},
                           "camera": [camera.frame_layout, camera.rectify_path,
                                      camera.rectify_alpha],
                           "outputs": [outputs.colouring.colormap, outputs.rectified_dir,
                                       outputs.quiet]}))


def parse(*args):
    result = CliRunner().invoke(echo_options, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_no_options_give_the_defaults():
    parsed = parse()
    assert ModelOptions(**parsed["model"]) == ModelOptions()
    assert parsed["model"]["iterations"] is None and parsed["model"]["runtime"] == "auto"
    assert parsed["calibration"] == {"calib_path": None, "max_depth_m": None}
    assert parsed["explicit"] == {"focal_px": None, "baseline_m": None, "doffs_px": 0.0,
                                  "cx_px": None, "cy_px": None}


def test_every_option_reaches_its_field(tmp_path):
    parsed = parse("--method", "iresnet", "--quality", "best", "--iters", "3",
                   "--model", tmp_path / "g.onnx",
                   "--precision", "int8",
                   "--runtime", "openvino", "--threads", "2", "--max-disp", "200",
                   "--lr-check", "--max-memory", "1.5", "--min-confidence", "0.25",
                   "--calib", tmp_path / "calib.txt", "--focal", "700.5", "--baseline", "0.12",
                   "--doffs", "3.5", "--cx", "320", "--cy", "240.5", "--max-depth", "5")
    assert parsed["model"] == {
        "method": "iresnet", "quality": "best", "model_path": str(tmp_path / "g.onnx"),
        "iterations": 3, "threads": 2,
        "precision": "int8", "runtime": "openvino", "max_disp": 200.0, "lr_check": True,
        "max_memory_bytes": 3 * 2 ** 29, "confidence": False, "min_confidence": 0.25}
    assert parsed["calibration"] == {"calib_path": str(tmp_path / "calib.txt"),
                                     "max_depth_m": 5.0}
    assert parsed["explicit"] == {"focal_px": 700.5, "baseline_m": 0.12, "doffs_px": 3.5,
                                  "cx_px": 320.0, "cy_px": 240.5}


def test_the_camera_and_output_groups_take_their_options(tmp_path):
    parsed = parse("--sbs", "--rectify", tmp_path / "rig.yml", "--rectify-alpha", "0.5",
                   "--colormap", "kitti", "--write-rectified", tmp_path / "views", "-q")
    assert parsed["camera"] == ["sbs", str(tmp_path / "rig.yml"), 0.5]
    assert parsed["outputs"] == ["kitti", str(tmp_path / "views"), True]
    assert parse("--top-bottom")["camera"] == ["top-bottom", None, 0.0]
    assert parse()["camera"] == [None, None, 0.0]
    assert parse()["outputs"] == ["turbo", None, False]
    both = CliRunner().invoke(echo_options, ["--sbs", "--top-bottom"])
    assert both.exit_code == 2 and "--sbs and --top-bottom: give one" in both.output


def test_each_command_gets_one_object_per_group():
    """predict, batch and video take (request, camera, outputs, model_options): a new output
    option is one field of OutputOptions, not one more parameter of each command."""
    import inspect

    from stereo_cli.commands.batch_command import batch_command, batch_folder
    from stereo_cli.commands.video_command import run_video, video_command
    from stereo_cli.commands.predict_command import predict_pair

    for work in (predict_pair, batch_folder, run_video):
        assert len(inspect.signature(work).parameters) == 4, work.__name__
    for command in (predict_command, batch_command, video_command):
        names = {p.name for p in command.params}
        assert {"colormap", "max_depth_m", "quiet", "calib_path", "sbs", "method"} <= names


@pytest.mark.parametrize("args, accepted", [
    (["--threads", "1"], True), (["--threads", "0"], False),
    (["--max-disp", "1"], True), (["--max-disp", "0.99"], False),
    (["--max-memory", "0.25"], True), (["--max-memory", "0.24"], False),
    (["--max-depth", "0.001"], True), (["--max-depth", "0"], False),
    (["--iters", "1"], True), (["--iters", "4"], False),
    (["--method", "sgbm"], True), (["--method", "sgbm-fused"], True),
    (["--method", "iresnet"], True), (["--method", "bm"], False),
    (["--quality", "fast"], True), (["--quality", "best"], True), (["--quality", "max"], False),
    (["--runtime", "onnxruntime"], True), (["--runtime", "tensorrt"], False),
    (["--precision", "fp32"], True), (["--precision", "fp16"], False),
    (["--focal", "abc"], False), (["--baseline", "abc"], False), (["--doffs", "abc"], False),
    (["--cx", "abc"], False), (["--cy", "abc"], False),
])
def test_bounds_and_types(args, accepted):
    result = CliRunner().invoke(echo_options, args)
    assert (result.exit_code == 0) == accepted, result.output
    if not accepted:
        assert result.exit_code == 2 and args[0] in result.output


def test_a_folder_is_not_a_model(tmp_path):
    result = CliRunner().invoke(echo_options, ["--model", str(tmp_path)])
    assert result.exit_code == 2 and "is a directory" in result.output


def test_help_documents_every_option_and_shows_the_defaults_that_matter():
    undocumented = [p.name for p in predict_command.params
                    if isinstance(p, click.Option) and len(p.help or "") < 10]
    assert undocumented == []
    text = " ".join(CliRunner().invoke(predict_command, ["--help"]).output.split())
    for option, default in [("--method", "sgbm-fused"), ("--quality", "default"),
                            ("--precision", "fp32"),
                            ("--runtime", "auto"), ("--doffs", "0.0")]:
        assert re.search(rf"{option} \S+ [^[]*\[default: {re.escape(default)}\]", text), option
    assert re.search(r"--iters \[1\|2\|3\] DRS-net refinements \(iResNet-i1/i2/i3\); default 2, "
                     r"and 1 for sgbm-refined", text)


def explicit(focal_px=None, baseline_m=None):
    return {"focal_px": focal_px, "baseline_m": baseline_m, "doffs_px": 0.0, "cx_px": None,
            "cy_px": None}


@pytest.mark.parametrize("calib_path, given, needed, message", [
    (None, explicit(focal_px=700.0), False, "--focal and --baseline go together"),
    ("calib.txt", explicit(700.0, 0.1), False, "give --calib or --focal/--baseline, not both"),
    (None, explicit(), True, "--depth and --points need --calib FILE, --focal/--baseline or --rectify CALIB"),
])
def test_calibration_options_that_do_not_go_together_say_so(calib_path, given, needed, message):
    with pytest.raises(CalibrationError, match=f"^{re.escape(message)}$"):
        Calibrations(calib_path, given, needed=needed)


def test_focal_and_baseline_put_the_principal_point_at_the_centre_of_each_pair():
    calibration = Calibrations(None, explicit(700.0, 0.1)).for_pair("x", 641, 481)
    assert (calibration.cx_px, calibration.cy_px) == (320.0, 240.0)
    assert (calibration.focal_px, calibration.baseline_m) == (700.0, 0.1)


def test_progress_bars_go_to_stderr_with_their_eta_and_not_at_all_when_quiet():
    import sys

    from stereo_cli.commands.common import progress_bar

    bar = progress_bar("pairs", False, length=3, show_pos=True)
    assert (bar.label, bar.show_eta, bar.show_pos, bar.hidden) == ("pairs", True, True, False)
    assert bar.file is sys.stderr and bar.length == 3
    assert progress_bar("frames", True, iterable=[1, 2]).hidden is True


def test_writing_rectified_views_needs_a_rig(tmp_path):
    """One check for every command: --write-rectified without --rectify is one clear line."""
    from stereo_cli.errors import InputError

    with pytest.raises(InputError, match="--write-rectified writes what --rectify makes"):
        CameraOptions(frame_layout="sbs").camera(str(tmp_path / "views"))
    assert CameraOptions(frame_layout="sbs").camera().frame_layout == "sbs"
    result = CliRunner().invoke(predict_command, ["a.png", "b.png", "--write-rectified",
                                                  str(tmp_path / "views")])
    assert result.exit_code == 1 and "give --rectify CALIB" in result.output, result.output
