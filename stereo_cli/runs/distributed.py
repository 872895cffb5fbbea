"""The pairs of a batch on a Ray cluster (`stereo-disp batch ... --ray [ADDRESS]`).

Ray Data streams the pairs through a pool of actors, each holding one StereoModel (loaded
once per worker process) and writing each pair's outputs itself with the atomic writers of
`stereo_cli.io.files`; the driver gets one manifest record back per pair.  The workers must see the
input and output folders at the same paths as the driver (one machine, or a shared file
system).  Needs the `ray` extra: pip install "stereo-disp[ray]".
"""
from __future__ import annotations

import os
import socket
from dataclasses import replace
from pathlib import Path
from typing import Iterator

import numpy as np

from stereo_cli.runs.batch import BatchOutputs, read_pair, remove_leftovers, run_pair
from stereo_cli.cameras import Camera
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.errors import InputError
from stereo_cli.runs.manifest import Record
from stereo_cli.runs.pairs import Pair
from stereo_cli.methods.options import ModelOptions

RECORD_FIELDS = ("pair", "output", "status", "seconds", "error")


class PairWorker:
    """One Ray actor: a model loaded once, then whole pairs, from files to written outputs."""

    def __init__(self, options: ModelOptions, outputs: BatchOutputs,
                 calibrations: Calibrations, camera: Camera, pairs: int):
        self.options, self.outputs, self.calibrations = options, outputs, calibrations
        self.camera = camera
        self.model = options.load(pairs=pairs)

    def __call__(self, batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        records = []
        for left, right, key in zip(batch["left"], batch["right"], batch["key"]):
            pair = Pair(left=Path(str(left)), right=Path(str(right)), key=str(key))
            records.append(run_pair(pair, read_pair(pair, self.camera), self.model,
                                    self.options, self.outputs, self.calibrations))
        columns = {field: [getattr(record, field) for record in records]
                   for field in RECORD_FIELDS}
        columns["error"] = [error or "" for error in columns["error"]]  # one dtype: str
        return {field: np.array(values) for field, values in columns.items()}


def check_ray(address: str, timeout_s: float = 5.0) -> None:
    """Ray installed, and something answering at a cluster address (HOST:PORT or
    ray://HOST:PORT): else one clear error here, instead of Ray's minutes of retries.
    'auto' and 'local' are left to Ray."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise InputError('--ray needs Ray: pip install "stereo-disp[ray]"') from None
    if address in ("auto", "local"):
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--ray {address}: give HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise InputError(f"--ray {address}: no Ray cluster answers there "
                         f"({error.strerror or error})") from None


def quiet_ray() -> None:
    """Ray's own logs off the user's terminal (they stay in /tmp/ray/session_*/logs)."""
    import logging

    import ray.data  # noqa: F401 (configures its loggers on import: quieten them after)

    for name in ("ray", "ray.data"):
        logging.getLogger(name).setLevel(logging.ERROR)


def run_on_ray(todo: list[Pair], options: ModelOptions, outputs: BatchOutputs,
               calibrations: Calibrations, camera: Camera, address: str, workers: int
               ) -> Iterator[Record]:
    """Records of `todo` run by `workers` actors of the cluster at `address` ('local': a
    cluster of this machine started for the run), as they finish.  Each actor takes
    --threads CPU threads (default 1) and asks Ray for as many CPUs.  The caller checks the
    address first (check_ray), before it writes anything."""
    import ray
    threads = options.threads or 1
    options = replace(options, threads=threads)
    started_here = not ray.is_initialized()
    if started_here:
        quiet_ray()
        if address == "local":
            ray.init(num_cpus=max(os.cpu_count() or 1, workers * threads),
                     include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    try:
        context = ray.data.DataContext.get_current()
        context.enable_progress_bars = False
        # None is as falsy as False here: an equivalent mutant
        context.print_on_execution_start = False  # pragma: no mutate
        pairs = ray.data.from_items(
            [{"left": str(p.left), "right": str(p.right), "key": p.key} for p in todo],
            override_num_blocks=len(todo))
        results = pairs.map_batches(
            PairWorker, num_cpus=threads,
            # larger batches write the same outputs (only how pairs spread over the workers
            # changes): an equivalent mutant for every test
            batch_size=1,  # pragma: no mutate
            compute=ray.data.ActorPoolStrategy(size=workers),
            fn_constructor_kwargs=dict(options=options, outputs=outputs,
                                       calibrations=calibrations, camera=camera,
                                       pairs=-(-len(todo) // workers)))
        for row in results.iter_rows():
            yield Record(pair=str(row["pair"]), output=str(row["output"]),
                         status=str(row["status"]), seconds=float(row["seconds"]),
                         error=str(row["error"]) or None)
    except BaseException:  # Ctrl-C, SIGTERM, a worker lost: stop the workers, then tidy up
        if started_here:
            ray.shutdown()
            started_here = False
        remove_leftovers(todo, outputs)
        raise
    finally:
        if started_here:
            ray.shutdown()
