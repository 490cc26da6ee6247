"""Equal-error side-by-side: dynsim (reused / fresh Simulation) against scipy LSODA and ngspice's tuned deck,
on one tree (argv tree path first on sys.path), interleaved rounds, minimum (RESULTS.md 'Speed at equal
error, second pass'). Prints rows and ratios; writes JSON.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/second_pass/equal_error.py . --case vhb_sine:512 \
        --methods dynsim,lsoda,bdf,ngspice --rounds 3          # EQ_BUDGET=60 lets ngspice's 35 s run in
"""
import argparse, json, sys, time, warnings
ap = argparse.ArgumentParser()
ap.add_argument("tree"); ap.add_argument("--case", default="vhb_sine:64")
ap.add_argument("--methods", default="dynsim")
ap.add_argument("--ledger", default="default", choices=["default", "off"])
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--out", default=None)
a = ap.parse_args()
sys.path.insert(0, a.tree + "/benchmarks"); sys.path.insert(0, a.tree)
warnings.simplefilter("ignore")
import numpy as np
from bench_work_precision import Case, Reference, errors, time_at, TARGETS, ratio
from common import interleaved
name, N = a.case.split(":"); N = int(N)
case = Case(name, N, ledger=None if a.ledger == "default" else False)
ref = Reference(case)
ms = a.methods.split(",")
cfg = []
R = [1e-2, 3.16e-3, 1e-3, 3.16e-4, 1e-4, 3.16e-5, 1e-5, 3.16e-6, 1e-6, 3.16e-7, 1e-7]
if "dynsim" in ms:
    for r in R: cfg.append(("dynsim compiled", f"rtol {r:.3g}", case.dynsim(r, "compiled")))
    for r in R: cfg.append(("dynsim fresh", f"rtol {r:.3g}", case.dynsim(r, "compiled", fresh=True)))
if "lsoda" in ms:
    for r in (1e-4, 1e-5, 1e-6): cfg.append(("scipy LSODA", f"rtol {r:g}", case.scipy("LSODA", r)))
if "bdf" in ms:
    for r in (1e-5, 1e-6, 1e-7): cfg.append(("scipy BDF", f"rtol {r:g}", case.scipy("BDF", r)))
if "ngspice" in ms:
    for f in (1.0, 0.5):
        run, deck = case.ngspice(1e-4, f * case.default_max_step)
        cfg.append(("ngspice tuned deck", f"reltol 1e-4, max step {f * case.default_max_step * 1e6:g} us", run))
res = interleaved([(m, run) for m, _, run in cfg], a.rounds, budget_s=float(__import__("os").environ.get("EQ_BUDGET", "12")), stat=min)
rows = []
for (m, setting, _), r in zip(cfg, res):
    if r is None: continue
    wall, (t, out, st) = r
    rows.append((m, setting, wall, *errors(t, out, ref), st.get("steps") or 0, st.get("residual_evaluations", 0)))
    print(f"| {m} | {setting} | {wall:.4f} | {rows[-1][3]:.2e} | {rows[-1][4]:.2e} | {rows[-1][5]} | {rows[-1][6]} |", flush=True)
present = sorted({r[0] for r in rows})
for what, col in (("stretch", 3), ("current", 4)):
    for m in present:
        t_, k_ = time_at(rows, m, col, TARGETS[what])
        print(f"time at {what} target: {m}: {k_ or ''}{t_:.4f}")
    for base in ("dynsim compiled", "dynsim fresh"):
        for peer in [p for p in present if not p.startswith("dynsim")]:
            rr = ratio(rows, base, [peer], col, TARGETS[what])
            print(f"ratio {what}: {peer} / {base} = {rr['ratio']:.2f} ({rr['bound']})")
if a.out:
    json.dump(rows, open(a.out, "w"))
