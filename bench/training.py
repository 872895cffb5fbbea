"""Training throughput: steps per second of `export.train` for each data path and precision.

    python -m bench.training --rendered runs/scenes [--corpus runs/corpus] [--steps 60]
                             [--preset eighth] [--threads 2]

Rows: the synthetic world rendered on the fly by one data worker (what training did before
the rendered set; with --corpus also the corpus's world), the rendered set read from disk, and the rendered set with the forward
pass under bfloat16 autocast.  Each row is its own `export.train` process at batch 4, crop
128x320, timed from its CSV log after 10 warm-up steps.  Run it on a quiet machine.
"""
from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WARM_UP = 10


def steps_per_second(log: Path) -> float:
    with open(log, newline="") as handle:
        rows = list(csv.DictReader(handle))
    first, last = rows[WARM_UP - 1], rows[-1]
    steps = int(last["step"]) - int(first["step"])
    return steps / (float(last["wall_seconds"]) - float(first["wall_seconds"]))


def timed_run(data: list[str], extra: list[str], steps: int, preset: str, threads: int) -> float:
    with tempfile.TemporaryDirectory() as folder:
        checkpoint = Path(folder) / "run.pt"
        subprocess.run([sys.executable, "-m", "export.train", "--preset", preset, "--data",
                        *data, "--crop", "128", "320", "--batch", "4", "--steps", str(steps),
                        "--curriculum-steps", "1", "--val-every", str(10 * steps),
                        "--save-minutes", "1000", "--workers", "1", "--threads", str(threads),
                        "--no-progress", "--checkpoint", str(checkpoint), *extra],
                       cwd=ROOT, check=True, capture_output=True)
        return steps_per_second(checkpoint.with_suffix(".csv"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rendered", required=True, help="a folder made by export.data.render")
    parser.add_argument("--corpus", default=None,
                        help="the corpus, for an on-the-fly row of its world")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--preset", default="eighth")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    live = ["synthetic"] + ([f"synthetic:{args.corpus}"] if args.corpus else [])
    rows = [(f"{source} rendered on the fly (1 worker)", [source], []) for source in live]
    rendered = f"rendered:{args.rendered}"
    rows += [(f"{rendered} from disk (1 worker)", [rendered], []),
             (f"{rendered}, bf16 autocast", [rendered], ["--bf16"])]
    print(f"| data ({args.preset}, batch 4, 128x320, {args.threads} threads) | steps/s |")
    print("|---|---|")
    for label, data, extra in rows:
        rate = timed_run(data, extra, args.steps, args.preset, args.threads)
        print(f"| {label} | {rate:.2f} |", flush=True)


if __name__ == "__main__":
    main()
