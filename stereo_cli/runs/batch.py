"""One batch run's work, apart from how it is driven (the `batch` command in one process,
`stereo_cli.runs.distributed` on a Ray cluster): which pairs to run, and one pair from its files to
its outputs and manifest record."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stereo_cli.cameras import Camera
from stereo_cli.colormap import Colouring
from stereo_cli.runs.outputs import (Calibrations, depth_labels, USER_ERRORS, write_geometry,
                                     write_rectified_views)
from stereo_cli.errors import one_line
from stereo_cli.io.files import write_confidence, write_disparity, write_rgb_png
from stereo_cli.io.atomic import leftover_temporaries
from stereo_cli.runs.manifest import Record, failed_pairs
from stereo_cli.runs.pairs import Pair
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.shards import Shard
from stereo_cli.viewer.layout import PairView, disparity_colours
from stereo_cli.viewer.recording import Recording


@dataclass(frozen=True)
class BatchOutputs:
    """What each pair writes under `folder`: <key>.<fmt>, and as asked <key>_color.png,
    <key>_depth.png, <key>.ply and <key>_conf.png; and <key>_left.png / <key>_right.png,
    the rectified views, under `rectified_folder`."""
    folder: Path
    fmt: str = "png"
    colour: bool = True
    depth: bool = False
    points: bool = False
    max_depth_m: float | None = None
    rectified_folder: Path | None = None
    confidence: bool = False
    colouring: Colouring = Colouring()  # the colour images' map, range and legend

    def confidence_path(self, key: str) -> Path:
        return self.folder / f"{key}_conf.png"

    def disparity_path(self, key: str) -> Path:
        return self.folder / f"{key}.{self.fmt}"

    def paths(self, key: str) -> list[Path]:
        """Every file the pair named `key` may write."""
        rectified = [self.rectified_folder / f"{key}_{view}.png" for view in ("left", "right")] \
            if self.rectified_folder else []
        return [self.disparity_path(key), self.folder / f"{key}_color.png",
                self.folder / f"{key}_depth.png", self.folder / f"{key}.ply",
                self.confidence_path(key), *rectified]


def remove_leftovers(pairs: list[Pair], outputs: BatchOutputs) -> None:
    """Delete the temporary files that workers killed in the middle of a write left."""
    for pair in pairs:
        for path in outputs.paths(pair.key):
            for leftover in leftover_temporaries(path):
                leftover.unlink(missing_ok=True)


def pairs_to_run(pairs: list[Pair], outputs: BatchOutputs, shard: Shard | None,
                 overwrite: bool, retry_failed: bool) -> tuple[list[Pair], list[Pair]]:
    """(to run, skipped because their output exists) among this shard's pairs; with
    retry_failed, only the pairs whose newest manifest record under the output folder says
    failed are run."""
    mine = [p for p in pairs if shard is None or shard.holds(p.key)]
    if retry_failed:
        failed = failed_pairs(outputs.folder)
        mine = [p for p in mine if p.key in failed]
    todo = [p for p in mine if overwrite or not outputs.disparity_path(p.key).exists()]
    done = [p for p in mine if p not in todo]
    return todo, done


def read_pair(pair: Pair, camera: Camera = Camera()):
    """(left, right) arrays as `camera` makes them of the pair's files (a frame split, a 3D
    photo read, a raw pair rectified), or the exception that reading raised (reported, not
    fatal)."""
    try:
        return camera.read(pair.left, pair.right)
    except USER_ERRORS as error:
        return error


def pooled_views(pairs: list[Pair], camera: Camera, count: int) -> list:
    """The unrectified views of the first `count` pairs that read (for --rectify auto's one
    estimate of a folder); the pairs that do not read are left to fail when they run."""
    unrectified = replace(camera, rectifier=None)
    views = []
    for pair in pairs:
        if len(views) == count:
            break
        images = read_pair(pair, unrectified)
        if not isinstance(images, Exception):
            views.append(images)
    return views


@dataclass(frozen=True)
class PairEstimate:
    """A pair's estimate, to be written: its disparity, confidence and calibration, or the
    error a user can cause that stopped it; `started` (perf_counter) is when it began, and
    `seconds` how long the method took."""
    started: float
    disparity: object = None
    confidence: object = None
    calibration: object = None
    error: Exception | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class BatchRecording:
    """Where a batch run records its pairs for the viewer (--rerun): the recording, each
    pair's step (its index among all the pairs found, so that shards do not overlap), the
    method as the run describes it, and the colour images' colouring."""
    recording: Recording
    steps: dict[str, int]
    method: str
    colouring: Colouring = Colouring()

    def log(self, pair: Pair, images, estimate: PairEstimate,
            drawn: np.ndarray | None = None) -> None:
        """The pair's step (`drawn`: its colour image, where the run drew one)."""
        disparity = estimate.disparity
        self.recording.log(self.steps[pair.key], PairView(
            pair.key, images[0], disparity, disparity_colours(self.colouring, disparity, drawn),
            self.method, estimate.seconds, estimate.calibration, estimate.confidence))

    def log_failure(self, pair: Pair, message: str) -> None:
        self.recording.log_failure(self.steps[pair.key], pair.key, message)


def estimate_pair(pair: Pair, images, model, options: ModelOptions,
                  calibrations: Calibrations) -> PairEstimate:
    """The method's estimate of one pair (its images from read_pair); a failure a user can
    cause is kept in it, not raised."""
    started = time.perf_counter()
    try:
        if isinstance(images, Exception):
            raise images
        height, width = images[0].shape[:2]
        calibration = calibrations.for_pair(pair.key, width, height)
        disparity, confidence = options.estimate(model, *images)
    except USER_ERRORS as error:
        return PairEstimate(started, error=error)
    return PairEstimate(started, disparity, confidence, calibration,
                        seconds=time.perf_counter() - started)


def write_pair(pair: Pair, images, estimate: PairEstimate, outputs: BatchOutputs,
               recording: BatchRecording | None = None) -> Record:
    """Write one pair's outputs, each file atomically, the disparity last (and record it,
    or its failure, where the run records); its record."""
    target = outputs.disparity_path(pair.key)
    relative = target.relative_to(outputs.folder).as_posix()
    disparity, confidence, calibration = \
        estimate.disparity, estimate.confidence, estimate.calibration
    try:
        if estimate.error is not None:
            raise estimate.error
        target.parent.mkdir(parents=True, exist_ok=True)
        if outputs.confidence:
            write_confidence(outputs.confidence_path(pair.key), confidence)
        drawn = outputs.colouring.image(disparity, depth_labels(calibration, outputs.depth)) \
            if outputs.colour else None
        if drawn is not None:
            write_rgb_png(outputs.folder / f"{pair.key}_color.png", drawn)
        if calibration and (outputs.depth or outputs.points):
            write_geometry(
                disparity, images[0], calibration,
                outputs.folder / f"{pair.key}_depth.png" if outputs.depth else None,
                outputs.folder / f"{pair.key}.ply" if outputs.points else None,
                outputs.max_depth_m, confidence)
        if outputs.rectified_folder:
            write_rectified_views(outputs.rectified_folder, pair.key, *images)
        # last: a pair counts as done (and is skipped by a rerun) once its disparity exists
        write_disparity(target, disparity, outputs.fmt)
    except USER_ERRORS as error:
        if recording:
            recording.log_failure(pair, one_line(error))
        return Record(pair.key, relative, "failed", time.perf_counter() - estimate.started,
                      one_line(error))
    if recording:
        recording.log(pair, images, estimate, drawn)
    return Record(pair.key, relative, "written", time.perf_counter() - estimate.started)


def run_pair(pair: Pair, images, model, options: ModelOptions,
             outputs: BatchOutputs, calibrations: Calibrations) -> Record:
    """Run one pair (its images from read_pair) and write its outputs, each file atomically;
    a failure a user can cause is returned in the record, not raised."""
    return write_pair(pair, images, estimate_pair(pair, images, model, options, calibrations),
                      outputs)


def skipped_record(pair: Pair, outputs: BatchOutputs) -> Record:
    path = outputs.disparity_path(pair.key).relative_to(outputs.folder).as_posix()
    return Record(pair.key, path, "skipped", 0.0)
