"""One fresh process: the cumulative cost of each stage of `dynsim run vhb_sine` as dynsim does it today
(cwd /work/wt/merge12). Prints the increments [s]."""
import time
t = [("start", time.perf_counter())]
def mark(w): t.append((w, time.perf_counter()))
import numpy; mark("numpy")
import numba; mark("numba")
import scipy.optimize; mark("scipy.optimize")
import sksundae; mark("sksundae (its own imports)")
import dynsim, dynsim.simulation, dynsim.builtin, dynsim.cli; mark("dynsim's own modules (numba, scipy loaded)")
from dynsim import builtin
from dynsim.simulation import Simulation
sc = builtin.load("vhb_sine"); mark("load scene")
sim = Simulation(sc); mark("Simulation() (plan, pack)")
from dynsim import kernel as K
K.ida_callbacks(); mark("ida_callbacks (numba cache load of 3 cfuncs)")
r = sim.run(); mark("run() (first njit dispatches + solve)")
r2 = sim.run(); mark("second run() (solve only)")
print("; ".join(f"{w} {b - a:.4f}" for (_, a), (w, b) in zip(t, t[1:])), f"| total {t[-1][1] - t[0][1]:.4f}")
