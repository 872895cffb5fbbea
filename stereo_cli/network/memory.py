"""How much memory a pair needs, and the scale at which it fits a budget.

The peak of one inference grows with the pixel count the network runs at: `bench/memory.py`
measures it per engine, and RUN_BYTES_PER_PIXEL lies above the larger of the two
(onnxruntime).  The command also holds the pair at its own size (decoded, as float, the
result scaled back, its colour image): INPUT_BYTES_PER_PIXEL, from the peaks of a 6000x4000
pair run downscaled (docs/experiments.md, "Memory", has the numbers).
"""
from __future__ import annotations

import math

RUN_BYTES_PER_PIXEL = 320  # per pixel the network runs at
INPUT_BYTES_PER_PIXEL = 140  # per pixel of the pair as given
BASE_BYTES = 200 * 2 ** 20  # runtime, graph and Python
DEFAULT_BUDGET_BYTES = 4 * 2 ** 30  # a 24-megapixel pair runs at about 0.3x within it
FREE_SHARE = 0.75  # of what the machine has available, at most


def estimated_bytes(height: int, width: int, scale: float = 1.0) -> int:
    """Peak memory of running a (height, width) pair at `scale`, bytes."""
    pixels = height * width
    return int(BASE_BYTES + INPUT_BYTES_PER_PIXEL * pixels
               + RUN_BYTES_PER_PIXEL * pixels * scale * scale)


def available_bytes() -> int | None:
    """MemAvailable of /proc/meminfo, bytes; None where the system does not say."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def memory_budget(max_memory_bytes: int | None = None) -> int:
    """What a pair may use: --max-memory when given, else the default budget capped at a
    share of what the machine has available now."""
    if max_memory_bytes:
        return max_memory_bytes
    free = available_bytes()
    budget = DEFAULT_BUDGET_BYTES
    return min(budget, int(FREE_SHARE * free)) if free else budget


def scale_to_fit(height: int, width: int, budget_bytes: int) -> float:
    """1, or the largest scale < 1 at which the pair's estimated peak fits budget_bytes;
    0 when even the pair alone does not fit."""
    if estimated_bytes(height, width) <= budget_bytes:
        return 1.0
    usable = budget_bytes - estimated_bytes(height, width, 0.0)
    return math.sqrt(max(usable, 0) / (RUN_BYTES_PER_PIXEL * height * width))
