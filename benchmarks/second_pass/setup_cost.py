"""Probe (item 5): Simulation() of vhb_sine, the first call and then min / median of 30 (three rtols
cycled). Run from the worktree root: .venv/bin/python benchmarks/second_pass/setup_cost.py N"""
import sys, time, statistics
sys.path.insert(0, "benchmarks"); sys.path.insert(0, ".")
from bench_work_precision import scene_of
from dynsim.simulation import Simulation
N = int(sys.argv[1])
scs = [scene_of("vhb_sine", N, r, ledger=False) for r in (1e-3, 1e-4, 1e-5)]
Simulation(scene_of("reference" if False else "vhb_sine", 8, 1e-3, ledger=False))  # imports, numba
t0 = time.perf_counter(); Simulation(scs[0]); first = time.perf_counter() - t0
ts = []
for k in range(30):
    t0 = time.perf_counter(); Simulation(scs[k % 3]); ts.append(time.perf_counter() - t0)
print(f"N={N} first {first*1e3:.2f} ms, then min {min(ts)*1e3:.2f} median {statistics.median(ts)*1e3:.2f} ms")
