"""Timing helper shared by the benchmark scripts: medians of repeats (the machine is shared and noisy)."""

import statistics
import time


def timed(fn, repeats: int):
    """(median wall time [s] of ``repeats`` calls, the last result)."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out
