"""Fixed costs a sweep pays (issue 12 item 5): fresh-process start-up and reading every output.

Each case runs in a fresh Python process (numba's cache already warm: one warm-up round per tree first), in
interleaved rounds (every case of every tree once per round, so that a change of the shared machine's load
hits them alike); the table gives the median wall time of the process, measured from outside:

- ``python -c pass``: the interpreter alone, for reference;
- ``import dynsim``;
- ``first run``: ``import dynsim`` and the first ``Simulation(builtin.load("vhb_sine")).run()`` (the compiled
  IDA path, :mod:`dynsim.ida_direct`, is Simulation.run's default);
- ``dynsim run vhb_sine --no-plots``: the CLI, summary and CSV written.

The children may write Python's bytecode cache (``PYTHONDONTWRITEBYTECODE`` is dropped from their
environment), as an installed package has its ``.pyc`` files (pip writes them at install time); the warm-up
round writes them for each tree. Without them every process compiles dynsim's ~40 modules from source (about
0.16 s on this machine), which no installed dynsim pays.

``--outputs`` also times ``result[name]`` over every output of a fresh :class:`~dynsim.result.TransientResult`
of an N = 4096 run (vhb_sine, one drive period, 2001 uniform output rows), in one process per tree.

``--tree DIR`` (repeatable) runs the cases against the dynsim of each checkout (imported from ``DIR``), side by
side: ``--tree /tmp/before --tree .`` compares a commit with this tree. Default: this tree.

    python benchmarks/bench_startup.py --tree /tmp/startup/before --tree . --rounds 9 --outputs
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

FIRST_RUN = ("import dynsim\nfrom dynsim import builtin\nfrom dynsim.simulation import Simulation\n"
             "Simulation(builtin.load('vhb_sine')).run()\n")

#: One process per tree: the median time [s] of reading every output of a fresh result, over repeats.
OUTPUTS = """
import json, statistics, sys, time, warnings
warnings.simplefilter("ignore")  # the plan's fidelity warning at N = 4096 is not what is timed
from dynsim import builtin
from dynsim.simulation import Simulation
from dynsim.result import TransientResult
scene = builtin.load("vhb_sine").replace(analysis={"segments": 4096, "t_end_s": 0.02, "output_grid": "uniform",
                                                   "output_points": 2001})
res = Simulation(scene).run()
times = []
for _ in range(int(sys.argv[1])):
    fresh = TransientResult(res.system, res.solution, res.plan)
    t0 = time.perf_counter()
    for name in fresh.available():
        fresh[name]
    times.append(time.perf_counter() - t0)
print(json.dumps({"median_s": statistics.median(times), "outputs": len(fresh.available()),
                  "rows": len(res.t), "segments": res.system.N}))
"""


def cases(out_dir: str) -> dict[str, list[str]]:
    py = sys.executable
    return {
        "python -c pass": [py, "-c", "pass"],
        "import dynsim": [py, "-c", "import dynsim"],
        "first run (import + vhb_sine)": [py, "-c", FIRST_RUN],
        "dynsim run vhb_sine --no-plots": [py, "-m", "dynsim.cli", "run", "vhb_sine", "--no-plots", "--out", out_dir],
    }


def _env(tree: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)  # this checkout's dynsim before the installed one
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # .pyc files, as installed (the module docstring)
    return env


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _wall(cmd: list[str], tree: Path) -> tuple[float, float]:
    """(wall time, CPU time) [s] of one process: the CPU time is less sensitive to the other users' load."""
    c0, t0 = _cpu(), time.perf_counter()
    p = subprocess.run(cmd, cwd=tree, env=_env(tree), capture_output=True, text=True)
    dt, dc = time.perf_counter() - t0, _cpu() - c0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed in {tree}:\n{p.stderr[-2000:]}")
    return dt, dc


def startup(trees: list[Path], rounds: int) -> dict:
    """Median (wall, CPU) time [s] of each case in each tree over ``rounds`` interleaved rounds."""
    with tempfile.TemporaryDirectory() as tmp:
        table = cases(str(Path(tmp) / "out"))
        for tree in trees:  # warm-up: numba's cache of each tree, the OS's file cache
            for cmd in table.values():
                _wall(cmd, tree)
        times = {(c, str(t)): [] for c in table for t in trees}
        for _ in range(rounds):
            for c, cmd in table.items():
                for tree in trees:
                    times[(c, str(tree))].append(_wall(cmd, tree))
    return {f"{c} | {t}": [statistics.median(x[0] for x in v), statistics.median(x[1] for x in v)]
            for (c, t), v in times.items()}


def outputs(trees: list[Path], repeats: int) -> dict:
    res = {}
    for tree in trees:
        p = subprocess.run([sys.executable, "-c", OUTPUTS, str(repeats)], cwd=tree, env=_env(tree),
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"outputs benchmark failed in {tree}:\n{p.stderr[-2000:]}")
        res[str(tree)] = json.loads(p.stdout.strip().splitlines()[-1])
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", type=Path, help="a dynsim checkout (repeatable; default: this one)")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of fresh processes")
    ap.add_argument("--outputs", action="store_true", help="also time result[name] over all outputs at N = 4096")
    ap.add_argument("--output-repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, help="write the numbers here too")
    args = ap.parse_args()
    trees = [t.resolve() for t in (args.tree or [HERE])]
    names = {str(t): f"tree {k}" for k, t in enumerate(trees)}
    for t in trees:
        print(f"{names[str(t)]}: {t}")
    result = {"startup_s": startup(trees, args.rounds)}
    print(f"\nfresh processes, median of {args.rounds} interleaved rounds: wall (CPU) [s]")
    print("| case | " + " | ".join(names.values()) + " |")
    print("|---|" + "---:|" * len(trees))
    for c in cases("-"):
        row = [result["startup_s"][f"{c} | {t}"] for t in trees]
        print(f"| {c} | " + " | ".join(f"{w:.3f} ({u:.3f})" for w, u in row) + " |")
    if args.outputs:
        result["outputs"] = outputs(trees, args.output_repeats)
        o = next(iter(result["outputs"].values()))
        print(f"\nresult[name] over all {o['outputs']} outputs, N = {o['segments']}, {o['rows']} rows "
              f"(median of {args.output_repeats}) [s]")
        print("| " + " | ".join(names.values()) + " |")
        print("|" + "---:|" * len(trees))
        print("| " + " | ".join(f"{result['outputs'][str(t)]['median_s']:.3f}" for t in trees) + " |")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
