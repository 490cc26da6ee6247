"""Sweep throughput (issue 14): a transient sweep of a short vhb_sine variant through dynsim.sweep with 1 and 2
workers (processes, threads; forked warm workers and spawned ones), against the same simulations in a bare loop.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_sweep.py              # 200 points, once
    PYTHONPATH=. .venv/bin/python benchmarks/bench_sweep.py --points 50

Each point is vhb_sine cut to 20 ms (one period at 50 Hz, 200 outputs, 8 segments) at its own drive
frequency (log-spaced over 20 - 200 Hz). Times include everything a user waits for: building and
validating the points, starting the pool (where the sweep starts one), running, writing each point's files
atomically and the table. The bare loops are the floor: ``Simulation(scene).run()`` alone, and the job
that ``dynsim run`` runs (``jobs.run_scene``, files written atomically) per point. This process is warmed
first (dynsim imported, numba caches loaded), as a forked pool's workers then are; a spawned pool's workers
pay for it themselves. Overhead per point: (time - bare loop) / points, for one worker.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from dynsim import builtin
from dynsim.jobs import run_scene
from dynsim.simulation import Simulation
from dynsim.sweep import local_pool, points, sweep, warm


def base_scene():
    return builtin.load("vhb_sine").replace(analysis={"t_end_s": 0.02, "output_points": 200})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args()
    n = args.points
    grid = {"drive.frequency_Hz": f"log:20:200:{n}"}
    t0 = time.perf_counter()
    warm(("transient",))
    t_warm = time.perf_counter() - t0
    scene = base_scene()
    _, pts = points(scene, grid)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    rows = []

    def measure(name, fn, workers):
        out = tmp / f"run{len(rows)}"
        t = time.perf_counter()
        fn(out)
        dt = time.perf_counter() - t
        rows.append((name, workers, dt))
        print(f"{name}: {dt:.2f} s", flush=True)
        return out

    measure("bare loop: Simulation(scene).run()", lambda out: [Simulation(p.scene).run() for p in pts], 1)

    def job_loop(out):
        out.mkdir()
        for p in pts:
            run_scene(p.scene, out / p.hash)

    measure("bare loop: jobs.run_scene (the job and its files)", job_loop, 1)
    done = measure("dynsim.sweep, 1 worker (this process)", lambda out: sweep(scene, grid, out=out, workers=1), 1)
    t = time.perf_counter()
    again = sweep(scene, grid, out=done, workers=1)
    rows.append(("dynsim.sweep repeated: every point reused", 1, time.perf_counter() - t))
    assert again.ran == 0
    measure("dynsim.sweep, local pool (fork, warm workers)", lambda out: sweep(scene, grid, out=out, workers=2), 2)
    measure("dynsim.sweep, no output directory, local pool", lambda out: sweep(scene, grid, workers=2), 2)

    def threads(out):
        with cf.ThreadPoolExecutor(2) as ex:
            sweep(scene, grid, ex, out=out)

    measure("dynsim.sweep, ThreadPoolExecutor", threads, 2)

    def spawned(out):
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(2, mp_context=ctx, initializer=warm, initargs=(("transient",),)) as ex:
            sweep(scene, grid, ex, out=out)

    measure("dynsim.sweep, spawned pool (each worker imports and warms)", spawned, 2)

    def bare_threads(out):  # the GIL question alone: the solver, no files
        with cf.ThreadPoolExecutor(2) as ex:
            list(ex.map(_run, [p.scene for p in pts]))

    def bare_forked(out):
        with local_pool(2, ("transient",)) as ex:
            list(ex.map(_run, [p.scene for p in pts], chunksize=4))

    measure("bare ThreadPoolExecutor.map of Simulation(scene).run()", bare_threads, 2)
    measure("bare local_pool.map of Simulation(scene).run() (fork, warm)", bare_forked, 2)

    def cold(out):  # what a new user writes: a pool of fresh processes, no warming
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(2, mp_context=ctx) as ex:
            list(ex.map(_run, [p.scene for p in pts]))

    measure("bare ProcessPoolExecutor.map, spawned, cold workers", cold, 2)
    shutil.rmtree(tmp, ignore_errors=True)

    bare = rows[0][2]
    print(f"\n{n} points; this process warmed in {t_warm:.2f} s; {os.cpu_count()} CPUs\n")
    print("| configuration | workers | wall time [s] | points / s | vs bare loop | overhead per point [ms] |")
    print("|---|---|---|---|---|---|")
    for name, w, dt in rows:
        over = (dt - bare) / n * 1e3 if w == 1 else float("nan")
        print(f"| {name} | {w} | {dt:.2f} | {n / dt:.1f} | {bare / dt:.2f} | "
              f"{'' if np.isnan(over) else f'{over:.2f}'} |")


def _run(scene):
    return Simulation(scene).run().t[-1]


if __name__ == "__main__":
    main()
