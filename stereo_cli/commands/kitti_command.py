"""`stereo-disp kitti TESTING_DIR -o submission.zip --benchmark 2015|2012`."""
from __future__ import annotations

from pathlib import Path

import click

from stereo_cli.commands.common import colour_options, friendly_errors, model_options, progress_bar
from stereo_cli.io.files import read_image_rgb, write_rgb_png
from stereo_cli.evaluation.kitti import (check_entries, entry_name, png_bytes, read_submission,
                                         sizes_of, testing_frames, write_submission)


@click.command("kitti")
@click.argument("testing_dir", required=False, type=click.Path())
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="The submission zip to write.")
@click.option("--benchmark", type=click.Choice(["2015", "2012"]), required=True)
@click.option("--check", "check_zip", type=click.Path(dir_okay=False),
              help="Validate this existing zip instead (sizes too, if TESTING_DIR is given).")
@click.option("--previews", "previews_dir", type=click.Path(file_okay=False),
              help="Also write each frame's colour image, DIR/000000_10.png ... (--colormap, "
                   "--color-range, --legend).")
@colour_options
@model_options
@click.option("-q", "--quiet", is_flag=True)
@friendly_errors
def kitti_command(**options):
    """Run every _10 pair of a KITTI testing folder and write the zip the server expects:
    2015: disp_0/000000_10.png ... 000199_10.png; 2012: 000000_10.png ... 000194_10.png at
    the root.  Checked before writing: count, names, sizes, 16-bit grey."""
    kitti_submission(**options)


def kitti_submission(testing_dir, output, benchmark, check_zip, previews_dir, colouring,
                     model_options, quiet) -> None:
    """The kitti command's work: check an existing zip (--check), or run every frame and
    write the checked submission."""
    if check_zip:
        sizes = sizes_of(testing_frames(testing_dir, benchmark)) if testing_dir else None
        check_entries(read_submission(check_zip), benchmark, sizes)
        click.echo(f"{check_zip}: a valid KITTI {benchmark} submission"
                   + ("" if sizes else " (sizes not checked: give TESTING_DIR)"))
        return
    if not testing_dir or not output:
        raise click.UsageError("give TESTING_DIR and -o submission.zip (or --check ZIP)")
    frames = testing_frames(testing_dir, benchmark)
    model = model_options.load(pairs=len(frames))
    entries = {}
    if previews_dir:
        Path(previews_dir).mkdir(parents=True, exist_ok=True)
    with progress_bar("frames", quiet, iterable=frames) as bar:
        for frame in bar:
            disparity = model_options.estimate(model, read_image_rgb(frame.left),
                                               read_image_rgb(frame.right))[0]
            entries[entry_name(frame, benchmark)] = png_bytes(disparity)
            if previews_dir:  # each whole, as the frames go
                write_rgb_png(Path(previews_dir) / frame.name, colouring.image(disparity))
    write_submission(output, entries, benchmark, sizes_of(frames))
    if not quiet:
        size_mb = Path(output).stat().st_size / 1e6
        click.echo(f"{output}: {len(entries)} disparity maps, {size_mb:.1f} MB, checked  "
                   f"[{model.describe()}]")
