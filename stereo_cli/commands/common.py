"""What the commands share: the option groups built from click's options (model, camera,
outputs, each command's own request), and turning errors into one line."""
from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
import time
from pathlib import Path

import click

from stereo_cli.commands.camera_group import camera_options
from stereo_cli.commands.grouping import with_options_as_one
from stereo_cli.colormap import (COLORMAPS, DEFAULT_COLORMAP, ROBUST_PERCENTILE, Colouring,
                                 check_color_range)
from stereo_cli.errors import one_line
from stereo_cli.methods import DEFAULT_METHOD, METHODS
from stereo_cli.methods.options import ModelOptions
from stereo_cli.methods.quality import DEFAULT_QUALITY, QUALITIES
from stereo_cli.runs.options import OutputOptions
from stereo_cli.runs.outputs import USER_ERRORS
from stereo_cli.network.runtimes import RUNTIMES
from stereo_cli.network.session import DEFAULT_PRECISION, PRECISIONS, InputError
from stereo_cli.viewer.layout import DEFAULT_CLOUD_STRIDE
from stereo_cli.viewer.recording import DEFAULT_CONNECT_URL, RecordingTarget

MODEL_OPTION_NAMES = ("method", "quality", "iterations", "model_path", "precision", "runtime",
                      "threads", "max_disp", "lr_check", "max_memory_gb", "min_confidence")


def model_options(command):
    """--method, --quality, --iters, --model, --precision, --runtime, --threads, --max-disp,
    --lr-check, --max-memory and --min-confidence, given to the command as one `model_options`
    (methods.options.ModelOptions)."""
    options = [
        click.option("--method", type=click.Choice(METHODS), default=DEFAULT_METHOD,
                     show_default=True,
                     help="sgbm-fused: OpenCV's SGBM where its left-right check keeps a "
                          "match, the network in its holes; iresnet: the network alone; "
                          "sgbm: OpenCV's SGBM alone (holes filled from the background)."),
        click.option("--quality", type=click.Choice(tuple(QUALITIES)),
                     default=DEFAULT_QUALITY, show_default=True,
                     help="sgbm-fused's setting: fast (" + QUALITIES["fast"].describe() +
                          "), default (" + QUALITIES[DEFAULT_QUALITY].describe() + "), or "
                          "best (for now the default: nothing more accurate was found); the "
                          "README's table has what each scores and takes."),
        click.option("--iters", "iterations", type=click.Choice(["1", "2", "3"]),
                     help="DRS-net refinements (iResNet-i1/i2/i3); default 2, and 1 for "
                          "sgbm-refined (as its refiner was trained)."),
        click.option("--model", "model_path",
                     # dir_okay=None refuses folders as False does: an equivalent mutant
                     type=click.Path(dir_okay=False),  # pragma: no mutate
                     help="An ONNX graph exported by export.onnx_export (default: shipped)."),
        click.option("--precision", type=click.Choice(PRECISIONS), default=DEFAULT_PRECISION,
                     show_default=True,
                     help="Shipped graph to use: float32, or INT8 (quantised convolutions)."),
        click.option("--runtime", type=click.Choice(RUNTIMES), default="auto", show_default=True,
                     help="Engine that runs the graph; auto: OpenVINO where installed and "
                          "there are 8 pairs or more (it compiles per image size, then runs "
                          "faster), else onnxruntime.  Both give the same disparities."),
        click.option("--threads", type=click.IntRange(min=1),
                     help="CPU threads (default: physical cores)."),
        click.option("--max-disp", type=click.FloatRange(min=1),
                     help="Largest disparity expected, px; above the network's range (160) "
                          "the pair is downscaled, run, and the result scaled back."),
        click.option("--lr-check", is_flag=True,
                     help="Match the right view too (twice the time) and refill from the "
                          "background the disparities it does not confirm."),
        click.option("--max-memory", "max_memory_gb", type=click.FloatRange(min=0.25),
                     help="Memory a pair may take, GB; a pair estimated to need more runs "
                          "downscaled (and its result scaled back).  Default: 4, or 3/4 of "
                          "the memory available if that is less."),
        click.option("--min-confidence", type=click.FloatRange(0, 1),
                     help="Make the pixels whose confidence (0..1, see --confidence) is below "
                          "this invalid: 0 in KITTI PNGs, inf in PFM, NaN in NPY, left out "
                          "of --depth and --points."),
    ]
    return with_options_as_one(command, options, MODEL_OPTION_NAMES, "model_options",
                               model_options_from)


COLOUR_OPTION_NAMES = ("colormap", "color_range", "legend")


def checked_color_range(ctx, param, value):
    """--color-range's callback: MIN < MAX, both 0 or more (one usage line otherwise)."""
    if value is None:
        return None
    try:
        return check_color_range(value)
    except InputError as error:
        raise click.BadParameter(str(error).removeprefix("--color-range ")) from None


def colour_option_list() -> list:
    """--colormap, --color-range and --legend as click options."""
    return [
        click.option("--colormap", type=click.Choice(COLORMAPS), default=DEFAULT_COLORMAP,
                     show_default=True,
                     help="The colour image's map: turbo or magma (perceptual), gray, or "
                          "kitti (the KITTI devkit's)."),
        click.option("--color-range", nargs=2, type=float, metavar="MIN MAX",
                     callback=checked_color_range,
                     help="Disparities (px) at the colour map's two ends, the same for every "
                          f"file; default 0 to the {ROBUST_PERCENTILE:g}th percentile of each "
                          "map's valid disparities."),
        click.option("--legend", is_flag=True,
                     help="Add a colour bar with disparity ticks under the colour image "
                          "(and the depth at them, in metres, with a calibration)."),
    ]


def colour_options(command):
    """--colormap, --color-range and --legend, given to the command as one `colouring`
    (colormap.Colouring): for a command that writes colour images but no geometry (kitti)."""
    return with_options_as_one(command, colour_option_list(), COLOUR_OPTION_NAMES, "colouring",
                               lambda given: Colouring(**given))


def model_options_from(given: dict) -> ModelOptions:
    """The model options' values, as click parses them, as one session.ModelOptions."""
    return ModelOptions(
        method=given["method"], quality=given["quality"], model_path=given["model_path"],
        iterations=int(given["iterations"]) if given["iterations"] else None,
        threads=given["threads"], precision=given["precision"], runtime=given["runtime"],
        max_disp=given["max_disp"], lr_check=given["lr_check"],
        max_memory_bytes=gigabytes(given["max_memory_gb"]),
        min_confidence=given["min_confidence"])


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is (as Ctrl-C raises KeyboardInterrupt), so that
    the writers' cleanups run and no temporary file is left."""


def raise_terminated(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def signals_deferred():
    """Ctrl-C and SIGTERM that arrive inside the block take effect at its end, each as its
    handler of before would have taken it (main thread only): for a write and its count,
    which a signal must not fall between."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread receives Python's signals
        return
    caught: list[int] = []
    previous = {number: signal.signal(number, lambda signum, frame: caught.append(signum))
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if caught:
            signal.raise_signal(caught[0])


def friendly_errors(command):
    """Turn the errors a user can cause into click's one-line 'Error: ...' and exit 1;
    Ctrl-C and SIGTERM into one line and exit 130 / 143, with no partial file left."""
    @functools.wraps(command)
    def reporting_errors(**options):  # click hands a command its parameters by name
        return call_reporting_errors(command, **options)
    return reporting_errors


def call_reporting_errors(command, **options):
    """`command(**options)`, a user's error turned into one line (see friendly_errors)."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, raise_terminated) if in_main_thread else None
    try:
        return command(**options)
    except USER_ERRORS as error:
        raise click.ClickException(one_line(error)) from None
    except Terminated:
        click.echo("terminated; no partial file was left", err=True)
        raise SystemExit(128 + signal.SIGTERM) from None
    except KeyboardInterrupt:
        click.echo("interrupted; no partial file was left", err=True)
        raise SystemExit(128 + signal.SIGINT) from None
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def finished_or_kept(sink, interrupted_line):
    """The block writes into `sink` (a video or a bag: finish(), abandon()): finished whole
    when the block ends; on Ctrl-C or SIGTERM finished as far as it got, the line
    `interrupted_line(what sink.finish() returned)` said on stderr and exit 130 / 143;
    abandoned on any other error."""
    try:
        yield
    except KeyboardInterrupt as stop:
        click.echo(interrupted_line(sink.finish()), err=True)
        signal_number = signal.SIGTERM if isinstance(stop, Terminated) else signal.SIGINT
        raise SystemExit(128 + signal_number) from None
    except BaseException:
        sink.abandon()
        raise
    sink.finish()


def progress_bar(label: str, quiet: bool, **options):
    """click's progress bar (with its ETA, click's default) on stderr, as stdout keeps the
    command's results; none with -q.  `options`: the items or `length=`, and click's other
    settings."""
    return click.progressbar(label=label, hidden=quiet, file=sys.stderr, **options)


def counting_bar(label: str, quiet: bool, count: int, done, unit: str):
    """progress_bar over `count` items, beside it `done()` (the items finished) per second
    since it began: '2.4 pairs/s'."""
    started = time.perf_counter()

    def rate(_):
        seconds, finished = time.perf_counter() - started, done()
        return f"{finished / seconds:.1f} {unit}/s" if finished and seconds > 0 else ""

    return progress_bar(label, quiet, length=count, show_pos=True, item_show_func=rate)


def colour_path_for(output: Path) -> Path:
    """Where the colour image of `output` goes by default: OUT_color.png beside it."""
    return output.with_name(output.stem + "_color.png")


def format_for(output: Path, fmt: str | None) -> str:
    """The disparity format of `output`: its suffix (.png, .pfm or .npy), which --format, when
    given, must agree with; --format (else png) for a name without suffix; any other suffix
    is a user error (OpenCV would pick a lossy writer, or none, by it)."""
    suffix = output.suffix.lower().removeprefix(".")
    if not suffix:
        return fmt or "png"
    if suffix not in ("png", "pfm", "npy"):
        raise InputError(f"{output}: a disparity file ends in .png, .pfm or .npy")
    if fmt and fmt != suffix:
        raise InputError(f"{output}: the suffix says {suffix}, --format says {fmt}")
    return suffix


def check_colour_path(path: Path) -> Path:
    """The colour image's path, which must be a .png (8-bit RGB, lossless)."""
    if path.suffix.lower() != ".png":
        raise InputError(f"{path}: the colour image is a .png")
    return path


def output_options(quiet_help: str, write_rectified: bool = True, colour: bool = True):
    """--colormap, --color-range, --legend (unless `colour` is False: a command that writes
    no colour image), --max-depth, --write-rectified (unless `write_rectified` is False),
    --rerun, --rerun-connect, --rerun-stride and -q (`quiet_help` says what it leaves out),
    given to the command as one `outputs` (runs.options.OutputOptions)."""
    colour_names = COLOUR_OPTION_NAMES if colour else ()
    options = [*(colour_option_list() if colour else []),
               click.option("--max-depth", "max_depth_m",
                            type=click.FloatRange(min=0, min_open=True),
                            help="Leave points farther than this (metres) out of the point "
                                 "cloud.")]
    if write_rectified:
        options.append(click.option(
            "--write-rectified", "rectified_dir", type=click.Path(file_okay=False),
            help="With --rectify: also write the rectified views, DIR/NAME_left.png and "
                 "NAME_right.png (the layout `batch` reads)."))
    options += [*recording_option_list(),
                click.option("-q", "--quiet", is_flag=True, help=quiet_help)]
    names = (*colour_names, "max_depth_m", "quiet", *RECORDING_OPTION_NAMES) + \
        (("rectified_dir",) if write_rectified else ())

    def make(given: dict) -> OutputOptions:
        colouring = Colouring(**{name: given.pop(name) for name in colour_names})
        recording = recording_target(*(given.pop(name) for name in RECORDING_OPTION_NAMES))
        return OutputOptions(colouring=colouring, recording=recording, **given)

    def decorate(command):
        return with_options_as_one(command, options, names, "outputs", make)
    return decorate


RECORDING_OPTION_NAMES = ("rerun_path", "rerun_connect", "rerun_stride")


def recording_option_list() -> list:
    """--rerun, --rerun-connect and --rerun-stride as click options."""
    return [
        click.option("--rerun", "rerun_path", type=click.Path(dir_okay=False),
                     help="Also record the run for the Rerun viewer (pip install "
                          "'stereo-disp[viewer]'): OUT.rrd, one step per pair or frame, "
                          "opened with `rerun OUT.rrd`."),
        click.option("--rerun-connect", metavar="[URL]", is_flag=False,
                     flag_value=DEFAULT_CONNECT_URL,
                     help="Stream the recording to a running Rerun viewer instead (default "
                          f"{DEFAULT_CONNECT_URL}); `rerun --serve-web` serves one to a "
                          "browser."),
        click.option("--rerun-stride", type=click.IntRange(min=1),
                     default=DEFAULT_CLOUD_STRIDE, show_default=True,
                     help="The recorded point cloud keeps every Nth row and column (1: all "
                          "of the PLY's points)."),
    ]


def recording_target(path: str | None, connect_url: str | None,
                     stride: int) -> RecordingTarget | None:
    """The recording --rerun or --rerun-connect asks for (None: neither)."""
    if path and connect_url:
        raise click.UsageError("--rerun writes a file, --rerun-connect streams to a viewer: "
                               "give one of them")
    if not path and not connect_url:
        return None
    return RecordingTarget(path, connect_url, stride)


def pair_run_options(quiet_help: str, write_rectified: bool = True, photos: bool = True):
    """The option groups of the commands that run a camera's pairs (predict, batch, video),
    in their --help order: output_options, camera_options (with --views and
    --save-rectification where `photos`), model_options."""
    def decorate(command):
        return output_options(quiet_help, write_rectified)(
            camera_options(model_options(command), photos=photos))
    return decorate


def confidence_path_option(command):
    """--confidence PATH, given to the command as `confidence_path`."""
    return click.option(
        "--confidence", "confidence_path", type=click.Path(dir_okay=False),
        help="Also write the confidence of each pixel (0..1, higher = more reliable): .png "
             "16-bit (value / 65535), .pfm or .npy float32.")(command)


def gigabytes(value: float | None) -> int | None:
    """--max-memory GB -> bytes."""
    return int(value * 2 ** 30) if value else None
