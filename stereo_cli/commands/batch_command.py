"""`stereo-disp batch INPUT -o OUT_DIR`: every pair in a folder tree, one session."""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import click

from stereo_cli.colormap import disparity_to_colour
from stereo_cli.commands.common import (USER_ERRORS, Calibrations, calibration_options,
                                        friendly_errors, gigabytes, load_model, model_options,
                                        one_line, write_geometry)
from stereo_cli.io import DISPARITY_FORMATS, read_image_rgb, write_disparity, write_rgb_png
from stereo_cli.pairs import Pair, find_pairs


def read_pair(pair: Pair):
    """(left, right) arrays, or the exception that reading raised (reported, not fatal)."""
    try:
        return read_image_rgb(pair.left), read_image_rgb(pair.right)
    except USER_ERRORS as error:
        return error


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
@calibration_options
@model_options
@click.option("-q", "--quiet", is_flag=True, help="No progress bar; only failures and summary.")
@friendly_errors
def batch_command(input_dir, output_dir, fmt, no_colour, overwrite, write_depth, write_points,
                  calib_path, focal_px, baseline_m, doffs_px, cx_px, cy_px, max_depth_m,
                  iterations, model_path, precision, runtime, threads, max_disp, lr_check,
                  max_memory_gb, quiet):
    """Every pair under INPUT: KITTI (image_2/image_3, colored_0/colored_1, image_0/image_1),
    Middlebury scenes (im0/im1), *_left.*/*_right.* files, left/ and right/ folders.

    OUT_DIR/<relative path>.png (and _color.png) per pair; existing outputs are skipped;
    a bad pair is reported and skipped, and the exit code is 1 if any failed.
    """
    calibrations = Calibrations(calib_path, dict(
        focal_px=focal_px, baseline_m=baseline_m, doffs_px=doffs_px, cx_px=cx_px, cy_px=cy_px),
        needed=write_depth or write_points)
    pairs = find_pairs(input_dir)
    if not pairs:
        raise click.ClickException(f"{input_dir}: no stereo pairs found")
    output_dir = Path(output_dir)
    todo = [p for p in pairs if overwrite or not (output_dir / f"{p.key}.{fmt}").exists()]
    skipped = len(pairs) - len(todo)
    model = load_model(model_path, iterations, threads, precision, runtime,
                       pairs=len(todo)) if todo else None
    failures: list[tuple[str, str]] = []
    started = time.perf_counter()
    with ThreadPoolExecutor(max_workers=1) as reader, click.progressbar(
            length=len(todo), label="pairs", show_eta=True, show_pos=True,
            hidden=quiet, file=click.get_text_stream("stderr")) as bar:
        pending = reader.submit(read_pair, todo[0]) if todo else None
        for index, pair in enumerate(todo):
            images = pending.result()
            if index + 1 < len(todo):  # read the next pair while this one runs
                pending = reader.submit(read_pair, todo[index + 1])
            try:
                if isinstance(images, Exception):
                    raise images
                height, width = images[0].shape[:2]
                calibration = calibrations.for_pair(pair.key, width, height)
                disparity = model.predict(*images, max_disp, lr_check,
                                          gigabytes(max_memory_gb))
                target = output_dir / f"{pair.key}.{fmt}"
                target.parent.mkdir(parents=True, exist_ok=True)
                write_disparity(target, disparity, fmt)
                if not no_colour:
                    write_rgb_png(output_dir / f"{pair.key}_color.png",
                                  disparity_to_colour(disparity))
                if calibration and (write_depth or write_points):
                    write_geometry(
                        disparity, images[0], calibration,
                        output_dir / f"{pair.key}_depth.png" if write_depth else None,
                        output_dir / f"{pair.key}.ply" if write_points else None, max_depth_m)
            except USER_ERRORS as error:
                failures.append((pair.key, one_line(error)))
            bar.update(1)
    seconds = time.perf_counter() - started
    done = len(todo) - len(failures)
    rate = f", {done / seconds:.2f} pairs/s" if done and seconds > 0 else ""
    for key, reason in failures:
        click.echo(f"failed {key}: {reason}", err=True)
    click.echo(f"{len(pairs)} pairs: {done} written, {skipped} skipped (output exists), "
               f"{len(failures)} failed{rate}" + (f"  [{model.describe()}]" if model else ""))
    if failures:
        raise SystemExit(1)
