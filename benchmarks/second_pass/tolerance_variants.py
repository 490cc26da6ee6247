"""Probe (item 3): residual evaluations (deterministic) and time at equal error of IDA-tolerance variants on
dynsim's compiled path: main (the plan's), keep (IDA rtol = the user's), frac=x (at least x rtol), roc (the
current as the rate of charge), band1. From the worktree root:

    .venv/bin/python benchmarks/second_pass/tolerance_variants.py --cases vhb_sine:512 \
        --variants main keep roc roc+keep --rtols 0.01 0.00464 ... 1e-07 --rounds 0
"""
import argparse, sys, time, statistics
from pathlib import Path
sys.path.insert(0, "benchmarks"); sys.path.insert(0, ".")
import numpy as np
from band_patch import half_bandwidth
from bench_work_precision import Case, Reference, errors, time_at, TARGETS, NAMES
from dynsim.simulation import Simulation
from dynsim.solve import Tolerances

def variant_sim(scene, v):
    sim = Simulation(scene)
    if "keep" in v:
        sim.tolerances = Tolerances(scene.analysis.rtol, sim.tolerances.atol)
    for part in v.split("+"):
        if part.startswith("lam="):  # the stretch-like states' atol: x rtol x the plan's swing (the plan: 0.1)
            import numpy as np
            x = float(part[4:]); s = sim.system; atol = np.array(sim.tolerances.atol)
            f = x / 0.1
            atol[s.iL] *= f; atol[s.sX] *= f
            if s.iW is not None: atol[s.iW] *= f
            sim.tolerances = Tolerances(sim.tolerances.rtol, atol)
        if part.startswith("frac="):
            x = float(part[5:]); r = scene.analysis.rtol
            sim.tolerances = Tolerances(min(r, max(sim.tolerances.rtol, x * r)), sim.tolerances.atol)
    if "roc" in v:
        sim.plan.current_output = "rate_of_charge"
    return sim

ap = argparse.ArgumentParser()
ap.add_argument("--cases", nargs="*", default=["vhb_sine:64"])
ap.add_argument("--variants", nargs="*", default=["main", "keep"])
ap.add_argument("--rtols", type=float, nargs="*", default=[1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--band", type=int, nargs="*", default=None)
a = ap.parse_args()
for spec in a.cases:
    name, N = spec.split(":"); N = int(N)
    case = Case(name, N, ledger=False)
    ref = Reference(case)
    cfg = []
    for v in a.variants:
        for r in a.rtols:
            sc = case.scene_at(r)
            sim = variant_sim(sc, v)
            band = None
            if "band1" in v: band = 1
            cfg.append((v, r, sim, band))
    out, best = {}, {}
    for k in range(max(a.rounds, 0) + 1):
        for c in cfg:
            v, r, sim, band = c
            import contextlib
            ctx = half_bandwidth(band) if band else contextlib.nullcontext()
            with ctx:
                t0 = time.perf_counter()
                res = sim.run()
                o = {n: res[n] for n in NAMES}
                w = time.perf_counter() - t0
            out[(v, r)] = (res.t, o, res.stats)
            if k or a.rounds == 0: best[(v, r)] = min(best.get((v, r), w), w)
    rows = []
    print(f"\n### {name} N={N}")
    print("| variant | rtol | IDA rtol | time [s] | stretch err | current err | steps | residuals | jacobians |")
    print("|---|---|---|---|---|---|---|---|---|")
    quiet = a.rounds == 0
    for c in cfg:
        v, r, sim, band = c
        t, o, st = out[(v, r)]
        es, ei = errors(t, o, ref)
        rows.append((v, r, best[(v, r)], es, ei, st["residual_evaluations"]))
        if not quiet: print(f"| {v} | {r:.0e} | {sim.tolerances.rtol:.3g} | {best[(v,r)]:.4f} | {es:.2e} | {ei:.2e} | {st['steps']} | {st['residual_evaluations']} | {st['jacobian_evaluations']} |")
    print("\n| variant | error | time at target [s] | residuals at target |")
    print("|---|---|---|---|")
    for v in a.variants:
        for what, col in (("stretch", 3), ("current", 4)):
            tt, kt = time_at(rows, v, col, TARGETS[what])
            wrows = [(x[0], x[1], x[5], x[3], x[4]) for x in rows]
            nr, kr = time_at(wrows, v, col, TARGETS[what])
            print(f"| {v} | {what} | {kt or ''}{tt:.4f} | {kr or ''}{nr:.0f} |")
    sys.stdout.flush()
