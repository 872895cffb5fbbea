"""`stereo-disp batch INPUT -o OUT_DIR`: every pair in a folder tree, one session; a shard
of them (`--shard K/N`), or all of them on a Ray cluster (`--ray`)."""
from __future__ import annotations

import time
from dataclasses import replace
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import click

from stereo_cli.runs.batch import (BatchOutputs, estimate_pair, pairs_to_run, read_pair,
                                   skipped_record, write_pair)
from stereo_cli.cameras import camera_for
from stereo_cli.commands.common import (camera_and_model_options, colour_options, friendly_errors,
                                        progress_bar)
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.errors import InputError
from stereo_cli.io.files import DISPARITY_FORMATS
from stereo_cli.runs.manifest import Record, append_record, manifest_path
from stereo_cli.runs.pairs import find_frames, find_pairs
from stereo_cli.runs.shards import SHARD_HELP, parse_shard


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
@colour_options
@camera_and_model_options()
@click.option("-q", "--quiet", is_flag=True, help="No progress bar; only failures and summary.")
@friendly_errors
def batch_command(**options):
    """Every pair under INPUT: KITTI (image_2/image_3, colored_0/colored_1, image_0/image_1),
    Middlebury scenes (im0/im1), *_left.*/*_right.* files, left/ and right/ folders; with
    --sbs or --top-bottom, every image under INPUT is a frame holding both views.

    OUT_DIR/<relative path>.png (and _color.png) per pair; existing outputs are skipped;
    a bad pair is reported and skipped, and the exit code is 1 if any failed.  Each pair's
    outcome is appended to OUT_DIR/manifest.jsonl (manifest-K-of-N.jsonl for a shard).
    """
    batch_folder(**options)


def batch_folder(input_dir, output_dir, fmt, no_colour, colouring, overwrite, write_depth,
                 write_points, write_confidence, shard_text, retry_failed, ray_address,
                 ray_workers, calib_path, explicit_calibration, max_depth_m, camera_options,
                 rectified_dir, model_options, quiet) -> None:
    """The batch command's work: find the pairs, skip those done, run the rest (here or on
    Ray), append each outcome to the manifest, print the summary; exit 1 if any failed."""
    camera = camera_for(**camera_options)
    if rectified_dir and not camera.rectifier:
        raise InputError("--write-rectified writes what --rectify makes: give --rectify CALIB")
    calibrations = Calibrations(calib_path, explicit_calibration,
                                needed=write_depth or write_points, camera=camera)
    shard = parse_shard(shard_text) if shard_text else None
    outputs = BatchOutputs(Path(output_dir), fmt, not no_colour, write_depth, write_points,
                           max_depth_m, Path(rectified_dir) if rectified_dir else None,
                           write_confidence, colouring)
    if write_confidence:
        model_options = replace(model_options, confidence=True)
    if retry_failed and not any(outputs.folder.glob("manifest*.jsonl")):
        raise InputError(f"{output_dir}: no manifest*.jsonl to take failed pairs from")
    pairs = find_frames(input_dir) if camera.frame_layout else find_pairs(input_dir)
    if not pairs:
        what = "images" if camera.frame_layout else "stereo pairs"
        raise click.ClickException(f"{input_dir}: no {what} found")
    todo, done = pairs_to_run(pairs, outputs, shard, overwrite, retry_failed)
    if ray_address and todo:
        from stereo_cli.runs.distributed import check_ray, run_on_ray
        check_ray(ray_address)
        if model_options.wants_confidence:  # fail here, not on every worker
            model_options.load(pairs=1)
    manifest = manifest_path(outputs.folder, shard)
    for pair in done:
        append_record(manifest, skipped_record(pair, outputs))
    started = time.perf_counter()
    with progress_bar("pairs", quiet, length=len(todo), show_pos=True) as bar:
        if ray_address and todo:
            records = run_on_ray(todo, model_options, outputs, calibrations, camera,
                                 ray_address, ray_workers)
            model = None
        else:
            model = model_options.load(pairs=len(todo)) if todo else None
            records = run_in_process(todo, model, model_options, outputs, calibrations, camera)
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


def run_in_process(todo, model, options, outputs, calibrations, camera):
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
                written = writer.submit(write_pair, pair, images, estimate, outputs)
        except BaseException as stop:
            if written is not None and not isinstance(stop, GeneratorExit):
                yield written.result()  # its files are written: the manifest says so
            raise
        if written is not None:
            yield written.result()
