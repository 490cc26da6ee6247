"""Peak memory of one run in a fresh process (issue 12 target: N = 4096 with 2001 outputs under 250 MB).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_memory.py                      # N = 4096 and 16384
    PYTHONPATH=. .venv/bin/python benchmarks/bench_memory.py --N 4096 --solvers compiled --points 2001 2
    PYTHONPATH=. .venv/bin/python benchmarks/bench_memory.py --N 16384 --limit 1e10    # past the memory guard
    PYTHONPATH=. .venv/bin/python benchmarks/bench_memory.py --N 4096 --solvers compiled --grid steps

Each case is a new interpreter that imports dynsim, builds ``Simulation`` of the reference scene
(benchmarks/reference.py: rtol 1e-6, 2001 uniform outputs or ``--grid steps``, ledger and events off) with N
segments, runs it on
one path (``solver="compiled"`` or ``"scikit"``) and reads every output (``result[name]`` for
``result.available()``). It reports the peak resident set (``getrusage(RUSAGE_SELF).ru_maxrss``, which only
grows) after each stage, so each figure is the peak up to and including that stage, and the wall time of the
run. The stored rows alone are ``rows x (n + N_RATES) x 8`` bytes (``Solution.y`` and ``Solution.rates``: a
row keeps of IDA's y' only the rates the outputs read, ``dynsim.solve.row_rates``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
N_RATES = 2  # dynsim.solve.N_RATES (not imported: this parent process stays free of dynsim's imports)

CHILD = r"""
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
sys.path.insert(0, "benchmarks")
def peak():  # MB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
N, solver, points, limit, grid = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
import numpy as np
from reference import reference_scene
from dynsim.simulation import Simulation
from dynsim.errors import SceneError
out = {"imports": peak()}
sim = Simulation(reference_scene(N, 1e-6).replace(analysis={"output_points": points, "memory_limit_bytes": limit,
                                                             "output_grid": grid}))
out["simulation"] = peak()
t0 = time.perf_counter()
try:
    res = sim.run(solver=solver)
except SceneError as exc:  # the memory guard refuses the run before allocating
    out["refused"] = str(exc)
    print(json.dumps(out))
    sys.exit(0)
out["run_s"] = time.perf_counter() - t0
out["run"] = peak()
for name in res.available():
    res[name]
out["outputs"] = peak()
out["wall_s"] = time.perf_counter() - t0
out["rows"], out["n"], out["steps"] = len(res.t), sim.system.n, res.stats["steps"]
out["solver"] = res.stats.get("solver", solver)
print(json.dumps(out))
"""


def measure(N: int, solver: str, points: int, limit: float, timeout: float, grid: str = "uniform") -> dict:
    p = subprocess.run([sys.executable, "-c", CHILD, str(N), solver, str(points), str(limit), grid], capture_output=True,
                       text=True, cwd=ROOT,
                       timeout=timeout, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="*", default=[4096, 16384])
    ap.add_argument("--solvers", nargs="*", default=["compiled", "scikit"])
    ap.add_argument("--points", type=int, nargs="*", default=[2001], help="analysis.output_points")
    ap.add_argument("--limit", type=float, default=2**31, help="analysis.memory_limit_bytes [B]")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--grid", default="uniform", choices=("uniform", "steps"),
                    help="analysis.output_grid (the reference scene's is uniform; the step grid holds up to twice "
                         "its rows while it runs, to pick them evenly at the end)")
    a = ap.parse_args()
    print("| N | states | outputs | path | after imports [MB] | after Simulation() [MB] | after run [MB] | after "
          "reading every output [MB] | rows stored (y, rates) [MB] | run [s] | run + outputs [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for N in a.N:
        for points in a.points:
            for solver in a.solvers:
                r = measure(N, solver, points, a.limit, a.timeout, a.grid)
                if "error" in r or "refused" in r:
                    print(f"| {N} | | {points} | {solver} | {r.get('imports', 0):.0f} | {r.get('simulation', 0):.0f} | "
                          f"{r.get('error') or 'refused: ' + r['refused']} | | | | |", flush=True)
                    continue
                stored = r["rows"] * (r["n"] + N_RATES) * 8 / 2**20
                print(f"| {N} | {r['n']} | {points} | {r['solver']} | {r['imports']:.0f} | {r['simulation']:.0f} | "
                      f"{r['run']:.0f} | {r['outputs']:.0f} | {stored:.0f} | {r['run_s']:.2f} | {r['wall_s']:.2f} |",
                      flush=True)


if __name__ == "__main__":
    main()
