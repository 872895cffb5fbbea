"""Render a training set to disk once (export/data/rendered.py's files), so that training
gets both cores.

    python -m export.data.render DIR --count 20000 --size 256 512 \
        --data synthetic:runs/corpus@3 photos:runs/corpus/photos@1 [--jobs 2]

Scene i is item i of the source mix (deterministic from the seed and i), rendered at --size
without augmentation.  A second run renders only what is missing: the job can be stopped and
resumed at any time.  This module sits above the source parser (export/data/sources.py),
which reads the set back as the source `rendered:DIR`.
"""
from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

from export.data.rendered import rendered_indices, write_scene
from export.data.sources import MixedStereo, parse_source

_mix = None  # the worker process's source mix


def _start_worker(data: list[str], size: tuple[int, int], seed: int) -> None:
    global _mix
    _mix = MixedStereo([parse_source(s) for s in data], size, seed, augment=None)


def _render(job: tuple[str, int]) -> int:
    folder, index = job
    write_scene(Path(folder), index, _mix.sample(index))
    return index


def render_set(folder: str | Path, count: int, size: tuple[int, int], data: list[str],
               seed: int = 0, jobs: int = 1) -> int:
    """Render the scenes 0..count-1 that `folder` lacks; returns how many were rendered."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    record = {"size": list(size), "data": data, "seed": seed}
    info = folder / "rendered.json"
    if info.exists() and json.loads(info.read_text()) != record:
        raise ValueError(f"{folder} holds scenes of another recipe ({info.read_text().strip()})")
    info.write_text(json.dumps(record) + "\n")
    done = set(rendered_indices(folder))
    todo = [(str(folder), i) for i in range(count) if i not in done]
    with Pool(jobs, _start_worker, (data, size, seed)) as pool:
        for finished, _ in enumerate(pool.imap_unordered(_render, todo, chunksize=8), 1):
            if finished % 500 == 0:
                print(f"{finished}/{len(todo)} scenes", flush=True)
    return len(todo)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder")
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--size", type=int, nargs=2, metavar=("H", "W"), default=(256, 512))
    parser.add_argument("--data", nargs="+", default=["synthetic"],
                        help="sources KIND[:PATH][@WEIGHT] as export.train takes them")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1, help="rendering processes")
    args = parser.parse_args(argv)
    try:
        made = render_set(args.folder, args.count, tuple(args.size), args.data, args.seed,
                          args.jobs)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"{made} scenes rendered; {len(rendered_indices(args.folder))} in {args.folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
