"""Work-precision diagrams (issue 12 item 3), in the form SciML uses: error against wall time on log-log axes,
one curve per method, each curve a tolerance grid, against a self-converged reference.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_work_precision.py            # full (about 30 min, 2 shared cores)
    PYTHONPATH=. .venv/bin/python benchmarks/bench_work_precision.py --quick --out-dir /tmp/wp   # < 2 min

Methods, all on the same equations (see the runners below): dynsim's compiled path
(``Simulation.run(solver="compiled")``, the default), dynsim's scikit-sundae path (``solver="scikit"``),
``scipy.integrate.solve_ivp`` BDF, Radau and LSODA on ``DeaSystem.rhs`` with its analytic Jacobian, and
ngspice on the exported deck (``.options pivrel=1e-12`` and the line's two laws on shared nodes, the tuned
deck of item 4), sweeping its maximum step and reltol. Every timed call includes reading the
stretch and the current. Errors: max over the samples, the stretch relative to its swing, the current
(after the first 20 % of the run) relative to its AC amplitude, against dynsim's compiled path at rtol 1e-11,
itself checked against Radau at rtol 1e-10 (a second, independent integrator). ngspice's errors are taken at
its own time points (the reference is evaluated there), the others' on 2001 uniform samples. Times: medians
of interleaved rounds after a warm-up round (a run longer than a quarter of the budget keeps its single time);
compare the ratios. Ratios at equal error: each method's Pareto front (error against time) interpolated in
log-log at the targets of the issue (stretch 1e-4 of its swing, current 1e-3 of its AC amplitude).

Writes wp_*.png, wp_results.json and a section of RESULTS.md into --out-dir (default: benchmarks/).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))  # this tree's dynsim, not an installed one
from reference import reference_scene  # noqa: E402

from dynsim import builtin  # noqa: E402
from dynsim.result import TransientResult  # noqa: E402
from dynsim.scene import Scene  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402
from dynsim.solve import Solution, rates_of  # noqa: E402
from dynsim.spice.export import SpiceSettings, _default_max_step, transient_deck  # noqa: E402
from dynsim.spice.ngspice import SpiceResult, run_ngspice  # noqa: E402

NAMES = ["stretch", "current_A"]
GRID = 2001
SETTLE = 0.2  # the current error is taken after this fraction of the run (the switch-on transient)
EVENTS_OFF = {"pull_in": "off", "gent_lock": "off", "percolation_loss": "off"}


def scene_of(name: str, N: int, rtol: float = 1e-6, t_end: float | None = None,
             ledger: bool | None = None) -> Scene:
    """The benchmark scenes: 'reference' (benchmarks/reference.py, issue 3's scene: 200 Hz for 50 ms) and the
    builtin 'vhb_sine' (50 Hz for 0.2 s), both with N segments, uniform 2001 outputs and no events (neither
    scipy nor ngspice watches any, so every method does the same work); ``ledger`` overrides the scene's
    (reference: off, vhb_sine: on)."""
    if name == "reference":
        sc = reference_scene(N, rtol)
    else:
        sc = builtin.load(name).replace(events=EVENTS_OFF)
    a = {"segments": N, "rtol": rtol, "output_points": GRID, "output_grid": "uniform"}
    if t_end is not None:
        a["t_end_s"] = t_end
    if ledger is not None:
        a["ledger"] = ledger
    return sc.replace(analysis=a)


@dataclass
class Case:
    """One scene at one N, built once: the simulation, its grid and the outputs code."""

    scene: str
    N: int
    t_end: float | None = None
    ledger: bool | None = None

    def scene_at(self, rtol: float) -> Scene:
        return scene_of(self.scene, self.N, rtol, self.t_end, self.ledger)

    def __post_init__(self):
        self.sim = Simulation(self.scene_at(1e-6))
        self.t_end_s = self.sim.scene.analysis.t_end_s
        self.grid = np.linspace(0.0, self.t_end_s, GRID)
        self.default_max_step = _default_max_step(self.sim.scene, self.t_end_s)

    def outputs(self, t, Y, YP) -> dict:
        fake = Solution(t, Y, rates_of(self.sim.system, YP), np.full(len(t), self.sim.system.lam0))
        return TransientResult(self.sim.system, fake, self.sim.plan)._evaluate(t, Y, fake.lam_max, NAMES, YP)

    # -- the runners: each returns a zero-argument callable giving (t, {name: values}, stats) ------------
    def dynsim(self, rtol: float, solver: str, output_times=None, fresh: bool = False):
        """``Simulation.run(solver=...)`` on the scene's uniform grid (or ``output_times``), reading the stretch
        and the current; ``fresh``: a new ``Simulation(scene)`` inside every call (what a one-off run pays)."""
        scene = self.scene_at(rtol)
        sim = Simulation(scene)

        def run():
            res = (Simulation(scene) if fresh else sim).run(output_times=output_times, solver=solver)
            return res.t, {n: res[n] for n in NAMES}, res.stats
        return run

    def dynsim_direct(self, rtol: float, output_times=None):
        return self.dynsim(rtol, "compiled", output_times)

    def dynsim_sundae(self, rtol: float):
        return self.dynsim(rtol, "scikit")

    def scipy(self, method: str, rtol: float):
        s = self.sim.system
        atol = self.sim.plan.tolerances(self.sim.scene.replace(analysis={"rtol": rtol}), s).atol
        y0, _ = s.initial_state()
        n, rows, cols, t_end, grid = s.n, s.pat_rows, s.pat_cols, self.t_end_s, self.grid

        def jac_sparse(t, y):
            return sp.csc_matrix((s.jac_values(t, y), (rows, cols)), shape=(n, n))

        def run():
            sol = solve_ivp(s.rhs, (0.0, t_end), y0, method=method, rtol=rtol, atol=atol, dense_output=True,
                            jac=s.jacobian_dense if method == "LSODA" else jac_sparse)
            if not sol.success:
                raise RuntimeError(f"solve_ivp {method} at rtol {rtol:g}: {sol.message}")
            d = 1e-9  # the current is C0 sum du/dt: the derivative of the dense output's local polynomial
            lo, hi = np.maximum(grid - d, 0.0), np.minimum(grid + d, t_end)
            YP = ((sol.sol(hi) - sol.sol(lo)) / (hi - lo)).T
            return grid, self.outputs(grid, sol.sol(grid).T, YP), {"steps": len(sol.t) - 1}
        return run

    def ngspice(self, reltol: float, max_step: float):
        """(runner, deck): the exported deck at ngspice ``reltol`` and maximum step [s]."""
        deck = transient_deck(self.sim.system, t_end=self.t_end_s,
                              settings=SpiceSettings(reltol=reltol, max_step_s=max_step))
        return _ngspice_runner(self, deck), deck


def errors(t, out: dict, ref_at) -> tuple[float, float]:
    """(max stretch error / stretch swing, max current error after SETTLE / AC amplitude), against the
    reference ``ref_at(t) -> {name: values}`` at the method's own times."""
    ref = ref_at(t)
    lam, cur = ref["stretch"], ref["current_A"]
    late = t >= SETTLE * t[-1]
    e_lam = np.max(np.abs(out["stretch"] - lam)) / np.ptp(lam)
    e_i = np.max(np.abs(out["current_A"] - cur)[late]) / (0.5 * np.ptp(cur[late]))
    return float(e_lam), float(e_i)


class Reference:
    """The self-converged reference: dynsim's compiled path at ``rtol`` on the grid, and at any other times
    (ngspice's own points) on request, by rerunning at the same tolerance with those output times."""

    def __init__(self, case: Case, rtol: float = 1e-11):
        self.case, self.rtol = case, rtol
        t, self.on_grid, _ = case.dynsim_direct(rtol)()
        self.t = t

    def __call__(self, t):
        if len(t) == len(self.t) and np.array_equal(t, self.t):
            return self.on_grid
        ts = np.unique(t)
        t2, out, _ = self.case.dynsim_direct(self.rtol, output_times=ts)()
        keep = np.isin(t2, ts)  # drop the rows IDA added (the end, breakpoints)
        t2 = t2[keep]
        _, first = np.unique(t2, return_index=True)
        idx = np.searchsorted(ts, t)
        return {n: v[keep][first][idx] for n, v in out.items()}


# -- the grids ---------------------------------------------------------------------------------------------
FULL = dict(dynsim=[1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8], scipy=[1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
            # (reltol, maximum step in units of the deck's default: t_end / 10000, at most 1 / (200 f))
            ngspice=[(1e-4, 8), (1e-4, 4), (1e-3, 2), (1e-4, 2), (1e-6, 2), (1e-4, 1), (1e-4, 0.5)],
            reference_check=1e-9)
QUICK = dict(dynsim=[1e-3, 1e-5, 1e-7], scipy=[1e-4, 1e-6], ngspice=[(1e-4, 4), (1e-4, 1)], reference_check=1e-9)
TARGETS = {"stretch": 1e-4, "current": 1e-3}
METHODS = ["dynsim compiled", "dynsim scikit-sundae", "scipy BDF", "scipy Radau", "scipy LSODA",
           "ngspice tuned deck"]


def configs_for(case: Case, grid: dict, methods: list[str]) -> list[tuple[str, str, object]]:
    """(method, setting text, runner) for every point of the grid, each method ordered by tightening."""
    out = []
    for m in methods:
        if m == "dynsim compiled":
            out += [(m, f"rtol {r:.0e}", case.dynsim_direct(r)) for r in grid["dynsim"]]
        elif m == "dynsim scikit-sundae":
            out += [(m, f"rtol {r:.0e}", case.dynsim_sundae(r)) for r in grid["dynsim"]]
        elif m.startswith("scipy"):
            out += [(m, f"rtol {r:.0e}", case.scipy(m.split()[1], r)) for r in grid["scipy"]]
        elif m.startswith("ngspice"):
            for reltol, f in sorted(grid["ngspice"], key=lambda p: (-p[1], -p[0])):
                h = f * case.default_max_step
                run, deck = case.ngspice(reltol, h)
                out.append((m, f"reltol {reltol:.0e}, max step {h * 1e6:g} us", run))
    return out


def _ngspice_runner(case: Case, deck: str):
    has_rs = case.sim.scene.drive.series_resistance_ohm > 0

    def run():
        res = SpiceResult(run_ngspice(deck, timeout_s=900.0).plot("tran"), case.N, has_rs)
        t = res["time_s"]
        return t, {"stretch": res["stretch"], "current_A": res["current_A"]}, {"steps": len(t) - 1}
    return run


def measure(case: Case, grid: dict, methods: list[str], repeats: int, budget_s: float) -> tuple[list, tuple]:
    """Rows (method, setting, time [s], stretch error, current error, steps) and the reference check."""
    from common import interleaved

    ref = Reference(case)
    t_chk, out_chk, _ = case.scipy("Radau", grid["reference_check"])()
    check = errors(t_chk, out_chk, ref)
    configs = configs_for(case, grid, methods)
    results = interleaved([(m, run) for m, _, run in configs], repeats, budget_s)
    rows = []
    for (m, setting, _), res in zip(configs, results):
        if res is None:
            continue
        wall, (t, out, st) = res
        rows.append((m, setting, wall, *errors(t, out, ref), st.get("steps") or st.get("step_attempts") or 0))
    return rows, check


# -- ratios at equal error -----------------------------------------------------------------------------------
def front(rows, method, col):
    """The method's Pareto front: (error, time) pairs, fastest first, each more accurate than every faster."""
    pts = sorted((r[2], r[col]) for r in rows if r[0] == method and np.isfinite(r[col]) and r[col] > 0)
    out, best = [], np.inf
    for t, e in pts:
        if e < best:
            out.append((e, t))
            best = e
    return out


def time_at(rows, method, col, target):
    """(time [s], kind) the method needs for ``target``: kind '' interpolated in log-log on its front, '<='
    its fastest run is already more accurate (an upper bound), '>=' not reached (its most accurate run's time,
    a lower bound), None without runs."""
    f = front(rows, method, col)
    if not f:
        return None, None
    e = np.array([p[0] for p in f])
    t = np.array([p[1] for p in f])
    if target >= e[0]:
        return float(t[0]), "<="
    if target < e[-1]:
        return float(t[-1]), ">="
    return float(np.exp(np.interp(np.log(target), np.log(e[::-1]), np.log(t[::-1])))), ""


def ratio(rows, base, peers, col, target) -> dict:
    """Peer time over ``base`` time at ``target`` for the best of ``peers`` (least time at the target), with
    the kind of bound: 'exact', 'lower' (the true ratio is at least this), 'upper' or 'unknown'."""
    tb, kb = time_at(rows, base, col, target)
    cands = [(time_at(rows, p, col, target), p) for p in peers]
    cands = [((t, k), p) for (t, k), p in cands if t is not None]
    if tb is None or not cands:
        return {"ratio": None, "bound": "missing", "peer": None}
    reached = [c for c in cands if c[0][1] != ">="]
    (tp, kp), p = min(reached or cands)
    lower = kb == "<=" or kp == ">="  # the base's time an upper bound, or the other's a lower one
    upper = kp == "<=" or kb == ">="
    bound = "exact" if not (lower or upper) else ("lower" if lower and not upper else
                                                   "upper" if upper and not lower else "unknown")
    return {"ratio": tp / tb, "bound": bound, "peer": p, "base_s": tb, "peer_s": tp}


def ratios(rows) -> list[dict]:
    present = {r[0] for r in rows}
    out = []
    comparisons = [("dynsim compiled", "best scipy", [m for m in METHODS if m.startswith("scipy")]),
                   ("dynsim compiled", "ngspice tuned deck", ["ngspice tuned deck"]),
                   ("dynsim compiled", "dynsim scikit-sundae", ["dynsim scikit-sundae"]),
                   ("dynsim scikit-sundae", "best scipy", [m for m in METHODS if m.startswith("scipy")])]
    for what, col in (("stretch", 3), ("current", 4)):
        for base, label, peers in comparisons:
            peers = [p for p in peers if p in present]
            if base not in present or not peers:
                continue
            out.append({"error": what, "target": TARGETS[what], "base": base, "against": label,
                        **ratio(rows, base, peers, col, TARGETS[what])})
    return out


def ratio_text(r: dict) -> str:
    if r["ratio"] is None:
        return "n/a"
    sign = {"exact": "", "lower": ">= ", "upper": "<= ", "unknown": "~"}[r["bound"]]
    return f"{sign}{r['ratio']:.1f}x"


# -- plots ---------------------------------------------------------------------------------------------------
STYLE = {"dynsim compiled": ("C0", "o", "-"), "dynsim scikit-sundae": ("C0", "s", "--"),
         "scipy BDF": ("C1", "^", "-"), "scipy Radau": ("C2", "v", "-"), "scipy LSODA": ("C3", "D", "-"),
         "ngspice tuned deck": ("C4", "x", "-")}


def _figure(ncols: int, width: float = 11.0):
    from matplotlib.figure import Figure  # no pyplot: no global backend or state
    fig = Figure(figsize=(width, 4.4), layout="constrained")
    return fig, [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]


def plot_work_precision(rows, title: str, path: Path) -> None:
    fig, axes = _figure(2)
    for ax, (what, col) in zip(axes, (("stretch", 3), ("current", 4))):
        for m in METHODS:
            pts = [(r[2], r[col]) for r in rows if r[0] == m]  # in tolerance order, as SciML draws them
            if not pts:
                continue
            c, mk, ls = STYLE[m]
            if m.startswith("ngspice"):  # a 2-D grid: draw its points and its front
                ax.plot([p[0] for p in pts], [p[1] for p in pts], mk, color=c, ms=5)
                f = front(rows, m, col)
                ax.plot([p[1] for p in f], [p[0] for p in f], ls, color=c, label=m + " (front)")
            else:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, marker=mk, color=c, ms=4, label=m)
        ax.axhline(TARGETS[what], color="0.5", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(f"{what} error (relative to its {'swing' if what == 'stretch' else 'AC amplitude'})")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title(title, fontsize=9, loc="left")
    axes[1].legend(fontsize=7)
    fig.savefig(path, dpi=110)


def plot_scaling(table, xkey: str, xlabel: str, title: str, path: Path) -> None:
    fig, (ax,) = _figure(1, 6.5)
    for m in METHODS:
        pts = [(r[xkey], r["time_s"]) for r in table if r["method"] == m]
        if pts:
            c, mk, ls = STYLE[m]
            ax.plot(*zip(*pts), ls, marker=mk, color=c, ms=4, label=m)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("wall time [s]")
    ax.set_title(title, fontsize=9, loc="left")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)


# -- scaling -------------------------------------------------------------------------------------------------
def scaling(scene: str, Ns, t_ends, settings: dict, limits: dict, repeats: int, budget_s: float) -> list[dict]:
    """Wall time at one setting per method against N (at the scene's t_end) and against t_end (at N = the
    first of ``t_ends``' N), interleaved. ``limits``: the largest N (or t_end) each method runs at."""
    from common import interleaved

    plan = []  # (axis, x, method, setting, case, runner)
    cases: dict = {}

    def case(N, t_end):
        if (N, t_end) not in cases:
            cases[N, t_end] = Case(scene, N, t_end)
        return cases[N, t_end]

    def runner(c, m):
        if m == "dynsim compiled":
            return c.dynsim_direct(settings["dynsim"])
        if m == "dynsim scikit-sundae":
            return c.dynsim_sundae(settings["dynsim"])
        if m.startswith("scipy"):
            return c.scipy(m.split()[1], settings["scipy"])
        reltol, f = settings["ngspice"]  # the step of the scene's own t_end: one step for every t_end
        run, deck = c.ngspice(reltol, f * case(c.N, None).default_max_step)
        return run

    N_t, t_list = t_ends
    for m, (n_max, t_max) in limits.items():
        for N in Ns:
            if N <= n_max:
                plan.append(("N", N, m, case(N, None), None))
        for t_end in t_list:
            if t_end <= t_max:
                plan.append(("t_end_s", t_end, m, case(N_t, t_end), None))
    plan = [(ax, x, m, c, runner(c, m)) for ax, x, m, c, _ in plan]
    plan = [p for p in plan if p[4] is not None]
    results = interleaved([((ax, m), run) for ax, x, m, c, run in plan], repeats, budget_s)
    table = []
    for (ax, x, m, c, _), res in zip(plan, results):
        if res is None:
            continue
        wall, (t, out, st) = res
        table.append({"axis": ax, ax: x, "method": m, "time_s": wall, "N": c.N, "t_end_s": c.t_end_s,
                      "steps": st.get("steps") or st.get("step_attempts") or 0})
    return table


READING = """Reading (the run committed with this file; the per-step column of each table gives the same story):

- **dynsim's two paths** integrate the same equations with the same options; on the reference scene the
  trajectories are identical to the bit (same errors in every row), on vhb_sine they differ by round-off
  that the step control amplifies (different step counts, errors of the same size). At N = 64 the compiled
  path costs 5-8 us per step, outputs and reading them included, against 15-33 us through scikit-sundae,
  whose floor is its Python residual callback and its Python loop over the 2001 outputs (about 20-30 ms at
  any rtol); at N = 512 IDA's own work (band LU, vector operations over 517 states) dominates and the two
  paths are within 1.1-1.7x. At N = 4096 the compiled run's time swung between 0.5 and 1.4 s between
  repeats (it writes 2 x 66 MB of fresh output rows per run; the integration alone took 0.41-0.60 s).
- **scipy**: at N = 64 LSODA is the best method, 35-100 us per step (`solve_ivp`'s Python step loop and
  dense output) for about as many steps as IDA. At N = 512 BDF is the best, 750-900 us per step (a sparse
  LU per Newton matrix and Python per step); LSODA's dense 515 x 515 LU swung between 0.6 and 9 ms per
  step (multithreaded BLAS contending for the two shared cores).
- **ngspice** needs a maximum step of 5 us on the reference scene (10,000 steps; 20 us and 10,000 steps on
  vhb_sine) to bring the stretch within 1e-4 of its swing: its error falls with the step squared (the
  trapezoidal rule's phase error at the membrane resonance) and hardly with reltol (1e-3 to 1e-6 at one
  step move the stretch error by 2 %). Each step costs ~3 Newton iterations, each evaluating every B
  source and behavioural capacitor: 0.5-0.9 ms per step at N = 64 and 6-11 ms at N = 512 on the exported
  deck (`pivrel=1e-12` keeps its LU at ~2N entries; under the default, 271,347 at N = 512). Evaluating the
  percolation line resistance and the segment capacitance once per iteration on two nodes cut that 4-5x
  with the same errors (measured here as a rewrite of the deck, the "shared-law deck"); the exporter now
  writes every deck that way (`dynsim/blocks/electrode.py`, `spice`), so the tuned deck is that deck."""


# -- the report ------------------------------------------------------------------------------------------------
def section(cmd: str, cases: list, scale: list, scale_settings: dict, out_dir: Path) -> str:
    L = ["## Work-precision: dynsim against scipy and ngspice (issue 12 items 3, 4)", "",
         f"Command: `{cmd}`", "",
         "Form (SciML): a self-converged reference, a tolerance grid per method, error against wall time on "
         "log-log axes. Methods on the same equations: dynsim's compiled path (`Simulation.run`'s default), "
         "its scikit-sundae path (`Simulation.run(solver=\"scikit\")`), `solve_ivp` BDF / Radau / LSODA on "
         "`DeaSystem.rhs` with the analytic Jacobian, ngspice on the exported deck (`.options pivrel=1e-12`, "
         "the line resistance and segment capacitance on two shared nodes) over a grid of maximum step and "
         "reltol. Each timed call includes reading the "
         "stretch and the current. Errors: max over the samples, stretch relative to its swing, current (after "
         "20 % of the run) relative to its AC amplitude, against dynsim's compiled path at rtol 1e-11; ngspice's "
         "at its own time points. Times: medians of interleaved rounds (single times for runs over a quarter "
         "of the budget); the machine is shared, compare ratios. Events are off for every method (scipy and "
         "ngspice watch none).", ""]
    for name, N, rows, check, rat, png in cases:
        L += [f"### {name}, N = {N}", "", f"![work-precision]({png})", "",
              f"Reference check: Radau at rtol {check[2]:.0e} differs from the reference by {check[0]:.1e} "
              f"(stretch) and {check[1]:.1e} (current).", "",
              "Ratios at equal error (time of the other over time of the base; `>=`: a bound, where the base's "
              "loosest run is already more accurate than the target or the other never reached it):", "",
              "| error | target | base | against | base [s] | other [s] | other method | ratio |",
              "|---|---|---|---|---|---|---|---|"]
        for r in rat:
            if r["ratio"] is None:
                L.append(f"| {r['error']} | {r['target']:.0e} | {r['base']} | {r['against']} | - | - | - | n/a |")
            else:
                L.append(f"| {r['error']} | {r['target']:.0e} | {r['base']} | {r['against']} | {r['base_s']:.4f} "
                         f"| {r['peer_s']:.4f} | {r['peer']} | {ratio_text(r)} |")
        L += ["", "<details><summary>every run</summary>", "",
              "| method | setting | time [s] | stretch error | current error | steps | per step [us] |",
              "|---|---|---|---|---|---|---|"]
        L += [f"| {r[0]} | {r[1]} | {r[2]:.4f} | {r[3]:.2e} | {r[4]:.2e} | {r[5]} | "
              f"{1e6 * r[2] / r[5] if r[5] else float('nan'):.1f} |" for r in rows]
        L += ["", "</details>", ""]
    L += [READING, ""]
    if scale:
        st = scale_settings
        L += ["### Cost against N and against simulated time", "",
              f"Settings: dynsim rtol {st['dynsim']:.0e}, scipy rtol {st['scipy']:.0e}, ngspice reltol "
              f"{st['ngspice'][0]:.0e} and max step {st['ngspice'][1]:g} x the deck's default at the scene's own "
              "t_end (t_end / 10000 or 1 / (200 f): 5 us here, at every t_end) (fixed, not equal error).", "",
              "![cost against N](wp_scaling_N.png) ![cost against simulated time](wp_scaling_time.png)", "",
              "| axis | N | t_end [s] | method | time [s] | steps | time / previous |", "|---|---|---|---|---|---|---|"]
        prev = {}
        for r in scale:
            key = (r["axis"], r["method"])
            x = r[r["axis"]]
            rel = "" if key not in prev else f"{r['time_s'] / prev[key][1]:.2f} (x{x / prev[key][0]:g})"
            prev[key] = (x, r["time_s"])
            L.append(f"| {r['axis']} | {r['N']} | {r['t_end_s']:g} | {r['method']} | {r['time_s']:.4f} | "
                     f"{r['steps']} | {rel} |")
        L.append("")
    return "\n".join(L) + "\n"


def write_section(path: Path, text: str, marker: str = "## Work-precision") -> None:
    old = path.read_text() if path.exists() else "# Benchmark results\n\n"
    if marker in old:
        start = old.index(marker)
        nxt = old.find("\n## ", start + 1)
        old = old[:start] + (old[nxt + 1:] if nxt >= 0 else "")
    path.write_text(old.rstrip("\n") + "\n\n" + text)


def main(argv=None) -> None:
    import argparse
    import json
    import time

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small grids, N = 8 only: under two minutes")
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).parent)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--budget", type=float, default=None, help="stop tightening a method past a run this long [s]")
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--render", action="store_true",
                    help="rewrite the RESULTS.md section and the plots from wp_results.json")
    ap.add_argument("--scaling-only", action="store_true",
                    help="measure only the scaling, keep wp_results.json's cases")
    a = ap.parse_args(argv)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    if a.render:
        res = json.loads((a.out_dir / "wp_results.json").read_text())
        done = [(c["scene"], c["N"], [tuple(r) for r in c["rows"]], (*c["reference_check"], c["check_rtol"]),
                 c["ratios"], c["png"]) for c in res["cases"]]
        for name, N, rows, _, _, png in done:
            plot_work_precision(rows, f"{name}, N = {N}", a.out_dir / png)
        write_section(a.out_dir / "RESULTS.md", section(res["command"], done, res["scaling"],
                                                        res["scaling_settings"], a.out_dir))
        return
    t0 = time.perf_counter()
    if a.quick:
        grid, cases, repeats, budget = QUICK, [("reference", 8)], a.repeats or 2, a.budget or 10.0
        Ns, t_ends = [1, 8, 64], (8, [0.025, 0.05])
        limits = {"dynsim compiled": (64, 1), "dynsim scikit-sundae": (64, 1), "scipy LSODA": (8, 0.05),
                  "ngspice tuned deck": (8, 0.025)}
        sst = dict(dynsim=1e-5, scipy=1e-6, ngspice=(1e-4, 4))
    else:
        grid, repeats, budget = FULL, a.repeats or 3, a.budget or 60.0
        cases = [("reference", 64), ("reference", 512), ("vhb_sine", 64), ("vhb_sine", 512)]
        Ns, t_ends = [1, 4, 16, 64, 256, 1024, 4096], (64, [0.025, 0.05, 0.1, 0.2, 0.4])
        limits = {"dynsim compiled": (4096, 1), "dynsim scikit-sundae": (4096, 1), "scipy LSODA": (256, 0.4),
                  "scipy BDF": (1024, 0.4), "ngspice tuned deck": (256, 0.2)}
        sst = dict(dynsim=1e-5, scipy=1e-6, ngspice=(1e-4, 1))
    cmd = "PYTHONPATH=. .venv/bin/python benchmarks/bench_work_precision.py" + (" --quick" if a.quick else "")
    done, summary = [], {"cases": [], "scaling": [], "command": cmd, "scaling_settings": sst}
    if a.scaling_only:
        old = json.loads((a.out_dir / "wp_results.json").read_text())
        summary["cases"] = old["cases"]
        done = [(c["scene"], c["N"], [tuple(r) for r in c["rows"]], (*c["reference_check"], c["check_rtol"]),
                 c["ratios"], c["png"]) for c in old["cases"]]
        cases = []
    for name, N in cases:
        case = Case(name, N)
        rows, check = measure(case, grid, METHODS, repeats, budget)
        rat = ratios(rows)
        png = f"wp_{name}_N{N}.png"
        plot_work_precision(rows, f"{name}, N = {N}, {case.t_end_s * 1e3:g} ms", a.out_dir / png)
        done.append((name, N, rows, (*check, grid["reference_check"]), rat, png))
        summary["cases"].append({"scene": name, "N": N, "reference_check": check, "ratios": rat,
                                 "check_rtol": grid["reference_check"],
                                 "rows": [list(r) for r in rows], "png": png})
        write_section(a.out_dir / "RESULTS.md", section(cmd, done, [], sst, a.out_dir))  # so far
        (a.out_dir / "wp_results.json").write_text(json.dumps(summary, indent=1, default=float))
        for r in rat:
            print(f"{name} N={N} {r['error']} {r['target']:.0e}: {r['base']} vs {r['against']}: {ratio_text(r)}",
                  flush=True)
    scale = []
    if not a.no_scaling:
        scale = scaling("reference", Ns, t_ends, sst, limits, repeats, budget)
        plot_scaling([r for r in scale if r["axis"] == "N"], "N", "segments N", "reference scene, cost against N",
                     a.out_dir / "wp_scaling_N.png")
        plot_scaling([r for r in scale if r["axis"] == "t_end_s"], "t_end_s", "simulated time [s]",
                     f"reference scene, N = {t_ends[0]}, cost against simulated time", a.out_dir / "wp_scaling_time.png")
        summary["scaling"] = scale
    write_section(a.out_dir / "RESULTS.md", section(cmd, done, scale, sst, a.out_dir))
    summary["wall_time_s"] = time.perf_counter() - t0
    (a.out_dir / "wp_results.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"done in {summary['wall_time_s']:.0f} s: {a.out_dir}")


if __name__ == "__main__":
    main()
