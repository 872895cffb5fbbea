"""`stereo-disp eval PRED GT --benchmark 2015|2012|middlebury|sceneflow`."""
from __future__ import annotations

import json

import click

from stereo_cli.commands.common import friendly_errors
from stereo_cli.evaluation.evaluate import BENCHMARKS, evaluate, evaluate_confidence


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
@click.option("--confidence", "confidence_path", type=click.Path(),
              help="The predictions' confidence maps (a folder of NAME_conf.png/.pfm/.npy, "
                   "as batch --confidence writes them, or one file): print their "
                   "sparsification (the error of the most confident share of the pixels) "
                   "and its area against the optimal one.")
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


def sparsification_table(result: dict) -> str:
    """The sparsification curves (ours, optimal) as rows per kept share, then the areas."""
    epe, bad, bad_px = result["epe"], result["bad"], result["bad_px"]
    lines = [f"{'kept %':>6s}  {'EPE':>8s}  {'optimal':>8s}  {f'bad-{bad_px:g} %':>9s}  "
             f"{'optimal':>8s}"]
    for index, share in enumerate(result["shares"]):
        lines.append(f"{100 * share:6.0f}  {epe['curve'][index]:8.3f}  "
                     f"{epe['optimal'][index]:8.3f}  {bad['curve'][index]:9.2f}  "
                     f"{bad['optimal'][index]:8.2f}")
    for label, scores in (("EPE", epe), (f"bad-{bad_px:g}", bad)):
        lines.append(f"AUC {label}: {scores['auc']:.3f} (optimal {scores['optimal_auc']:.3f}, "
                     f"{scores['ratio']:.2f}x)")
    return "\n".join(lines)


def print_scores(pred, gt, benchmark, as_json, errors_dir, confidence_path) -> None:
    """The eval command's work: score PRED against GT, print a table or JSON (with
    --confidence, the sparsification of the predictions by their confidence)."""
    if confidence_path:
        sparse = evaluate_confidence(pred, gt, benchmark, confidence_path)
        if as_json:
            click.echo(json.dumps({"benchmark": benchmark, **sparse}, indent=2,
                                  default=lambda array: array.tolist()))  # the curves
        else:
            click.echo(f"{benchmark}: {sparse['images']} image(s), sparsification by "
                       "confidence")
            click.echo(sparsification_table(sparse))
        return
    result = evaluate(pred, gt, benchmark, errors_dir)
    if as_json:
        click.echo(json.dumps({"benchmark": benchmark, **result}, indent=2))
    else:
        click.echo(f"{benchmark}: {result['images']} image(s)")
        click.echo(table(result))
