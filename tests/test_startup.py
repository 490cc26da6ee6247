"""Fixed costs a sweep pays (issue 12 item 5): importing dynsim loads none of the heavy libraries; the solver,
the plan and the plots load them when they run (benchmarks/bench_startup.py measures the times)."""

import subprocess
import sys


def test_import_dynsim_loads_no_solver_optimizer_or_plotting_library():
    code = ("import sys, dynsim; heavy = ['scipy.optimize', 'numba', 'sksundae', 'matplotlib', 'pandas', "
            "'dask', 'PySpice']; print([m for m in heavy if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
