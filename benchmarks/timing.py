"""Timing helpers shared by the micro-benchmarks."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_time(fn: Callable[[], object], repeat: int = 200, warmup: int = 10) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` calls, after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def format_row(name: str, seconds: float, target: float | None = None) -> str:
    """One aligned table row: name, median in microseconds, and the target if any."""
    mark = "" if target is None else ("  ok" if seconds <= target else "  MISSED")
    tgt = "" if target is None else f"   target <= {target * 1e6:9.1f} us"
    return f"| {name:<52} | {seconds * 1e6:10.2f} us |{tgt}{mark}"
