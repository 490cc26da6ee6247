"""Timing helpers shared by the benchmark scripts: medians of repeats (the machine is shared and noisy)."""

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


def interleaved(configs: list, repeats: int, budget_s: float = float("inf"), stat=statistics.median) -> list:
    """Median (or ``stat``: ``min`` is steadier on a loaded machine) wall time [s] and result of each
    ``(group, run)`` in ``configs``.

    A warm-up round runs each once, in order: a group (a solver, its runs ordered by tightening rtol) is
    not tightened past a run that took longer than ``budget_s`` (the rest give None), and runs longer than
    ``budget_s / 4`` keep their single time. Then ``repeats`` rounds cycle through all the others, so that a
    change of the machine's load hits every configuration alike."""
    first, over = [], set()
    for group, run in configs:
        if group in over:
            first.append(None)
            continue
        t0 = time.perf_counter()
        out = run()
        t = time.perf_counter() - t0
        first.append((t, out))
        if t > budget_s:
            over.add(group)
    again = [k for k, f in enumerate(first) if f is not None and f[0] <= budget_s / 4]
    times = {k: [] for k in again}
    for _ in range(repeats):
        for k in again:
            t0 = time.perf_counter()
            configs[k][1]()
            times[k].append(time.perf_counter() - t0)
    return [None if f is None else (stat(times[k]) if times.get(k) else f[0], f[1])
            for k, f in enumerate(first)]
