"""Work-precision benchmark of the transient core (issue 3): dynsim (IDA) against scipy's solve_ivp.

    .venv/bin/python benchmarks/bench_transient.py                 # N = 64 and 512, scaling to 4096
    .venv/bin/python benchmarks/bench_transient.py --N 64 --quick  # a smaller sweep

Both integrate the same equations with the same code: scipy gets ``DeaSystem.rhs`` (the compiled rows of
dynsim.kernel; the film has inertia, so the DAE is an ODE with M = I) and its analytic Jacobian (sparse for
BDF and Radau, dense for LSODA), and the same per-state absolute tolerances as dynsim at each rtol. Both
report the terminal current as the rate of the total charge, C0 sum du_j/dt: dynsim from IDA's interpolated
derivative, scipy from the derivative of its dense output (a central difference of the interpolant, 1 ns;
50-250x more accurate than the link current (v_s - v_1) / (R_s + r_1) for every method on this scene, whose
feed drop is 2e-3 of the drive; dynsim's plan makes the same choice, docs/architecture.md). Errors are measured
on 2001 uniform samples against a dynsim run at rtol 1e-11, which is itself checked against Radau at rtol
1e-10. Times are medians of repeats on a shared, noisy machine, taken in rounds that cycle through every
configuration (a change of load hits all alike); compare the ratios. Results go to
benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).parent))
from common import interleaved  # noqa: E402
from reference import reference_scene  # noqa: E402

from dynsim.result import TransientResult  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402
from dynsim.solve import Solution, rates_of  # noqa: E402

GRID = 2001
NAMES = ["stretch", "current_A"]


def dynsim_run(N, rtol):
    sim = Simulation(reference_scene(N, rtol))
    return sim, sim.run


def outputs_on_grid_dynsim(res):
    return {n: res[n] for n in NAMES}


def scipy_solver(sim: Simulation, method: str, rtol: float):
    s = sim.system
    atol = sim.plan.tolerances(sim.scene.replace(analysis={"rtol": rtol}), s).atol
    t_end = sim.scene.analysis.t_end_s
    t_eval = np.linspace(0.0, t_end, GRID)
    y0, _ = s.initial_state()
    n = s.n
    rows, cols = s.pat_rows, s.pat_cols

    def jac_sparse(t, y):
        return sp.csc_matrix((s.jac_values(t, y), (rows, cols)), shape=(n, n))

    def jac_dense(t, y):
        return s.jacobian_dense(t, y)

    def run():
        sol = solve_ivp(s.rhs, (0.0, t_end), y0, method=method, rtol=rtol, atol=atol, dense_output=True,
                        jac=jac_dense if method == "LSODA" else jac_sparse)
        if not sol.success:
            return sol, None, None
        d = 1e-9  # derivative of the dense output's local polynomial
        lo, hi = np.maximum(t_eval - d, 0.0), np.minimum(t_eval + d, t_end)
        Yp = ((sol.sol(hi) - sol.sol(lo)) / (hi - lo)).T
        return sol, sol.sol(t_eval).T, Yp

    return run


def scipy_outputs(sim, Y, Yp):
    t = np.linspace(0.0, sim.scene.analysis.t_end_s, GRID)
    fake = Solution(t, Y, rates_of(sim.system, Yp), np.full(len(t), sim.system.lam0))
    res = TransientResult(sim.system, fake, sim.plan)
    return res._evaluate(t, Y, fake.lam_max, NAMES, Yp)


def errors(d, ref):
    e_lam = np.max(np.abs(d["stretch"] - ref["stretch"])) / np.ptp(ref["stretch"])
    i_ref = ref["current_A"]
    amp = 0.5 * np.ptp(i_ref[GRID // 5:])  # AC amplitude after the switch-on transient
    e_i = np.max(np.abs(d["current_A"] - i_ref)[GRID // 5:]) / amp
    return float(e_lam), float(e_i)


def sweep(N, repeats, quick, budget_s):
    ref_sim, ref_run = dynsim_run(N, 1e-11)
    ref = outputs_on_grid_dynsim(ref_run())
    radau_ref = scipy_outputs(ref_sim, *scipy_solver(ref_sim, "Radau", 1e-10)()[1:])
    ref_check = errors(radau_ref, ref)
    rtols = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8] if not quick else [1e-3, 1e-5, 1e-7]
    configs = [("dynsim (IDA)", rtol, *dynsim_run(N, rtol)) for rtol in rtols]
    sim, _ = dynsim_run(N, 1e-6)
    for method in ("LSODA", "BDF", "Radau"):
        for rtol in ([1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8] if not quick else [1e-4, 1e-6, 1e-8]):
            configs.append((f"scipy {method}", rtol, sim, scipy_solver(sim, method, rtol)))
    results = interleaved([(label, run) for label, _, _, run in configs], repeats, budget_s)
    rows = []
    for (label, rtol, sim_k, _), timed_out in zip(configs, results):
        if timed_out is None:
            continue
        t, out = timed_out
        if label.startswith("dynsim"):
            rows.append((label, rtol, t, *errors(outputs_on_grid_dynsim(out), ref), out.stats["step_attempts"]))
            continue
        sol, Y, Yp = out
        if not sol.success:
            rows.append((label, rtol, float("nan"), float("nan"), float("nan"), 0))
            continue
        rows.append((label, rtol, t, *errors(scipy_outputs(sim_k, Y, Yp), ref), len(sol.t)))
    return rows, ref_check


def time_at_error(rows, solver, col):
    """Wall time a solver needs for a target error: log-log interpolation between its runs; below its
    loosest run's error the loosest run's time (an upper bound); None beyond its tightest run."""
    pts = sorted((r[col], r[2]) for r in rows if r[0] == solver and np.isfinite(r[2]))

    def at(target):
        if not pts:
            return None, ""
        e = np.array([p[0] for p in pts])
        t = np.array([p[1] for p in pts])
        if target < e.min():
            return None, ""
        if target > e.max():
            return float(t[np.argmax(e)]), "<="
        return float(np.exp(np.interp(np.log(target), np.log(e), np.log(t)))), ""
    return at


def speedups(rows, targets=(1e-3, 1e-4, 1e-5)):
    """(error kind, target, dynsim time, bound, best scipy time, method, speed-up text) per target."""
    out = []
    solvers = sorted({r[0] for r in rows if r[0].startswith("scipy")})
    for col, what in ((3, "stretch"), (4, "current")):
        for E in targets:
            d, d_bound = time_at_error(rows, "dynsim (IDA)", col)(E)
            cands = [(time_at_error(rows, s, col)(E), s) for s in solvers]
            cands = [((t, b), s) for (t, b), s in cands if t is not None]
            if d is None or not cands:
                out.append((what, E, d, None, None, "n/a (not reached)"))
                continue
            (tb, b_bound), sb = min(cands)
            ratio = tb / d
            exact = not d_bound and not b_bound
            text = f"{ratio:.1f}x" if exact else (f">= {ratio:.1f}x" if d_bound and not b_bound else f"~{ratio:.1f}x (both bounds)")
            out.append((what, E, d, tb, sb, text))
    return out


def scaling(Ns, repeats):
    """Per N at rtol 1e-6: the run with 2001 outputs and the integration alone (2 outputs), interleaved."""
    configs, plans = [], []
    for N in Ns:
        sim, run = dynsim_run(N, 1e-6)
        bare = Simulation(reference_scene(N, 1e-6).replace(analysis={"output_points": 2}))
        configs += [((N, "outputs"), run), ((N, "bare"), bare.run)]
        plans.append(sim.plan.storage)
    results = interleaved(configs, repeats)
    rows = []
    for k, (N, storage) in enumerate(zip(Ns, plans)):
        (t, res), (t_bare, _) = results[2 * k], results[2 * k + 1]
        rows.append((N, storage, t, t_bare, res.stats["step_attempts"], res.stats["residual_evaluations"],
                     res.stats["jacobian_evaluations"]))
    return rows


READING = (
    "Reading: at small N both integrators run at the floor of their Python interfaces. Per step, IDA through "
    "scikit-sundae costs the residual callback's array wrapping, IDA's own work and our compiled residual; each "
    "interpolated output costs another scikit-sundae loop iteration; LSODA through solve_ivp costs its Python "
    "step loop and dense output. IDA takes only somewhat fewer steps than LSODA at equal stretch error, so the "
    "ratio at N = 64 is the ratio of these per-step floors. At N = 512 the scipy methods pay for dense (LSODA) "
    "or sparse (BDF, Radau) LU factorisations that grow with N, IDA's band solve does not.")


SCALING_READING = (
    "Reading: the integration scales with N (the step count grows slowly with N). The 2001 stored outputs "
    "are two arrays of 2001 x n doubles that scikit-sundae allocates per run: at N = 4096 each is 66 MB, above "
    "glibc's largest mmap threshold (32 MB), so every run maps and faults in fresh pages, while at N = 1024 "
    "(16 MB) the allocator reuses freed memory. That memory cost, not the integration, makes the total time "
    "grow faster than N on the last step: measured once, with MALLOC_MMAP_THRESHOLD_=2000000000 in the "
    "environment the N = 4096 run with outputs took 0.66 s instead of 1.00 s (integration alone 0.62 s).")


def breakdown(N: int, repeats: int, rtol: float = 1e-3):
    """Where dynsim's time goes at one rtol: the run with 2001 outputs and without outputs, the steps, the
    compiled residual's cost per call, and LSODA's cost per step at about the same stretch error."""
    sim_out, run_out = dynsim_run(N, rtol)
    sim_bare = Simulation(reference_scene(N, rtol).replace(analysis={"output_points": 2}))
    run_lsoda = scipy_solver(sim_out, "LSODA", rtol * 1e-2)
    (t_out, res), (t_bare, _), (t_l, (sol, _, _)) = interleaved(
        [("outputs", run_out), ("bare", sim_bare.run), ("lsoda", run_lsoda)], repeats)
    s = sim_out.system
    residual = s.residual_function()
    y, _ = s.initial_state()
    yp, out = np.zeros(s.n), np.empty(s.n)
    calls = 20000
    t0 = time.perf_counter()
    for _ in range(calls):
        residual(0.01, y, yp, out)
    t_call = (time.perf_counter() - t0) / calls
    steps, nres = res.stats["step_attempts"], res.stats["residual_evaluations"]
    return [("dynsim run, 2001 outputs", f"{t_out:.4f}", ""),
            ("dynsim run, no outputs", f"{t_bare:.4f}", f"{steps} steps, {nres} residuals, "
             f"{res.stats['jacobian_evaluations']} Jacobians: {1e6 * t_bare / steps:.1f} us per step"),
            ("IDA's 2001 interpolated outputs", f"{t_out - t_bare:.4f}", f"{1e6 * (t_out - t_bare) / GRID:.1f} us per output"),
            ("compiled residual, one call from Python", f"{t_call:.2e}", f"{nres} calls: {t_call * nres:.4f} s"),
            (f"scipy LSODA at rtol {rtol * 1e-2:.0e}", f"{t_l:.4f}",
             f"{len(sol.t)} steps, {sol.nfev} residuals: {1e6 * t_l / len(sol.t):.1f} us per step incl. outputs")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--N", type=int, nargs="+", default=[64, 512])
    ap.add_argument("--scaling", type=int, nargs="*", default=[16, 64, 256, 1024, 4096])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--breakdown", type=int, default=64, help="N of the time breakdown (0: skip)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--budget", type=float, default=60.0, help="stop tightening a scipy method past this many s")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("RESULTS.md"))
    a = ap.parse_args(argv)
    lines = ["## Transient core: dynsim (IDA) against scipy solve_ivp (issue 3)", "",
             f"Command: `.venv/bin/python benchmarks/bench_transient.py {' '.join(sys.argv[1:])}`".rstrip(), "",
             "Reference scene `benchmarks/reference.py`: equibiaxial Gent (Jm 104.6), one viscous branch, inertia, "
             "percolation sheet resistance 1 MOhm/sq (no memory), 1500 V bias + 1000 V sine at 200 Hz, 50 ms. "
             "Errors: max over 2001 samples, stretch relative to its swing, current relative to its AC amplitude "
             "(after the first 10 ms), against dynsim at rtol 1e-11. Time: median of "
             f"{a.repeats} interleaved rounds after a warm-up, wall seconds.", ""]
    for N in a.N:
        rows, check = sweep(N, a.repeats, a.quick, a.budget)
        lines += [f"### N = {N}", "",
                  f"Reference check: Radau at rtol 1e-10 differs from the reference by {check[0]:.1e} (stretch) "
                  f"and {check[1]:.1e} (current).", "",
                  "| solver | rtol | time [s] | stretch error | current error | step attempts (dynsim) / steps (scipy) |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r[0]} | {r[1]:.0e} | {r[2]:.4f} | {r[3]:.2e} | {r[4]:.2e} | {r[5]} |" for r in rows]
        lines += ["", "Speed-up at equal error: log-log interpolation of each solver's time against its error; where even "
                  "dynsim's loosest run is more accurate than the target, its time is an upper bound and the speed-up "
                  "a lower bound (>=). Best scipy method at that error:", "",
                  "| error in | target | dynsim [s] | best scipy [s] | method | speed-up |", "|---|---|---|---|---|---|"]
        for what, E, d, tb, sb, text in speedups(rows):
            if tb is None:
                lines.append(f"| {what} | {E:.0e} | {'-' if d is None else f'{d:.4f}'} | - | | {text} |")
            else:
                lines.append(f"| {what} | {E:.0e} | {d:.4f} | {tb:.4f} | {sb} | {text} |")
        lines.append("")
        print("\n".join(lines[-(len(rows) + 16):]), flush=True)
    if a.breakdown:
        lines += [f"### Where the time goes (N = {a.breakdown}, dynsim at rtol 1e-3)", "",
                  "| part | time [s] | note |", "|---|---|---|"]
        lines += [f"| {p} | {t} | {n} |" for p, t, n in breakdown(a.breakdown, a.repeats)]
        lines += ["", READING, ""]
    if a.scaling:
        sc = scaling(a.scaling, a.repeats)
        lines += ["### Cost against N (dynsim, rtol 1e-6)", "",
                  "With 2001 outputs and for the integration alone (2 outputs); the ratios are to the previous N.", "",
                  "| N | Jacobian | time [s] | no outputs [s] | step attempts | residuals | Jacobians "
                  "| per step, no outputs [us] | time ratio | no-output ratio | per-step ratio |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        prev = None
        for N, storage, t, t_bare, steps, nfev, njev in sc:
            per_step = t_bare / steps
            r = ["", "", ""] if prev is None else [f"{t / prev[1]:.2f} (N x{N / prev[0]:.0f})",
                                                    f"{t_bare / prev[2]:.2f}", f"{per_step / prev[3]:.2f}"]
            lines.append(f"| {N} | {storage} | {t:.4f} | {t_bare:.4f} | {steps} | {nfev} | {njev} "
                         f"| {1e6 * per_step:.1f} | {r[0]} | {r[1]} | {r[2]} |")
            prev = (N, t, t_bare, per_step)
        lines += ["", SCALING_READING, ""]
    text = "\n".join(lines) + "\n"
    print(text)
    old = a.out.read_text() if a.out.exists() else ""
    marker = "## Transient core"
    keep = old[: old.index(marker)] if marker in old else old
    rest = ""
    if marker in old:
        after = old[old.index(marker):]
        nxt = after.find("\n## ", 1)
        rest = after[nxt + 1:] if nxt >= 0 else ""
    a.out.write_text((keep or "# Benchmark results\n\nMachine: 2 shared cores; times are medians, compare ratios.\n\n")
                     + text + ("\n" + rest if rest else ""))


if __name__ == "__main__":
    main()
