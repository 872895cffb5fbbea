"""The record a batch run keeps of each pair: JSON lines under the output folder.

One file per shard (`manifest.jsonl`, `manifest-3-of-8.jsonl`), one line per pair as soon as
it is done: pair, output, status (written, skipped or failed), seconds, error, and when it
finished.  Lines are appended, so a rerun adds to a shard's file and a killed run keeps what
it finished; the newest line of a pair is its state.  `--retry-failed` reads them all.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from stereo_cli.runs.shards import Shard

STATUSES = ("written", "skipped", "failed")


@dataclass(frozen=True)
class Record:
    pair: str  # the pair's key: its relative output path without extension
    output: str  # the disparity file, relative to the output folder
    status: str  # one of STATUSES
    seconds: float
    error: str | None = None
    finished: float = 0.0  # Unix time; orders the records of one pair across files


def manifest_path(output_dir: str | os.PathLike, shard: Shard | None) -> Path:
    name = "manifest.jsonl" if shard is None else f"manifest-{shard.index}-of-{shard.count}.jsonl"
    return Path(output_dir) / name


def append_record(path: Path, record: Record) -> None:
    """One line, written whole in a single append (concurrent writers do not interleave)."""
    if not record.finished:
        record = Record(**{**asdict(record), "finished": time.time()})
    line = json.dumps(asdict(record), sort_keys=True) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        os.write(descriptor, line.encode("utf-8"))
    finally:
        os.close(descriptor)


def read_records(output_dir: str | os.PathLike) -> list[Record]:
    """Every record of every manifest in `output_dir`, oldest first; a line cut short by a
    killed run, or not ours, is passed over."""
    records = []
    for path in sorted(Path(output_dir).glob("manifest*.jsonl")):
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                fields = json.loads(line)
                record = Record(**fields)
            except (ValueError, TypeError):
                continue
            if record.status in STATUSES:
                records.append(record)
    return sorted(records, key=lambda r: r.finished)


def latest_status(records: list[Record]) -> dict[str, Record]:
    """pair -> its newest record."""
    return {record.pair: record for record in records}  # sorted oldest first: newest wins


def failed_pairs(output_dir: str | os.PathLike) -> set[str]:
    """The pairs whose newest record says failed."""
    return {pair for pair, record in latest_status(read_records(output_dir)).items()
            if record.status == "failed"}
