"""The CLI's own work once everything is imported and compiled: cli.main run twice in one process; the
second call's time is the solve plus the Python around it (plan, outputs, files)."""
import time, io, contextlib, sys
from dynsim import cli
argv = ["run", "vhb_sine", "--no-plots", "--out", "/tmp/probe-startup/o2"]
for k in range(3):
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0
    print(f"cli.main call {k + 1}: {time.perf_counter() - t0:.4f} s")
import cProfile, pstats
pr = cProfile.Profile(); pr.enable()
with contextlib.redirect_stdout(io.StringIO()):
    cli.main(argv)
pr.disable()
pstats.Stats(pr).sort_stats("cumulative").print_stats(25)
