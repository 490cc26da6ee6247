"""dynsim against the hand-written model at equal error (issue 12 target: >= 2x at N = 64, >= 1.5x at N = 512).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_handwritten.py                 # 4 cases, ~5 min
    PYTHONPATH=. .venv/bin/python benchmarks/bench_handwritten.py --cases reference:64 --repeats 3

The peer is benchmarks/handwritten.py: the same actuator written from MODEL.md on scikit-sundae with numba
residual and Jacobian (its agreement with dynsim to ~1e-8 is tests/test_handwritten.py), with a dense Newton
matrix and with a band one. A separate script, not a section of bench_work_precision.py: that benchmark takes
~30 min (scipy and ngspice at N = 512); this comparison needs only the dynsim and hand-written curves, and runs
in minutes, so it can be repeated while the machine is quiet. It reuses bench_work_precision's reference,
error measures and equal-error interpolation, so its numbers mean what that benchmark's mean.

Methods (each timed call includes reading the stretch and the current on 2001 uniform samples):
- ``dynsim``: ``Simulation(scene).run()`` and the two outputs, a fresh ``Simulation`` in every call (what a
  one-off run pays: plan, system, tolerances);
- ``dynsim, Simulation reused``: ``sim.run()`` on one ``Simulation`` (what each point of a sweep over
  drive settings pays);
- ``dynsim scikit-sundae``: the same on ``solver="scikit"`` (reused);
- ``hand-written dense`` / ``hand-written band``: building the IDA object and solving, over a 2-D grid of rtol
  and the stretch's absolute tolerance (``handwritten.solver``'s ``stretch_scale``): the peer gets the best
  tolerance policy the grid finds (its Pareto front), as a user who tuned it would.
Both dynsim and the hand-written model run with the ledger off (the hand-written model has none; the
builtin vhb_sine has it on by default, ``dynsim, ledger on`` shows its cost) and no events.
Times: the minimum (``--stat median``: the median) over interleaved rounds after a warm-up round (the minimum
is the steadier statistic on a shared machine whose load comes and goes); ratios at equal error by log-log
interpolation on each method's Pareto front (bench_work_precision.time_at).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))
import handwritten as H  # noqa: E402
from bench_work_precision import (TARGETS, Case, Reference, errors, front, ratio, ratio_text,  # noqa: E402
                                  time_at)
from common import interleaved  # noqa: E402

DYNSIM_RTOL = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]
HAND_RTOL = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
HAND_SCALES = [1.0, 1e-2, 1e-3]  # the stretch's atol over rtol: a 2-D grid, each curve's Pareto front counts
BASES = ["dynsim", "dynsim, Simulation reused"]
PEERS = ["hand-written dense", "hand-written band"]
STYLE = {"dynsim": ("C0", "o", "-"), "dynsim, Simulation reused": ("C0", "s", ":"),
         "dynsim, ledger on": ("C0", "^", "--"), "dynsim scikit-sundae": ("C2", "v", "--"),
         "hand-written dense": ("C3", "D", "-"), "hand-written band": ("C1", "x", "-")}


def hand(case: Case, rtol: float, linsolver: str, stretch_scale: float = 1.0):
    act = H.ACTUATORS[case.scene](case.N)
    grid = case.grid

    def run():
        t, lam, i, st = H.run(act, rtol, grid, linsolver, stretch_scale)
        return t, {"stretch": lam, "current_A": i}, st
    return run


def configs(case: Case, ledger_case: Case | None) -> list[tuple[str, str, object]]:
    out = []
    for r in DYNSIM_RTOL:
        out.append(("dynsim", f"rtol {r:.0e}", case.dynsim(r, "compiled", fresh=True)))
    for r in DYNSIM_RTOL:
        out.append(("dynsim, Simulation reused", f"rtol {r:.0e}", case.dynsim(r, "compiled")))
    if ledger_case is not None:
        for r in DYNSIM_RTOL:
            out.append(("dynsim, ledger on", f"rtol {r:.0e}", ledger_case.dynsim(r, "compiled")))
    for r in DYNSIM_RTOL:
        out.append(("dynsim scikit-sundae", f"rtol {r:.0e}", case.dynsim(r, "scikit")))
    for ls in ("dense", "band"):
        for sc in HAND_SCALES:
            for r in HAND_RTOL:
                out.append((f"hand-written {ls}", f"rtol {r:.0e}, stretch scale {sc:g}", hand(case, r, ls, sc)))
    return out


def measure(name: str, N: int, repeats: int, stat=min) -> dict:
    case = Case(name, N, ledger=False)
    ledger_case = Case(name, N, ledger=True) if name == "vhb_sine" else None
    ref = Reference(case)
    # the hand-written model's own tight solution against dynsim's reference: the physics agree
    t, out, _ = hand(case, 1e-10, "dense")()
    check = errors(t, out, ref)
    cfg = configs(case, ledger_case)
    res = interleaved([(m, run) for m, _, run in cfg], repeats, budget_s=30.0, stat=stat)
    rows = []
    for (m, setting, _), r in zip(cfg, res):
        wall, (t, out, st) = r
        work = st.get("step_attempts") or st.get("steps") or 0
        rows.append((m, setting, wall, *errors(t, out, ref), work, st.get("residual_evaluations",
                                                                        st.get("residuals", 0)),
                     st.get("jacobian_evaluations", st.get("jacobians", 0))))
    rat = []
    for what, col in (("stretch", 3), ("current", 4)):
        for base in BASES:
            r = ratio(rows, base, PEERS, col, TARGETS[what])
            rat.append({"error": what, "target": TARGETS[what], "base": base, "against": "best hand-written", **r})
        r = ratio(rows, "dynsim, Simulation reused", ["dynsim scikit-sundae"], col, TARGETS[what])
        rat.append({"error": what, "target": TARGETS[what], "base": "dynsim, Simulation reused",
                    "against": "dynsim scikit-sundae", **r})
    return {"scene": name, "N": N, "n": case.sim.system.n, "storage": case.sim.plan.storage,
            "check": check, "rows": [list(r) for r in rows], "ratios": rat, "work": work_ratios(rows)}


def work_ratios(rows) -> list[dict]:
    """The ratio at equal error as (residual evaluations at the target, interpolated on the front of error
    against residuals: deterministic) x (time per residual evaluation, the median over the method's runs):
    an estimate that the machine's load moves only through the per-evaluation cost."""
    out = []
    for what, col in (("stretch", 3), ("current", 4)):
        est = {}
        for m in {r[0] for r in rows}:
            work = [(r[0], r[1], r[6], r[3], r[4]) for r in rows if r[0] == m and r[6]]
            n_res, kind = time_at(work, m, col, TARGETS[what])
            unit = statistics.median(r[2] / r[6] for r in rows if r[0] == m and r[6])
            est[m] = (n_res, kind, unit)
        peer = min(PEERS, key=lambda m: est[m][0] * est[m][2])
        for base in BASES:
            (nb, kb, ub), (npr, kp, up) = est[base], est[peer]
            out.append({"error": what, "target": TARGETS[what], "base": base, "peer": peer,
                        "base_residuals": nb, "peer_residuals": npr, "base_us": 1e6 * ub, "peer_us": 1e6 * up,
                        "ratio": npr * up / (nb * ub), "bound": "lower" if kb == "<=" or kp == ">=" else "exact"})
    return out


def table(c: dict) -> str:
    L = [f"#### {c['scene']}, N = {c['N']} ({c['n']} states, dynsim's Newton matrix {c['storage']})", "",
         f"The hand-written model at rtol 1e-10 against dynsim's reference (rtol 1e-11): stretch "
         f"{c['check'][0]:.1e} of its swing, current {c['check'][1]:.1e} of its AC amplitude.", "",
         "| error | target | base | against | base [s] | other [s] | other method | ratio |",
         "|---|---|---|---|---|---|---|---|"]
    for r in c["ratios"]:
        L.append(f"| {r['error']} | {r['target']:.0e} | {r['base']} | {r['against']} | {r['base_s']:.4f} | "
                 f"{r['peer_s']:.4f} | {r['peer']} | {ratio_text(r)} |")
    L += ["", "The same ratio from the work at equal error (residual evaluations, interpolated on the front of "
          "error against residuals) times each method's median time per residual evaluation:", "",
          "| error | base | peer | base residuals | peer residuals | base us / residual | peer us / residual | "
          "ratio |", "|---|---|---|---|---|---|---|---|"]
    for r in c.get("work", []):
        L.append(f"| {r['error']} | {r['base']} | {r['peer']} | {r['base_residuals']:.0f} | {r['peer_residuals']:.0f} "
                 f"| {r['base_us']:.1f} | {r['peer_us']:.1f} | {'>= ' if r['bound'] == 'lower' else ''}"
                 f"{r['ratio']:.1f}x |")
    L += ["", "<details><summary>every run</summary>", "",
          "| method | setting | time [s] | stretch error | current error | steps (dynsim: attempts) | residuals | "
          "Jacobians |", "|---|---|---|---|---|---|---|---|"]
    L += [f"| {r[0]} | {r[1]} | {r[2]:.4f} | {r[3]:.2e} | {r[4]:.2e} | {r[5] or '-'} | {r[6]} | {r[7]} |"
          for r in c["rows"]]
    L += ["", "</details>", ""]
    return "\n".join(L)


def plot(cases: list[dict], path: Path) -> None:
    from matplotlib.figure import Figure  # no pyplot: no global state
    from matplotlib.ticker import NullFormatter

    fig = Figure(figsize=(11, 3.2 * len(cases)), layout="constrained")
    for k, c in enumerate(cases):
        for j, (what, col) in enumerate((("stretch", 3), ("current", 4))):
            ax = fig.add_subplot(len(cases), 2, 2 * k + j + 1)
            for m, (color, mk, ls) in STYLE.items():
                pts = [(r[2], r[col]) for r in c["rows"] if r[0] == m]
                if not pts:
                    continue
                if m.startswith("hand-written"):  # a 2-D grid: its points and its front
                    ax.plot(*zip(*pts), mk, color=color, ms=3, alpha=0.5)
                    f = front(c["rows"], m, col)
                    ax.plot([p[1] for p in f], [p[0] for p in f], ls, color=color, label=m + " (front)")
                else:
                    ax.plot(*zip(*pts), ls, marker=mk, color=color, ms=4, label=m)
            ax.axhline(TARGETS[what], color="0.5", lw=0.8, ls=":")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # the minor labels of a short decade overlap
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel(f"{what} error [of its {'swing' if what == 'stretch' else 'AC amplitude'}]")
            ax.set_title(f"{c['scene']}, N = {c['N']}", fontsize=9, loc="left")
            ax.grid(True, which="both", alpha=0.3)
            if j == 1:
                ax.legend(fontsize=6)
    fig.savefig(path, dpi=100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=["reference:64", "reference:512", "vhb_sine:64", "vhb_sine:512"])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--stat", choices=["min", "median"], default="min")
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent)
    ap.add_argument("--render", action="store_true", help="print the tables and redraw the plot from the json")
    a = ap.parse_args()
    if a.render:
        cases = json.loads((a.out_dir / "handwritten_results.json").read_text())
        for c in cases:
            c["work"] = work_ratios([tuple(r) for r in c["rows"]])
            print(table(c))
        plot(cases, a.out_dir / "handwritten_wp.png")
        return
    cases = []
    for spec in a.cases:
        name, N = spec.split(":")
        c = measure(name, int(N), a.repeats, min if a.stat == "min" else statistics.median)
        cases.append(c)
        print(table(c), flush=True)
        (a.out_dir / "handwritten_results.json").write_text(json.dumps(cases, indent=1, default=float))
    plot(cases, a.out_dir / "handwritten_wp.png")


if __name__ == "__main__":
    main()
