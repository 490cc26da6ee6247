"""Probe (item 3): the terminal current's error as the link current and as the rate of charge, at IDA's
lowered rtol and at the user's, on vhb_sine (N = 64, 0.1 s) with the feed resistance varied (feed drops
0.009-0.22). Run from the worktree root."""
import sys, warnings
sys.path.insert(0, "benchmarks"); sys.path.insert(0, ".")
warnings.simplefilter("ignore")
import numpy as np
from bench_work_precision import scene_of
from dynsim.simulation import Simulation
from dynsim.solve import Tolerances
base = scene_of("vhb_sine", 64, 1e-4, ledger=False).replace(analysis={"t_end_s": 0.1})
for Rs in (2e4, 1e5, 2.5e5, 5e5):
    sc0 = base.replace(drive={"series_resistance_ohm": Rs})
    ref = Simulation(sc0.replace(analysis={"rtol": 1e-11})).run()
    late = ref.t >= 0.2 * ref.t[-1]
    amp = 0.5 * np.ptp(ref["current_A"][late])
    line = []
    for rtol in (1e-3, 1e-4, 1e-6):
        sim = Simulation(sc0.replace(analysis={"rtol": rtol}))
        drop = [d for d in sim.plan.decisions if d.what == "terminal current"][0].reason
        res = {}
        for out in ("link", "rate_of_charge"):
            for keep in (False, True):
                s = Simulation(sc0.replace(analysis={"rtol": rtol}))
                s.plan.current_output = out
                if keep: s.tolerances = Tolerances(rtol, s.tolerances.atol)
                r = s.run()
                res[out[:4] + ("+keep" if keep else "")] = (np.max(np.abs(r["current_A"] - ref["current_A"])[late]) / amp, r.stats["residual_evaluations"])
        line.append(f"rtol {rtol:g}: " + ", ".join(f"{k} {e:.2e} ({n})" for k, (e, n) in res.items()))
    print(f"R_s {Rs:g} ({drop})"); print("   " + "\n   ".join(line), flush=True)
