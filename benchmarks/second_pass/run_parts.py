"""Probe: the parts of a vhb_sine run (Simulation(), run with 2001 and with 2 rows, reading stretch and
current), min of 8: .venv/bin/python benchmarks/second_pass/run_parts.py TREE N default|off"""
import sys, time, warnings
sys.path.insert(0, sys.argv[1] + "/benchmarks"); sys.path.insert(0, sys.argv[1])
warnings.simplefilter("ignore")
import numpy as np
from bench_work_precision import scene_of
from dynsim.simulation import Simulation
N = int(sys.argv[2]); led = None if sys.argv[3] == "default" else False
sc = scene_of("vhb_sine", N, 1e-5, ledger=led)
sim = Simulation(sc)
best = {}
for k in range(8):
    t0 = time.perf_counter(); s2 = Simulation(sc); t1 = time.perf_counter()
    r = sim.run(); t2 = time.perf_counter()
    x = r["stretch"]; t3 = time.perf_counter(); i = r["current_A"]; t4 = time.perf_counter()
    r2 = sim.run(output_times=np.array([0.0, sc.analysis.t_end_s])); t5 = time.perf_counter()
    for key, v in (("Simulation()", t1 - t0), ("run 2001 rows", t2 - t1), ("stretch", t3 - t2), ("current", t4 - t3), ("run 2 rows", t5 - t4)):
        best[key] = min(best.get(key, 1e9), v)
print(sys.argv[1], N, sys.argv[3], r.stats["steps"], {k: f"{v*1e3:.2f} ms" for k, v in best.items()})
