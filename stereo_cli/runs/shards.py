"""Splitting a batch over machines: shard K of N, chosen by a stable hash of each pair's key.

A pair's shard depends on its own relative path only, so pairs added to a folder later move
no other pair between shards, and N shards together cover every pair exactly once.  K and N
come from the command line (`3/8`) or from the scheduler that started the process: a SLURM job
array (`slurm`) or a Kubernetes Indexed Job (`k8s/N`: the Job's completions).
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from typing import Mapping

from stereo_cli.errors import InputError

SHARD_HELP = ("Run only shard K of N (1-based) of the pairs, by a stable hash of each pair's "
              "relative path: K/N, 'slurm' (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN, "
              "SLURM_ARRAY_TASK_COUNT) or 'k8s/N' (JOB_COMPLETION_INDEX of an Indexed Job "
              "with N completions).")


@dataclass(frozen=True)
class Shard:
    index: int  # K, 1-based
    count: int  # N

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def holds(self, key: str) -> bool:
        return shard_of(key, self.count) == self.index


def shard_of(key: str, count: int) -> int:
    """The 1-based shard of the pair named `key` among `count`: SHA-1 of its UTF-8 bytes."""
    digest = hashlib.sha1(key.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "big") % count + 1


def checked(index: int, count: int) -> Shard:
    if count < 1 or not 1 <= index <= count:
        raise InputError(f"shard {index}/{count}: K/N needs 1 <= K <= N")
    return Shard(index, count)


def whole_number(text: str | None, what: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        raise InputError(f"--shard: {what} is {text!r}, not a whole number") from None


def parse_shard(text: str, environ: Mapping[str, str] = os.environ) -> Shard:
    """'K/N', 'slurm' or 'k8s/N' -> Shard; one clear InputError for anything else."""
    text = text.strip()
    if text.lower() == "slurm":
        task = whole_number(environ.get("SLURM_ARRAY_TASK_ID"), "SLURM_ARRAY_TASK_ID")
        first = whole_number(environ.get("SLURM_ARRAY_TASK_MIN", "0"), "SLURM_ARRAY_TASK_MIN")
        step = whole_number(environ.get("SLURM_ARRAY_TASK_STEP", "1"), "SLURM_ARRAY_TASK_STEP")
        count = whole_number(environ.get("SLURM_ARRAY_TASK_COUNT"), "SLURM_ARRAY_TASK_COUNT")
        if step < 1 or (task - first) % step:
            raise InputError(f"--shard slurm: task {task} is not on the array's grid "
                             f"(min {first}, step {step})")
        return checked((task - first) // step + 1, count)
    index_text, slash, count_text = text.partition("/")
    if not slash:
        raise InputError(f"--shard {text!r}: give K/N, slurm or k8s/N")
    count = whole_number(count_text, "N")
    if index_text.lower() == "k8s":
        completion = whole_number(environ.get("JOB_COMPLETION_INDEX"), "JOB_COMPLETION_INDEX")
        return checked(completion + 1, count)
    return checked(whole_number(index_text, "K"), count)
