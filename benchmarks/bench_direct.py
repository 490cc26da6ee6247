"""The compiled IDA path against the scikit-sundae path (issue 12): wall time and time per step.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_direct.py                # N = 64 and 512, 15 rounds
    PYTHONPATH=. .venv/bin/python benchmarks/bench_direct.py --N 64 --rounds 5

Both paths integrate the benchmark scene of bench_transient.py (reference.py: 1500 V + 1000 V at 200 Hz for
50 ms, rtol 1e-6, 2001 outputs, the plan's storage) through ``Simulation.run(solver=...)``: once on its
uniform output grid (IDA's interpolation at 2001 times) and once on IDA's own steps thinned to 2001 rows
(``analysis.output_grid = "steps"``), and once with the ledger. The two paths give the same Solution to the
bit (checked here before timing). The rounds cycle through both paths, so a change of the shared machine's
load hits both alike; the table gives the minimum of the rounds (stable to a few per cent where medians
drift) and the median. Steps are IDA's own count.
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

from dynsim.ida_direct import available  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402

CASES = {"uniform": {}, "steps": {"analysis": {"output_grid": "steps"}}, "ledger": {"analysis": {"ledger": True}}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="*", default=[64, 512])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    args = ap.parse_args()
    verdict = available()
    if not verdict:
        sys.exit(f"compiled path unavailable: {verdict.reason}")
    print("| N | rows | storage | path | min [ms] | median [ms] | steps | us/step (min) | speed-up (min) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for N in args.N:
        for case in args.cases:
            sim = Simulation(reference_scene(N, 1e-6).replace(**CASES[case]))
            ref, direct = sim.run(solver="scikit"), sim.run(solver="compiled")  # warm-up; the same to the bit
            a, b = ref.solution, direct.solution
            if not (np.array_equal(a.t, b.t) and np.array_equal(a.y, b.y) and np.array_equal(a.rates, b.rates)):
                sys.exit(f"N = {N}, {case}: the two paths disagree")
            steps = direct.stats["steps"]
            times: dict[str, list[float]] = {"scikit": [], "compiled": []}
            for _ in range(args.rounds):
                for name in times:
                    t0 = time.perf_counter()
                    sim.run(solver=name)
                    times[name].append(time.perf_counter() - t0)
            base = min(times["scikit"])
            for name, ts in times.items():
                print(f"| {N} | {case} | {sim.plan.storage} | {name} | {1e3 * min(ts):.2f} | "
                      f"{1e3 * statistics.median(ts):.2f} | {steps} | {1e6 * min(ts) / steps:.2f} | "
                      f"{base / min(ts):.2f}x |", flush=True)


if __name__ == "__main__":
    main()
