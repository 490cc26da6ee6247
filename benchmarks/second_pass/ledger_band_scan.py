"""Probe (item 4): with the ledger on, dense against band storage on vhb_sine at N = 64 over the feed
resistance (the band lets the ledger's Newton iterates lag: steps and Jacobians). Run from the worktree root."""
import sys, time, warnings
sys.path.insert(0, "tests"); sys.path.insert(0, ".")
warnings.simplefilter("ignore")
from dynsim import builtin
from dynsim.simulation import Simulation
for sheet in (1.0, None):
  for R in (10.0, 100.0, 1e3, 1e4, 3e4, 1e5):
    sc = builtin.load("vhb_sine").replace(drive={"series_resistance_ohm": R}, analysis={"t_end_s": 0.05, "segments": 64, "rtol": 1e-5})
    if sheet: sc = sc.replace(electrodes={"sheet_resistance_ohm_per_sq": sheet})
    out = []
    for st in ("dense", "band"):
        sim = Simulation(sc.replace(analysis={"linear_solver": st}))
        t0 = time.perf_counter(); r = sim.run(); w = time.perf_counter() - t0
        out.append(f"{st} {w*1e3:.1f}ms {r.stats['steps']}st {r.stats['jacobian_evaluations']}J")
    d = [x for x in sim.plan.decisions if x.what in ("terminal current", "source energy")]
    print(f"sheet {sheet} R_s {R:g}: " + " | ".join(out) + " || " + "; ".join(x.reason for x in d), flush=True)
