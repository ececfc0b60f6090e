"""Timing helper shared by the benchmark scripts (run as scripts: this folder is on the
path)."""

from __future__ import annotations

import time
from collections.abc import Callable


def repeat_times(fun: Callable[[], object], repeats: int, inner: int = 1) -> list[float]:
    """Seconds per call of ``fun``, one figure per repeat of ``inner`` calls (after one
    warm-up call)."""
    fun()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fun()
        times.append((time.perf_counter() - t0) / inner)
    return times
