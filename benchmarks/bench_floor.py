"""Cost per step against IDA's own floor (issue 12 target: within 1.5x), and cost against N with every output
read (target: linear in N up to 4096).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_floor.py floor --rounds 7            # N = 64, 512, 4096
    PYTHONPATH=. .venv/bin/python benchmarks/bench_floor.py scaling --rounds 5         # N = 64 .. 4096

``floor``: dynsim's compiled path (``Simulation.run``) on the reference scene (benchmarks/reference.py, rtol
1e-6, ledger and events off) integrating to its end with no output rows in between (``output_times =
[0, t_end]``: one IDA_NORMAL call), against :mod:`ida_floor`: the same library, the same size ``n`` and
Newton-matrix storage (dense at N = 64, band of dynsim's half-bandwidth above), a nearly free linear residual
and exact Jacobian as cfuncs. The trivial system's drive frequency is calibrated so that it takes about as
many steps in the same time (IDA's per-step work grows with the order and the history it keeps, which depend
on the step pattern). Per step: the wall time of the solve over IDA's step count; the rounds alternate the
two, and the table gives the minimum and the median over rounds.

``scaling``: ``Simulation(scene).run()`` on the reference scene with 2001 uniform outputs, then
``result[name]`` for every output name (``result.available()``), N = 64 .. 4096, timed in parts
(``Simulation()`` set-up, run, outputs), interleaved rounds, minimum and median; the exponent is the slope of
log(time) against log(N) between neighbouring N and over 256 .. 4096 by least squares.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))
import ida_floor  # noqa: E402
from reference import reference_scene  # noqa: E402

from dynsim.simulation import Simulation  # noqa: E402


def _dynsim_run(sim: Simulation) -> tuple[float, dict]:
    t_end = sim.scene.analysis.t_end_s
    t0 = time.perf_counter()
    res = sim.run(output_times=np.array([0.0, t_end]))
    return time.perf_counter() - t0, res.stats


def floor(Ns, rounds: int) -> list[dict]:
    out = []
    for N in Ns:
        sim = Simulation(reference_scene(N, 1e-6))
        s, storage = sim.system, sim.plan.storage
        band = None if storage == "dense" else s.newton_band  # ida_direct._Solver's half-bandwidth
        t_end = sim.scene.analysis.t_end_s
        _, st = _dynsim_run(sim)  # warm-up
        f = 200.0
        for _ in range(3):  # calibrate the trivial system's step count to dynsim's
            fl = ida_floor.solve(s.n, band, t_end, f=f)
            f *= st["steps"] / fl["steps"]
        dyn, triv = [], []
        for _ in range(rounds):
            w, st = _dynsim_run(sim)
            dyn.append(w / st["steps"])
            fl = ida_floor.solve(s.n, band, t_end, f=f)
            triv.append(fl["solve_s"] / fl["steps"])
        row = {"N": N, "n": s.n, "storage": storage if band is None else f"band {band}",
               "dyn_steps": st["steps"], "dyn_res": st["residual_evaluations"], "dyn_jac": st["jacobian_evaluations"],
               "floor_steps": fl["steps"], "floor_res": fl["residuals"], "floor_jac": fl["jacobians"],
               "floor_f": f, "dyn_min": min(dyn), "dyn_med": statistics.median(dyn),
               "floor_min": min(triv), "floor_med": statistics.median(triv)}
        row["ratio_min"] = row["dyn_min"] / row["floor_min"]
        row["ratio_med"] = statistics.median(np.array(dyn) / np.array(triv))
        out.append(row)
        print(row, flush=True)
    return out


def floor_table(rows) -> str:
    L = ["| N | states | Newton matrix | dynsim steps / residuals / Jacobians | trivial steps / residuals / "
         "Jacobians (drive Hz) | dynsim per step [us] min (median) | floor per step [us] min (median) | "
         "ratio of minima | median of round ratios |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['N']} | {r['n']} | {r['storage']} | {r['dyn_steps']} / {r['dyn_res']} / {r['dyn_jac']} | "
                 f"{r['floor_steps']} / {r['floor_res']} / {r['floor_jac']} ({r['floor_f']:.0f}) | "
                 f"{1e6 * r['dyn_min']:.1f} ({1e6 * r['dyn_med']:.1f}) | {1e6 * r['floor_min']:.1f} "
                 f"({1e6 * r['floor_med']:.1f}) | {r['ratio_min']:.2f} | {r['ratio_med']:.2f} |")
    return "\n".join(L)


def scaling(Ns, rounds: int) -> list[dict]:
    scenes = {N: reference_scene(N, 1e-6) for N in Ns}
    parts = {N: {"setup": [], "run": [], "outputs": [], "total": []} for N in Ns}
    info = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plan's fidelity warnings are not what is timed
        for N in Ns:  # warm-up
            res = Simulation(scenes[N]).run()
            info[N] = (res.stats["steps"], len(res.available()), len(res.t))
        for _ in range(rounds):
            for N in Ns:
                t0 = time.perf_counter()
                sim = Simulation(scenes[N])
                t1 = time.perf_counter()
                res = sim.run()
                t2 = time.perf_counter()
                for name in res.available():
                    res[name]
                t3 = time.perf_counter()
                p = parts[N]
                p["setup"].append(t1 - t0)
                p["run"].append(t2 - t1)
                p["outputs"].append(t3 - t2)
                p["total"].append(t3 - t0)
    out = []
    for N in Ns:
        r = {"N": N, "steps": info[N][0], "outputs": info[N][1], "rows": info[N][2]}
        for k, v in parts[N].items():
            r[k + "_min"], r[k + "_med"] = min(v), statistics.median(v)
        out.append(r)
        print(r, flush=True)
    return out


def scaling_table(rows) -> str:
    L = ["| N | steps | Simulation() [s] | run [s] | all outputs read [s] | total [s] min (median) | total per step "
         "[us] | per step and segment [ns] | exponent of total vs previous N | exponent per step |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    prev = None
    for r in rows:
        ps = r["total_min"] / r["steps"]
        e = e_step = ""
        if prev is not None:
            lr = np.log(r["N"] / prev["N"])
            e = f"{np.log(r['total_min'] / prev['total_min']) / lr:.2f}"
            e_step = f"{np.log(ps / (prev['total_min'] / prev['steps'])) / lr:.2f}"
        L.append(f"| {r['N']} | {r['steps']} | {r['setup_min']:.4f} | {r['run_min']:.4f} | {r['outputs_min']:.4f} | "
                 f"{r['total_min']:.4f} ({r['total_med']:.4f}) | {1e6 * ps:.1f} | {1e9 * ps / r['N']:.1f} | {e} | "
                 f"{e_step} |")
        prev = r
    big = [r for r in rows if r["N"] >= 256]
    if len(big) >= 2:
        x = np.log([r["N"] for r in big])
        slope = np.polyfit(x, np.log([r["total_min"] for r in big]), 1)[0]
        slope_step = np.polyfit(x, np.log([r["total_min"] / r["steps"] for r in big]), 1)[0]
        L += ["", f"Least-squares exponent over N = {big[0]['N']} .. {big[-1]['N']}: total {slope:.2f}, "
                  f"per step {slope_step:.2f}."]
    return "\n".join(L)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["floor", "scaling"])
    ap.add_argument("--N", type=int, nargs="*", default=None)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    if a.what == "floor":
        print(floor_table(floor(a.N or [64, 512, 4096], a.rounds)))
    else:
        print(scaling_table(scaling(a.N or [64, 128, 256, 512, 1024, 2048, 4096], a.rounds)))


if __name__ == "__main__":
    main()
