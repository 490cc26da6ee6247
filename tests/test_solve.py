"""The IDA wrapper (dynsim/solve.py): output rows, edges, events, failures, memory, and the ledger's accuracy."""

import math
import time
from pathlib import Path

import numpy as np
import pytest

from dynsim import builtin, constitutive as con
from dynsim.analysis.quasistatic import solve_quasistatic
from dynsim.errors import SceneError, SolverError
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.solve import SAME_TIME, _ida, _IdaFailure, breakpoint_count, integrate, memory_estimate


def uniform(scene):
    return scene.replace(analysis={"output_grid": "uniform"})


# -- the output grid (issue 9 item 9) ---------------------------------------------------------------------
def midpoint_error(scene, result, name):
    """Largest error, against the swing, of the straight line between consecutive rows (what a plot of the
    CSV shows) at the midpoints, where IDA's own interpolation is the truth."""
    t = result.t
    mid = 0.5 * (t[1:] + t[:-1])
    m = Simulation(scene).run(output_times=mid)
    x = result[name]
    return np.abs(0.5 * (x[1:] + x[:-1]) - m[name][np.isin(m.t, mid)]).max() / np.ptp(x)


@pytest.mark.parametrize("name", ["vhb_pull_in", "vhb_step"])
def test_rows_resolve_the_solution(name):
    """The default rows resolve stretch and current to 1e-3 of their swing between rows; the uniform grid
    did not (vhb_pull_in: 31 rows up to its stop at 0.29 ms of 10 ms, current off by 0.16 of its swing;
    vhb_step: stretch 0.11, current 0.31)."""
    sc = builtin.load(name)
    steps, flat = Simulation(sc).run(), Simulation(uniform(sc)).run()
    assert max(midpoint_error(sc, steps, q) for q in ("stretch", "current_A")) < 1e-3
    assert max(midpoint_error(sc, flat, q) for q in ("stretch", "current_A")) > 1e-2


def test_rows_are_dense_up_to_a_stop():
    sc = builtin.load("vhb_pull_in")
    r = Simulation(sc).run()
    (ev,) = r.events
    assert ev.name == "pull_in" and r.solution.stopped_early
    assert r.t[-1] == ev.time_s  # the stop is the last row
    assert len(r.t) > 10 * len(Simulation(uniform(sc)).run().t)


def _ringing_frequency_bounds(sim, lam_lo, lam_hi, V):
    """Closed-form undamped frequency [Hz] of the membrane about stretch lam at source voltage V (MODEL.md
    section 4): sqrt(k / m) / 2 pi with k the equilibrium spring's and the unrelaxed branches' stiffness
    less the Maxwell softening e'(lam) V**2 (voltage held: the feed RC is short against the period)."""
    mech, lam0, sc = sim.system.mech, sim.system.lam0, sim.scene
    fs = []
    for lam in np.linspace(lam_lo, lam_hi, 21):
        k = float(mech.elastic_stiffness(lam) - mech.load_stiffness(lam)) + sum(
            float(con.nominal_stiffness(mech.mode, lam / lam0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2
            for b in sc.elastomer.branches)
        h = 1e-6
        k -= float(mech.maxwell_coefficient(lam + h) - mech.maxwell_coefficient(lam - h)) / (2 * h) * V**2
        fs.append(math.sqrt(k / mech.inertia) / (2 * math.pi))
    return min(fs), max(fs)


def test_rows_resolve_the_ringing_of_vhb_step():
    """vhb_step rings at its membrane resonance after the 4 kV edge: at least 20 rows per period of the
    closed-form resonance (the uniform grid gave about 3), and the rows show that resonance."""
    sc = builtin.load("vhb_step")
    sim = Simulation(sc)
    r = sim.run()
    t, lam = r["time_s"], r["stretch"]
    edge_end = sc.drive.start_s + sc.drive.rise_s
    ring = (t > edge_end) & (t < edge_end + 0.03)
    f_lo, f_hi = _ringing_frequency_bounds(sim, lam[ring].min(), lam[ring].max(), sc.drive.amplitude_V)
    peaks = t[ring][1:-1][(lam[ring][1:-1] > lam[ring][:-2]) & (lam[ring][1:-1] > lam[ring][2:])]
    f_rows = 1.0 / np.mean(np.diff(peaks))
    assert len(peaks) >= 3 and 0.9 * f_lo < f_rows < 1.1 * f_hi, (f_rows, f_lo, f_hi)
    T = 1.0 / f_hi  # the shortest closed-form period
    for grid, r_ in (("steps", r), ("uniform", Simulation(uniform(sc)).run())):
        per_period = [np.count_nonzero((r_.t >= a) & (r_.t < a + T)) for a in edge_end + T * np.arange(4)]
        assert (min(per_period) >= 20) == (grid == "steps"), (grid, per_period)


LOW_FEED = dict(drive={"series_resistance_ohm": 0.0}, electrodes={"sheet_resistance_ohm_per_sq": 1.0})


@pytest.mark.parametrize("name, changes", [("vhb_step", {}), ("vhb_sine", LOW_FEED)])
def test_step_rows_are_idas_own_steps_and_agree_with_its_interpolation(name, changes):
    """At the same times IDA's interpolation (explicit output times) and the step rows agree within the
    tolerance in every output, also those read from y' (the low-feed sine's current is the rate of charge);
    the ledger is the same."""
    sc = builtin.load(name).replace(analysis={"t_end_s": 0.05}, **changes)
    a = Simulation(sc).run()
    times = np.union1d(a.t[1::3], np.linspace(0.0, 0.05, 301))
    b = Simulation(sc).run(output_times=times)
    common = np.isin(b.t, a.t)
    assert common.sum() > len(a.t) / 3
    rtol = sc.analysis.rtol
    for name in ("stretch", "stretch_rate_per_s", "current_A", "charge_C", "terminal_voltage_V",
                 "electrostatic_energy_J", "viscous_stress_Pa"):
        xa, xb = a[name][np.isin(a.t, b.t[common])], b[name][common]
        assert np.abs(xa - xb).max() <= 10 * rtol * np.ptp(xa), name
    la, lb = a.ledger(), b.ledger()
    assert abs(la["source_energy_J"] - lb["source_energy_J"]) <= 10 * rtol * abs(la["source_energy_J"])
    # the uniform grid gets edges as rows too, and all count the same integration intervals
    u = Simulation(uniform(sc)).run()
    edges = list(a.system.iter_breakpoints(0.05))
    for r in (a, b, u):
        assert np.all(np.diff(r.t) > 0) and r.t[0] == 0.0 and r.t[-1] == 0.05
        assert all(np.any(r.t == e) for e in edges)
        assert r.stats["integration_intervals"] == len(edges) + 1 and "segments" not in r.stats


def test_output_points_bounds_the_step_rows():
    sc = builtin.load("vhb_sine")
    r = Simulation(sc.replace(analysis={"output_points": 50})).run()
    assert len(r.t) == 50 and r.stats["steps"] > 1000  # thinned from thousands of IDA steps
    gaps = np.diff(r.t)
    assert gaps.max() < 0.1 * sc.analysis.t_end_s  # no hole in the run (uniform would be 0.02)


def test_stop_and_flagged_events_are_rows_on_both_grids():
    """vhb_pull_in with the pull-in only flagged runs on into the electrode's percolation limit, which stops."""
    sc = builtin.load("vhb_pull_in").replace(events={"pull_in": "flag"})
    for r in (Simulation(sc).run(), Simulation(uniform(sc)).run()):
        names = [e.name for e in r.events]
        assert names == ["pull_in", "percolation_loss"], names
        assert [e.action for e in r.events] == ["flag", "stop"]
        assert all(np.any(r.t == e.time_s) for e in r.events)
        assert r.t[-1] == r.events[-1].time_s


# -- output times near edges and IDA's flags (issue 13 item 2) -------------------------------------------
def test_output_time_within_rounding_of_a_breakpoint_runs():
    """linspace(0, t_end, 51) puts an output ~1e-18 s after a stair edge: IDA returned IDA_TOO_CLOSE (-60),
    which scikit-sundae turned into KeyError: -60. The edge itself is the row."""
    t_end = 0.01 + 5 * 0.01  # 0.060000000000000005, as a user's start + steps x duration
    sc = Scene.from_dict({"drive": {"waveform": "staircase", "step_V": 100.0, "step_duration_s": 0.01, "steps": 5,
                                    "rise_s": 1e-4, "start_s": 0.01},
                          "analysis": {"kind": "transient", "t_end_s": t_end, "output_points": 51, "segments": 2,
                                       "output_grid": "uniform"}})
    sim = Simulation(sc)
    edges = np.fromiter(sim.system.iter_breakpoints(t_end), float)
    gaps = np.linspace(0.0, t_end, 51)[:, None] - edges[None, :]
    assert np.any((gaps > 0) & (gaps < 1e-15))  # the case that failed
    r = sim.run()
    assert all(np.any(r.t == e) for e in edges)
    assert np.diff(r.t).min() > SAME_TIME * t_end
    assert r["source_voltage_V"][-1] == pytest.approx(500.0)


def test_forced_ida_failure_is_a_solver_error_with_a_hint():
    """A step budget far too small: IDA's TOO_MUCH_WORK on both paths, with the time and state."""
    sc = builtin.load("vhb_step").replace(analysis={"t_end_s": 0.01})
    sim = Simulation(sc)
    for times in (None, np.linspace(0.0, 0.01, 11)):
        with pytest.raises(SolverError) as err:
            integrate(sim.system, 0.01, sim.tolerances, storage=sim.plan.storage, max_step=1e-7,
                      max_num_steps=20, max_outputs=10, output_times=times, voltage_of=sim._terminal_voltage)
        e = err.value
        assert "IDA_TOO_MUCH_WORK" in str(e) and "too much work" in e.hint
        assert 0.0 <= e.time_s < 0.01 and "stretch" in e.state


def test_the_step_budget_does_not_depend_on_the_output_grid():
    """More than max_num_steps steps within one window of t_end / (output_points - 1) is too much work on
    every grid: where the step grid passes, a sparser uniform grid passes too (IDA counts per output call, so
    its long intervals are split; before, a 7-point rerun of a random scene failed where its 8-point step grid
    ran, tests/test_properties.py). Both solve paths reach the same verdicts."""
    from dynsim import ida_direct

    sc = builtin.load("vhb_step").replace(analysis={"t_end_s": 0.01})
    sim = Simulation(sc)
    verdicts = {}
    for name, run in (("scikit", integrate), ("compiled", ida_direct.integrate)):
        for limit in (25, 50, 100, 200, 400, 800):
            ok = []
            for times in (None, np.linspace(0.0, 0.01, 7), np.linspace(0.0, 0.01, 3)):
                try:
                    run(sim.system, 0.01, sim.tolerances, storage=sim.plan.storage, max_num_steps=limit,
                        max_outputs=8, output_times=times, voltage_of=sim._terminal_voltage)
                    ok.append(True)
                except SolverError as e:
                    assert "IDA_TOO_MUCH_WORK" in str(e)
                    ok.append(False)
            assert not ok[0] or all(ok), (name, limit, ok)  # the step grid passes: every grid passes
            verdicts.setdefault(name, []).append(ok)
    assert verdicts["scikit"] == verdicts["compiled"]
    steps_grid = [ok[0] for ok in verdicts["scikit"]]
    assert not steps_grid[0] and steps_grid[-1], verdicts  # the budgets span failure and success


def test_unmapped_ida_flag_is_translated():
    """scikit-sundae raises KeyError for IDA_TOO_CLOSE (-60, missing from its table): the wrapper names it."""
    from sksundae.ida import IDA

    def resfn(t, y, yp, res):
        res[0] = yp[0] + y[0]

    solver = IDA(resfn)
    solver.init_step(1.0, np.array([1.0]), np.array([-1.0]))
    with pytest.raises(_IdaFailure) as err:
        _ida(solver.step, float(np.nextafter(1.0, 2.0)), method="normal", tstop=None)  # one ulp after the start
    assert err.value.flag == -60


# -- memory (issue 13 item 3) -----------------------------------------------------------------------------
@pytest.mark.parametrize("changes, solver, key", [
    # the compiled band path stores no n x n matrix: what is too large are 1000 rows of 1e5 states; scikit-
    # sundae hands its band Jacobian as an n x n array (74.5 GiB here), the largest item, named by the segments
    ({"analysis": {"segments": 100000}}, "scikit", "analysis.segments"),
    ({"analysis": {"segments": 100000}}, "compiled", "analysis.output_points"),
    ({"analysis": {"output_points": 10**7}}, None, "analysis.output_points"),
    ({"drive": {"waveform": "square", "frequency_Hz": 1e9}, "analysis": {"t_end_s": 1.0}}, None, "drive.frequency_Hz"),
    ({"drive": {"waveform": "square", "frequency_Hz": 1e5}, "analysis": {"t_end_s": 2.0}}, None, "drive.frequency_Hz"),
])
def test_oversized_runs_are_refused_fast_naming_the_key(changes, solver, key):
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as err:
        Simulation(builtin.load("vhb_step").replace(**changes)).run(solver=solver)
    # before anything is allocated or solved: a guard against a hang, not a speed test (these sizes would
    # take minutes or run out of memory)
    assert time.perf_counter() - t0 < 20.0
    assert err.value.key == key
    assert "memory_limit_bytes" in str(err.value) or "restart edges" in str(err.value)


def test_a_large_band_scene_off_the_compiled_path_converges_and_its_dense_buffer_is_estimated():
    """A user drive function has no compiled twin, so its band scene runs on scikit-sundae, which hands the
    Jacobian callback a dense n x n array. The benchmark scene (a 1 Mohm/sq percolating line, whose charge rows
    all see the stretch) at 2103 states with its sine as a function: the same work as the compiled path on the
    compiled sine within 2x and the same stretch and charge to 1e-6 of their swings (IDA's own
    difference-quotient band, which has no n x n array, groups the stretch's column with band columns:
    523,388 residuals and 40 s against 1,369 and 0.5 s), and the memory estimate charges the n x n array, so
    that the guard refuses it above the limit, naming the key."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from reference import reference_scene

    base = reference_scene(2100).replace(analysis={"t_end_s": 2e-3, "output_points": 21})
    sc = base.replace(drive={"waveform": "function", "function": "drive_functions:reference_sine"})
    sim = Simulation(sc)
    n = sim.system.n
    assert sim.plan.storage == "band" and n > 2048
    r = sim.run()
    assert r.stats.get("solver") != "compiled"
    ref = Simulation(base).run(solver="compiled")  # the analytic band, the same drive as a compiled sine
    assert r.stats["residual_evaluations"] < 2 * ref.stats["residual_evaluations"], (r.stats, ref.stats)
    for name in ("stretch", "charge_C"):
        swing = np.ptp(ref[name])
        assert np.max(np.abs(r[name] - ref[name])) < 1e-6 * swing, name
    est = memory_estimate(sim.system, "band", 23, compiled=False)
    assert est["jacobian"] >= 8.0 * n * n
    with pytest.raises(SceneError) as err:
        Simulation(sc.replace(analysis={"memory_limit_bytes": 0.5 * 8.0 * n * n})).run()
    assert err.value.key == "analysis.segments" and "memory_limit_bytes" in str(err.value)


def test_quasistatic_points_are_refused_above_the_limit():
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as err:
        solve_quasistatic(builtin.load("seed_emi").replace(analysis={"points": 10**7}))
    assert err.value.key == "analysis.points" and time.perf_counter() - t0 < 1.0
    ok = solve_quasistatic(builtin.load("seed_emi").replace(analysis={"points": 5000, "memory_limit_bytes": 5000 * 257}))
    assert len(ok.stretch) == 5000


@pytest.mark.parametrize("solver", ["scikit", "compiled"])
def test_a_run_just_under_its_memory_limit_works_and_the_estimate_bounds_it(solver):
    """The band path with 300 segments, on each solve path with its own estimate: the estimate covers the
    numpy memory the run allocates (traced; the compiled path's band matrix is SUNDIALS' own, measured by RSS
    in the report of issue 13 item 3), a limit 1 % above it runs, 1 % below it is refused."""
    import tracemalloc

    sc = builtin.load("vhb_step").replace(analysis={"segments": 300, "t_end_s": 0.005, "output_points": 200})
    sim = Simulation(sc)
    assert sim.plan.storage == "band"
    n_edges = 2 + 2  # the start, the step's two corners, the end: each a row
    est = sum(memory_estimate(sim.system, "band", 200 + n_edges, compiled=solver == "compiled").values())
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        Simulation(sc.replace(analysis={"memory_limit_bytes": 1.01 * est})).run(solver=solver)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak < est, (peak, est)
    with pytest.raises(SceneError):
        Simulation(sc.replace(analysis={"memory_limit_bytes": 0.99 * est})).run(solver=solver)


@pytest.mark.parametrize("drive, load", [
    ({"waveform": "step", "start_s": 1e-3}, {}),
    ({"waveform": "ramp", "start_s": 0.0}, {}),
    ({"waveform": "square", "frequency_Hz": 730.0, "duty": 0.3, "start_s": 2e-4}, {}),
    ({"waveform": "square", "frequency_Hz": 1e4, "rise_s": 1e-3}, {}),
    ({"waveform": "staircase", "steps": 7, "step_duration_s": 1e-3}, {}),
    ({"waveform": "pwl", "times_s": [0.0, 1e-3, 2e-3, 0.5], "voltages_V": [0.0, 1.0, 2.0, 3.0]}, {}),
    ({"waveform": "sine"}, {"kind": "prescribed", "times_s": [0.0, 2e-3, 4e-3], "stretches": [1.0, 1.1, 1.05]}),
])
def test_breakpoint_count_bounds_the_listed_breakpoints(drive, load):
    sc = Scene.from_dict({"drive": drive, "load": load, "analysis": {"kind": "transient", "t_end_s": 0.01}})
    system = Simulation(sc).system
    n, key, value = breakpoint_count(system, 0.01)
    listed = sum(1 for _ in system.iter_breakpoints(0.01))
    assert listed <= n <= listed + 4, (n, listed)


# -- events (issue 13 item 7) -----------------------------------------------------------------------------
def lock_scene(policy):
    """A film prestretched into the last 1 % of its Gent lock (lock stretch ~3.0 at Jm = 15)."""
    return Scene.from_dict({"elastomer": {"lock_Jm": 15.0}, "load": {"prestretch": 2.995},
                            "drive": {"waveform": "dc", "amplitude_V": 10.0, "series_resistance_ohm": 1e4},
                            "analysis": {"kind": "transient", "t_end_s": 1e-3, "segments": 2},
                            "events": {"gent_lock": policy}})


def test_a_start_past_the_lock_threshold_is_reported_at_t0():
    sc = lock_scene("stop")
    mech = Simulation(sc).system.mech
    assert (mech.mode.I1(2.995) - 3.0) / 15.0 > 0.99  # past the event's threshold at rest
    r = Simulation(sc).run()
    (ev,) = r.events
    assert (ev.name, ev.time_s, ev.action) == ("gent_lock", 0.0, "stop") and ev.stretch == pytest.approx(2.995)
    assert r.solution.stopped_early and len(r.t) == 1
    r = Simulation(lock_scene("flag")).run()
    assert [(e.name, e.time_s) for e in r.events] == [("gent_lock", 0.0)]
    assert r.t[-1] == 1e-3 and not r.solution.stopped_early


def test_a_flagged_event_is_reported_once_per_crossing():
    """Percolation loss flagged while a pwl drive adds edges after it: each report is one downward crossing
    of the event function along the rows (scikit-sundae's root list is cumulative: main reported every
    earlier root again in each later interval)."""
    sc = builtin.load("vhb_pull_in").replace(
        events={"pull_in": "off", "percolation_loss": "flag"}, electrodes={"memory": False},
        drive={"waveform": "pwl", "times_s": [0.0, 1e-4, 2e-3, 2.1e-3, 3e-3, 4e-3],
               "voltages_V": [0.0, 2500.0, 2500.0, 0.0, 0.0, 0.0]},
        analysis={"t_end_s": 5e-3})
    for sc_ in (sc, uniform(sc)):
        sim = Simulation(sc_)
        r = sim.run()
        reports = [e.time_s for e in r.events if e.name == "percolation_loss"]
        names, g, _ = sim.system.event_functions(None)
        k = names.index("percolation_loss")
        gk = np.array([g(t, y)[k] for t, y in zip(r.t, r.solution.y)])
        tol = 1e-9 * np.abs(gk).max()
        downward = np.count_nonzero((gk[:-1] > tol) & (gk[1:] <= tol))
        assert len(reports) == downward >= 1, (reports, downward)
        assert np.all(np.diff(reports) > SAME_TIME * 5e-3)


# -- the drive's value in the failure hint (issue 13 item 9) ----------------------------------------------
def test_a_non_finite_drive_is_named_not_the_tolerances(monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    data = {"drive": {"waveform": "function", "function": "drive_functions:neg_inf_after",
                      "series_resistance_ohm": 1e4},
            "analysis": {"kind": "transient", "t_end_s": 2e-3, "segments": 4}}
    sim = Simulation(Scene.from_dict(data))
    for times in (None, np.linspace(0.0, 5e-3, 11)):  # IDA stepped in Python, and its own loop
        with pytest.raises(SolverError) as err:  # the drive turns -inf at 3 ms, after the scene's t_end
            integrate(sim.system, 5e-3, sim.tolerances, storage=sim.plan.storage, first_step=sim.plan.first_step,
                      voltage_of=sim._terminal_voltage, output_times=times, max_num_steps=2000)
        e = err.value
        assert "drive.function" in e.hint and "not finite" in e.hint and "-inf" in e.hint, e
        assert e.time_s <= 3e-3 + 1e-12
    with pytest.raises(SolverError, match="drive.function"):
        sim.run(t_end=5e-3)
    # within the scene's own t_end the tolerances would scale with an infinite peak: refused up front
    data["analysis"]["t_end_s"] = 5e-3
    with pytest.raises(SceneError) as err:
        Simulation(Scene.from_dict(data))
    assert err.value.key == "drive.function"


# -- the ledger at loose tolerances (issue 13 item 6) -----------------------------------------------------
@pytest.mark.parametrize("rtol", [1e-4, 1e-6, 1e-8])
def test_ledger_closes_at_the_states_accuracy_on_a_low_resistance_sine(rtol):
    """vhb_sine fed without series resistance through 1 ohm/sq electrodes: the source power v_s i0 with i0 a
    small difference of kilovolts. main closed the ledger to 5.5e-3 at rtol 1e-4 (734,009 steps, a
    Jacobian per step), 2.6e-5 at 1e-6 and 1.7e-6 at 1e-8. At 1e-8 the link current is resolved only to
    the rounding of v_s - v_1 (IDA's rtol at its floor of 1e-12): there only IDA's health is asserted."""
    sc = builtin.load("vhb_sine").replace(analysis={"rtol": rtol, "t_end_s": 0.05}, **LOW_FEED)
    r = Simulation(sc).run()
    ledger = r.ledger()
    assert ledger["relative_residual"] < (10 * rtol if rtol > 1e-8 else 1e-5), ledger
    # Newton healthy: the ledger's rows in the Newton matrix keep IDA from a Jacobian every few steps
    assert r.stats["jacobian_evaluations"] < 0.1 * r.stats["step_attempts"], r.stats


def test_switched_runs_are_refused_before_solving_when_too_big():
    """Drive circuits and breakdown run on dynsim.switched: the memory estimate refuses there too, before any
    allocation, naming the key (a dense Newton matrix of 2000 segments and 10**5 rows of 6012 states)."""
    sc = builtin.load("vhb_sine").replace(breakdown={"enabled": True}, analysis={
        "segments": 2000, "output_points": 100000, "t_end_s": 1e-3, "memory_limit_bytes": 1e8})
    with pytest.raises(SceneError) as err:
        Simulation(sc).run()
    assert err.value.key == "analysis.output_points" and "GiB" in str(err.value)
