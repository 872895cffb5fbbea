"""`stereo-disp eval PRED GT --benchmark 2015|2012|middlebury|sceneflow`."""
from __future__ import annotations

import json

import click

from stereo_cli.commands.common import friendly_errors
from stereo_cli.evaluate import BENCHMARKS, evaluate


def table(result: dict) -> str:
    """Metrics as rows (noc / all) and columns."""
    regions = [r for r in ("noc", "all") if r in result]
    keys = list(result[regions[0]])
    lines = ["region  " + "  ".join(f"{k:>10s}" for k in keys)]
    for region in regions:
        lines.append(f"{region:6s}  " + "  ".join(f"{result[region][k]:10.3f}" for k in keys))
    return "\n".join(lines)


@click.command("eval")
@click.argument("pred", type=click.Path())
@click.argument("gt", type=click.Path())
@click.option("--benchmark", type=click.Choice(BENCHMARKS), required=True)
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@click.option("--errors", "errors_dir", type=click.Path(file_okay=False),
              help="Write devkit-style error images into this folder.")
@friendly_errors
def eval_command(**options):
    """Score predictions PRED against ground truth GT exactly as the devkits do.

    \b
    2015: GT = KITTI 2015 training folder (disp_occ_0, disp_noc_0, obj_map); D1 bg/fg/all
          in % with counts summed over images, estimate background-interpolated first.
    2012: GT = KITTI 2012 training folder (disp_occ, disp_noc); Out 2-5 px and Avg, per
          image then averaged.
    middlebury: GT = disp0GT.pfm or a folder of scenes; bad 0.5/1/2/4, avgerr, rms, A50-A99.
    sceneflow: GT = a .pfm or a folder of them; EPE and >1/3/5 px.
    PRED: the matching file, or a folder (KITTI: NAME.png or disp_0/NAME.png, or a zip).
    """
    print_scores(**options)


def print_scores(pred, gt, benchmark, as_json, errors_dir) -> None:
    """The eval command's work: score PRED against GT, print a table or JSON."""
    result = evaluate(pred, gt, benchmark, errors_dir)
    if as_json:
        click.echo(json.dumps({"benchmark": benchmark, **result}, indent=2))
    else:
        click.echo(f"{benchmark}: {result['images']} image(s)")
        click.echo(table(result))
