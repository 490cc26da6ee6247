"""The compiled IDA path against the scikit-sundae path (issue 12): wall time and time per step.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_direct.py                # N = 64 and 512, 15 rounds
    PYTHONPATH=. .venv/bin/python benchmarks/bench_direct.py --N 64 --rounds 5

Both paths integrate the benchmark scene of bench_transient.py (reference.py: 1500 V + 1000 V at 200 Hz for
50 ms, rtol 1e-6, 2001 outputs, the plan's storage) with the options ``Simulation.run`` uses, and produce the
same trajectory to the bit (checked here before timing). The rounds cycle through both paths, so a change of
the shared machine's load hits both alike; the table gives the minimum of the rounds (stable to a few per
cent where medians drift) and the median. Steps are IDA's own count (IDAGetNumSteps) from the direct path.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from reference import reference_scene  # noqa: E402

from dynsim.ida_direct import available, integrate_direct  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402
from dynsim.solve import integrate  # noqa: E402


def runners(N: int):
    sim = Simulation(reference_scene(N, 1e-6))
    s, p, a = sim.system, sim.plan, sim.scene.analysis
    kw = dict(storage=p.storage, max_order=a.max_order, max_step=a.max_step_s, first_step=p.first_step,
              output_times=np.linspace(0.0, a.t_end_s, a.output_points), event_policy=p.events,
              pull_in_stretch=p.pull_in_stretch)
    return (lambda: integrate(s, a.t_end_s, sim.tolerances, **kw),
            lambda: integrate_direct(s, a.t_end_s, sim.tolerances, **kw), p.storage)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="*", default=[64, 512])
    ap.add_argument("--rounds", type=int, default=15)
    args = ap.parse_args()
    verdict = available()
    if not verdict:
        sys.exit(f"compiled path unavailable: {verdict.reason}")
    print("| N | storage | path | min [ms] | median [ms] | steps | us/step (min) | speed-up (min) |")
    print("|---|---|---|---|---|---|---|---|")
    for N in args.N:
        ref_run, direct_run, storage = runners(N)
        ref, (t, Y, YP, st) = ref_run(), direct_run()  # warm-up, and the two must agree to the bit
        if not (np.array_equal(ref.t, t) and np.array_equal(ref.y, Y) and np.array_equal(ref.yp, YP)):
            sys.exit(f"N = {N}: the two paths disagree")
        steps = st["steps"]
        times: dict[str, list[float]] = {"scikit-sundae": [], "direct": []}
        for _ in range(args.rounds):
            for name, run in (("scikit-sundae", ref_run), ("direct", direct_run)):
                t0 = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t0)
        base = min(times["scikit-sundae"])
        for name, ts in times.items():
            print(f"| {N} | {storage} | {name} | {1e3 * min(ts):.2f} | {1e3 * statistics.median(ts):.2f} | {steps} | "
                  f"{1e6 * min(ts) / steps:.2f} | {base / min(ts):.2f}x |")


if __name__ == "__main__":
    main()
