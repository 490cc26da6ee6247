"""Probe (RESULTS.md 'Speed at equal error, second pass', item 4): steps / residuals / Jacobians of vhb_sine at
half-bandwidth 1 against K + 2, with the branches' relaxation times moved down to 1e-6 s. Run from the
worktree root: .venv/bin/python benchmarks/second_pass/band_steps.py"""
import sys, warnings
sys.path.insert(0, ".")
warnings.simplefilter("ignore")
from dynsim import builtin
from dynsim.simulation import Simulation
def sc(N, rtol, tau0):
    s = builtin.load("vhb_sine").replace(events={"pull_in": "off", "gent_lock": "off"}, analysis={
        "segments": N, "rtol": rtol, "t_end_s": 0.05, "ledger": False, "output_grid": "uniform", "output_points": 501})
    if tau0 is not None:
        s = s.replace(elastomer={"branches": [{"shear_modulus_Pa": b.shear_modulus_Pa, "lock_Jm": b.lock_Jm,
                      "relaxation_time_s": tau0 * 10**k} for k, b in enumerate(s.elastomer.branches)]})
    return s
for tau0 in (None, 1e-3, 1e-4, 1e-5, 1e-6):
    for N in (160, 512):
        row = []
        for rtol in (1e-4, 1e-6, 1e-8):
            st = {}
            for hb in (1, 5):
                sim = Simulation(sc(N, rtol, tau0)); sim.system.newton_band = hb
                r = sim.run(); st[hb] = (r.stats["steps"], r.stats["residual_evaluations"], r.stats["jacobian_evaluations"])
            row.append(f"rtol {rtol:g}: hb1 {st[1]} hb5 {st[5]} res ratio {st[1][1]/st[5][1]:.2f}")
        print(f"tau0 {tau0} N {N}: " + " | ".join(row), flush=True)
