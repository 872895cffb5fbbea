"""`stereo-disp batch INPUT -o OUT_DIR`: every pair in a folder tree, one session; a shard
of them (`--shard K/N`), or all of them on a Ray cluster (`--ray`)."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import click

from stereo_cli.cameras import AutoRectifier
from stereo_cli.cameras.auto_rectify import MAX_POOLED_PAIRS
from stereo_cli.runs.batch import (BatchOutputs, BatchRecording, estimate_pair, pairs_to_run,
                                   pooled_views, read_pair, skipped_record, write_pair)
from stereo_cli.runs.outputs import rectification_summary, write_saved_rectification
from stereo_cli.commands.common import friendly_errors, pair_run_options, progress_bar
from stereo_cli.commands.grouping import request_group
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.options import CameraOptions, OutputOptions
from stereo_cli.errors import InputError
from stereo_cli.io.files import DISPARITY_FORMATS
from stereo_cli.runs.manifest import Record, append_record, manifest_path
from stereo_cli.runs.pairs import find_frames, find_pairs
from stereo_cli.runs.shards import SHARD_HELP, parse_shard
from stereo_cli.viewer.recording import check_target, recording_for


@dataclass(frozen=True)
class BatchRequest:
    """The batch command's own arguments: the folders, what each pair writes besides the
    disparity, and how the pairs are shared out (a shard, failed pairs again, Ray)."""
    input_dir: str
    output_dir: str
    fmt: str
    no_colour: bool
    overwrite: bool
    write_depth: bool
    write_points: bool
    write_confidence: bool
    shard_text: str | None
    retry_failed: bool
    ray_address: str | None
    ray_workers: int


@click.command("batch")
@click.argument("input_dir", metavar="INPUT", type=click.Path())
@click.option("-o", "--output", "output_dir", type=click.Path(file_okay=False), required=True,
              help="Output folder; the input's relative paths are mirrored under it.")
@click.option("--format", "fmt", type=click.Choice(DISPARITY_FORMATS), default="png",
              show_default=True)
@click.option("--no-color", "no_colour", is_flag=True, help="Skip the *_color.png images.")
@click.option("--overwrite", is_flag=True, help="Redo pairs whose output exists.")
@click.option("--depth", "write_depth", is_flag=True,
              help="Also write depth in metres, <name>_depth.png (16-bit Z*256, 0 = invalid); "
                   "needs a calibration.")
@click.option("--points", "write_points", is_flag=True,
              help="Also write a coloured point cloud, <name>.ply; needs a calibration.")
@click.option("--confidence", "write_confidence", is_flag=True,
              help="Also write each pixel's confidence, <name>_conf.png (16-bit, value / "
                   "65535 = 0..1, higher = more reliable).")
@click.option("--shard", "shard_text", metavar="K/N", envvar="STEREO_DISP_SHARD",
              help=SHARD_HELP + "  Also from $STEREO_DISP_SHARD.")
@click.option("--retry-failed", is_flag=True,
              help="Run only the pairs that the manifests under OUT_DIR (manifest*.jsonl) "
                   "record as failed.")
@click.option("--ray", "ray_address", metavar="[ADDRESS]", is_flag=False, flag_value="local",
              help="Run the pairs on Ray workers (pip install stereo-disp[ray]): alone, a "
                   "local cluster; with ADDRESS (e.g. ray://head:10001, auto), that cluster, "
                   "whose workers must see INPUT and OUT_DIR at the same paths.")
@click.option("--ray-workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Model replicas (one per worker process) with --ray.")
@pair_run_options(quiet_help="No progress bar; only failures and summary.")
@friendly_errors
@request_group(BatchRequest)
def batch_command(request: BatchRequest, camera: CameraOptions, outputs: OutputOptions,
                  model_options: ModelOptions):
    """Every pair under INPUT: KITTI (image_2/image_3, colored_0/colored_1, image_0/image_1),
    Middlebury scenes (im0/im1), *_left.*/*_right.* files, left/ and right/ folders; with
    --sbs or --top-bottom, every image under INPUT is a frame holding both views.

    OUT_DIR/<relative path>.png (and _color.png) per pair; existing outputs are skipped;
    a bad pair is reported and skipped, and the exit code is 1 if any failed.  Each pair's
    outcome is appended to OUT_DIR/manifest.jsonl (manifest-K-of-N.jsonl for a shard).
    """
    batch_folder(request, camera, outputs, model_options)


def batch_folder(request: BatchRequest, camera_options: CameraOptions,
                 output_options: OutputOptions, model_options: ModelOptions) -> None:
    """The batch command's work: find the pairs, skip those done, run the rest (here or on
    Ray), append each outcome to the manifest, print the summary; exit 1 if any failed."""
    input_dir, ray_address, ray_workers = request.input_dir, request.ray_address, \
        request.ray_workers
    camera = camera_options.camera(output_options.rectified_dir)
    calibrations = camera_options.calibrations(
        camera, needed=request.write_depth or request.write_points)
    shard = parse_shard(request.shard_text) if request.shard_text else None
    target = output_options.recording.for_shard(shard) if output_options.recording else None
    check_target(target)
    outputs = batch_outputs(request, output_options)
    if request.write_confidence:
        model_options = replace(model_options, confidence=True)
    if request.retry_failed and not any(outputs.folder.glob("manifest*.jsonl")):
        raise InputError(f"{request.output_dir}: no manifest*.jsonl to take failed pairs from")
    pairs = find_frames(input_dir) if camera.frame_layout else find_pairs(input_dir)
    if not pairs:
        what = "images" if camera.frame_layout else "stereo pairs"
        raise click.ClickException(f"{input_dir}: no {what} found")
    todo, done = pairs_to_run(pairs, outputs, shard, request.overwrite, request.retry_failed)
    if todo and isinstance(camera.rectifier, AutoRectifier) and \
            camera.rectifier.rectification is None:
        estimate_one_rectification(pairs, camera, camera_options.save_rectification_path)
    if ray_address and output_options.recording:
        raise InputError("--rerun records in this process: leave out --ray (--shard K/N "
                         "records each shard to a file of its own)")
    if ray_address and todo:
        from stereo_cli.runs.distributed import check_ray, run_on_ray
        check_ray(ray_address)
        if model_options.wants_confidence:  # fail here, not on every worker
            model_options.load(pairs=1)
    manifest = manifest_path(outputs.folder, shard)
    for pair in done:
        append_record(manifest, skipped_record(pair, outputs))
    started = time.perf_counter()
    with recording_for(target, outputs.max_depth_m) as recording, \
            progress_bar("pairs", output_options.quiet, length=len(todo), show_pos=True) as bar:
        if ray_address and todo:
            records = run_on_ray(todo, model_options, outputs, calibrations, camera,
                                 ray_address, ray_workers)
            model = None
        else:
            model = model_options.load(pairs=len(todo)) if todo else None
            recorder = BatchRecording(recording, {pair.key: index for index, pair in
                                                  enumerate(pairs)}, model.describe(),
                                      outputs.colouring) if recording and model else None
            records = run_in_process(todo, model, model_options, outputs, calibrations, camera,
                                     recorder)
        failures: list[Record] = []
        for record in records:
            append_record(manifest, record)
            if record.status == "failed":
                failures.append(record)
            bar.update(1)
    seconds = time.perf_counter() - started
    written = len(todo) - len(failures)
    rate = f", {written / seconds:.2f} pairs/s" if written and seconds > 0 else ""
    for record in failures:
        click.echo(f"failed {record.pair}: {record.error}", err=True)
    mine = f"{len(todo) + len(done)} of {len(pairs)} pairs (shard {shard})" if shard \
        else f"{len(pairs)} pairs"
    engine = f"  [{model.describe()}]" if model else \
        (f"  [Ray, {ray_workers} workers]" if ray_address and todo else "")
    click.echo(f"{mine}: {written} written, {len(done)} skipped (output exists), "
               f"{len(failures)} failed{rate}{engine}")
    if failures:
        raise SystemExit(1)


def estimate_one_rectification(pairs, camera, saved_path: str | None) -> None:
    """--rectify auto on a folder: one rectification from the pooled matches of its first
    MAX_POOLED_PAIRS pairs (of all of them, so that every shard estimates the same), saved
    where --save-rectification says, and its summary printed (part of the run's summary,
    so also with -q)."""
    views = pooled_views(pairs, camera, MAX_POOLED_PAIRS)
    if not views:
        raise InputError("--rectify auto: none of the pairs could be read to estimate it from")
    camera.rectifier.prepare(views)
    write_saved_rectification(saved_path, camera)
    click.echo(rectification_summary(camera))


def batch_outputs(request: BatchRequest, outputs: OutputOptions) -> BatchOutputs:
    """What each pair writes, from the command's own flags and the shared output options."""
    rectified = Path(outputs.rectified_dir) if outputs.rectified_dir else None
    return BatchOutputs(Path(request.output_dir), request.fmt, not request.no_colour,
                        request.write_depth, request.write_points, outputs.max_depth_m,
                        rectified, request.write_confidence, outputs.colouring)


def run_in_process(todo, model, options, outputs, calibrations, camera, recording=None):
    """Records of the pairs run one after another in this process, in order: the next pair
    read (and made a rectified pair by `camera`) while one runs, and each pair's files
    written while the next one runs.  Interrupted (Ctrl-C, SIGTERM), the pair being written
    is finished and recorded first."""
    # one pair is read ahead and one written behind at a time, whatever the pools' sizes
    with ThreadPoolExecutor(max_workers=1) as reader, \
            ThreadPoolExecutor(max_workers=1) as writer:  # pragma: no mutate
        pending = reader.submit(read_pair, todo[0], camera) if todo else None
        written = None
        try:
            for index, pair in enumerate(todo):
                images = pending.result()
                if index + 1 < len(todo):
                    pending = reader.submit(read_pair, todo[index + 1], camera)
                estimate = estimate_pair(pair, images, model, options, calibrations)
                if written is not None:
                    record, written = written.result(), None
                    yield record
                written = writer.submit(write_pair, pair, images, estimate, outputs, recording)
        except BaseException as stop:
            if written is not None and not isinstance(stop, GeneratorExit):
                yield written.result()  # its files are written: the manifest says so
            raise
        if written is not None:
            yield written.result()
