"""dynsim's own import cost, with a stand-in numba (stubnumba/ first on sys.path): what `dynsim run` imports
before it solves, minus numba. Prints increments [s] and the heavy third-party packages loaded."""
import time, sys
t = [("start", time.perf_counter())]
def mark(w): t.append((w, time.perf_counter()))
import numpy; mark("numpy")
import llvmlite.ir; mark("llvmlite.ir (ida_direct imports it)")
import dynsim; mark("import dynsim")
import dynsim.cli, dynsim.jobs, dynsim.simulation, dynsim.builtin; mark("dynsim.cli, jobs, simulation")
import dynsim.analysis.crosscheck; mark("dynsim.analysis.crosscheck (cli._guarded imports it)")
import dynsim.ida_direct, dynsim.result, dynsim.report; mark("ida_direct, result, report")
print("; ".join(f"{w} {b - a:.4f}" for (_, a), (w, b) in zip(t, t[1:])), f"| total {t[-1][1] - t[0][1]:.4f}")
tops = sorted({m.split(".")[0] for m in sys.modules} & {"scipy", "pandas", "matplotlib", "numba", "sksundae", "cffi", "dask", "PySpice", "llvmlite", "tomllib", "tomli"})
print("loaded:", tops, "numba is", sys.modules["numba"].__file__)
