"""Probe (item 4): dense against tridiagonal band storage, time (min of 5) and steps, vhb_sine (ledger on
and off) and the reference scene at N = 16-128; errors at N = 64. Run from the worktree root."""
import sys, time, warnings
sys.path.insert(0, "benchmarks"); sys.path.insert(0, ".")
warnings.simplefilter("ignore")
import numpy as np
from bench_work_precision import scene_of, Case, Reference, errors
from dynsim.simulation import Simulation
for name in ("vhb_sine", "reference"):
  for N in (16, 32, 64, 128):
    for led in (None, False):
        case = Case(name, N, ledger=led)
        ref = Reference(case) if N == 64 else None
        line = []
        for rtol in (1e-3, 1e-5, 1e-7):
            res = {}
            for st in ("dense", "band"):
                sim = Simulation(scene_of(name, N, rtol, ledger=led).replace(analysis={"linear_solver": st}))
                b = 1e9
                for _ in range(5):
                    t0 = time.perf_counter(); r = sim.run(); o = {"stretch": r["stretch"], "current_A": r["current_A"]}; b = min(b, time.perf_counter() - t0)
                e = errors(r.t, o, ref) if ref else (0, 0)
                res[st] = (b, r.stats["steps"], e)
            line.append(f"rtol {rtol:g}: dense {res['dense'][0]*1e3:.1f}ms/{res['dense'][1]} band {res['band'][0]*1e3:.1f}ms/{res['band'][1]} ({res['dense'][0]/res['band'][0]:.2f}x)" + (f" err d {res['dense'][2][0]:.1e},{res['dense'][2][1]:.1e} b {res['band'][2][0]:.1e},{res['band'][2][1]:.1e}" if ref else ""))
        print(name, N, "ledger", "on" if led is None and name == "vhb_sine" else "off", sim.system.n, " | ".join(line), flush=True)
