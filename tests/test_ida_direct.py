"""The compiled IDA path (dynsim.ida_direct, issue 12): the same IDA library driven with compiled callbacks must
give the result of the scikit-sundae path (dynsim.solve.integrate) to the bit, the same rows, events and
failures, and refuse what it cannot run.

Bitwise equality is the right demand: both paths hand IDA the same options in the same order, make the same
calls (IDA_ONE_STEP on the step grid, IDA_NORMAL to output times) and use callbacks with the same arithmetic,
so IDA takes the same steps; any drift is a bug (a waveform or event twin off by one rounding, a Jacobian
entry written to the wrong band slot or left out, a missed restart, a row thinned differently)."""

from __future__ import annotations

import gc
import glob
import os
from pathlib import Path

import numpy as np
import pytest

from dynsim import ida_direct as D
from dynsim import kernel
from dynsim import solve
from dynsim.blocks.drive import Waveform
from dynsim.errors import SolverError
from dynsim.scene import Scene
from dynsim.simulation import Simulation

SCENES = Path(__file__).parent.parent / "dynsim" / "scenes"
EVENTS_OFF = {"events": {"pull_in": "off", "gent_lock": "off", "percolation_loss": "off"}}

pytestmark = pytest.mark.skipif(not D.available(), reason=f"compiled IDA path unavailable: {D.available().reason}")


def run_both(scene: Scene, storage: str | None = None, output_points: int | None = None, uniform: bool = False):
    """(scikit-sundae Solution, compiled Solution, system) with the arguments Simulation.run passes; the
    electrode's remembered maximum stretch (which a run updates) is reset between the two."""
    sim = Simulation(scene)
    s, p, a = sim.system, sim.plan, scene.analysis
    points = output_points or a.output_points
    kw = dict(storage=storage or p.storage, max_order=a.max_order, max_step=a.max_step_s, first_step=p.first_step,
              event_policy=p.events, pull_in_stretch=p.pull_in_stretch, voltage_of=sim._terminal_voltage,
              output_times=np.linspace(0.0, a.t_end_s, points) if uniform else None, max_outputs=points,
              memory_limit_bytes=a.memory_limit_bytes)
    verdict = D.available_for(s, p.events, p.pull_in_stretch)
    assert verdict, verdict.reason
    lam_max = s.lam_max
    ref = solve.integrate(s, a.t_end_s, sim.tolerances, **kw)
    lam_max_after, s.lam_max = s.lam_max, lam_max
    direct = D.integrate(s, a.t_end_s, sim.tolerances, **kw)
    assert s.lam_max == lam_max_after  # the memory the run leaves is the same
    return ref, direct, s


def assert_identical(ref: solve.Solution, direct: solve.Solution):
    assert direct.y.shape == ref.y.shape
    np.testing.assert_array_equal(direct.t, ref.t)
    np.testing.assert_array_equal(direct.y, ref.y)
    np.testing.assert_array_equal(direct.rates, ref.rates)  # the rows keep these of y' (solve.row_rates)
    np.testing.assert_array_equal(direct.lam_max, ref.lam_max)
    assert [e.to_dict() for e in direct.events] == [e.to_dict() for e in ref.events]
    assert direct.stopped_early == ref.stopped_early
    for key in ("residual_evaluations", "jacobian_evaluations", "step_attempts", "integration_intervals",
                "restarts", "output_rows"):
        assert direct.stats[key] == ref.stats[key], key
    if ref.stats["steps"] is not None:  # the step grid counts its steps; IDA's own count otherwise
        assert direct.stats["steps"] == ref.stats["steps"]
    assert direct.stats["solver"] == "compiled"


# -- the libraries ----------------------------------------------------------------------------------------
def test_bundled_library_found_checked_and_refused_on_mismatch(monkeypatch, tmp_path):
    lib = D.load()
    assert lib.version.startswith("7.")
    for path in lib.paths:  # the hashed names of scikit-sundae's wheel, one of each
        assert os.path.isfile(path) and "-" in os.path.basename(path)
    assert lib.data_slot in (1, 2) and lib.band_slot == 3 * lib.data_slot
    # a second copy of a library beside the first makes the search ambiguous: refused, naming both
    for f in glob.glob(os.path.join(os.path.dirname(lib.paths[1]), "libsundials_ida-*")):
        (tmp_path / os.path.basename(f)).touch()
        (tmp_path / os.path.basename(f).replace("-", "-0000", 1)).touch()
    with pytest.raises(D.DirectUnavailable, match="exactly one libsundials_ida"):
        D._one(str(tmp_path), "sundials_ida")
    monkeypatch.setattr(D._Lib, "_version", lambda self: "6.7.0")
    monkeypatch.setattr(D, "_LIB", None)
    monkeypatch.setattr(D, "_LIB_ERROR", None)
    verdict = D.available()
    assert not verdict and "6.7.0" in verdict.reason and "7.x" in verdict.reason


def test_unsupported_systems_are_refused_with_a_reason_and_run_on_scikit_sundae():
    base = Scene.from_toml(SCENES / "vhb_sine.toml").replace(analysis={"t_end_s": 0.01})
    for change, words in [({"drive": {"waveform": "function", "function": "math:sin"}}, "function"),
                          ({"load": {"kind": "prescribed", "times_s": [0.0, 0.1], "stretches": [3.0, 3.1]}},
                           "prescribed stretch history")]:
        sim = Simulation(base.replace(**change))
        verdict = D.available_for(sim.system)
        assert not verdict and words in verdict.reason
        with pytest.raises(ValueError, match="cannot run"):
            D.integrate(sim.system, 0.01, sim.tolerances)
        with pytest.raises(ValueError, match="cannot run"):
            sim.run(solver="compiled")
        assert "solver" not in sim.run().stats  # auto: the scikit-sundae path


# -- the compiled twins --------------------------------------------------------------------------------------
@pytest.mark.parametrize("drive", [
    dict(waveform="dc", amplitude_V=1234.5, bias_V=10.0),
    dict(waveform="step", amplitude_V=1000.0, bias_V=100.0, start_s=1e-3, rise_s=1e-4),
    dict(waveform="ramp", amplitude_V=-700.0, start_s=2e-3, rise_s=3e-3),
    dict(waveform="sine", amplitude_V=500.0, bias_V=1500.0, frequency_Hz=213.0),
    dict(waveform="square", amplitude_V=800.0, bias_V=900.0, frequency_Hz=130.0, duty=0.3, rise_s=1e-4,
         start_s=1.3e-3),
    dict(waveform="staircase", step_V=100.0, step_duration_s=3e-3, steps=4, rise_s=1e-4, start_s=1e-3),
    dict(waveform="pwl", times_s=[0.0, 2e-3, 5e-3, 7e-3], voltages_V=[0.0, 1000.0, 400.0, 400.0]),
])
def test_waveform_twin_is_bitwise_the_python_waveform(drive):
    w = Waveform(Scene.from_dict({"drive": drive}).drive)
    s = Simulation(Scene.from_dict({"drive": drive, "analysis": {"t_end_s": 0.02}})).system
    ud = D._UserData(s, D.load(), None, [])
    code, steps = ud.dims[kernel.D_WAVE], ud.dims[kernel.D_STEPS]
    ts = np.concatenate([np.linspace(0.0, 0.02, 4001), np.array(w.breakpoints(0.02)),
                         np.nextafter(np.array(w.breakpoints(0.02)), 1.0)])
    for t in ts:
        t = float(t)
        assert kernel.waveform_value(code, ud.scal, ud.pwl_t, ud.pwl_v, steps, t) == w(t), t
        assert kernel.waveform_rate(code, ud.scal, ud.pwl_t, ud.pwl_v, steps, t) == w.rate(t), t


@pytest.mark.parametrize("name, change", [
    ("vhb_pull_in", {}),
    ("cnt_multilayer", {}),
    # springs, a dead load, electrode stiffness, pure shear: every term of the relaxed equilibrium voltage
    ("vhb_pull_in", {"load": {"spring_N_per_m": 40.0, "spring_rest_stretch": 1.0}}),
    ("pure_shear_silicone", {}),
])
def test_event_twins_are_bitwise_the_blocks_event_functions(name, change):
    """The compiled gent_lock, percolation_loss and pull_in functions against the blocks' closures over a
    range of states (the same value to the bit, else IDA places a root elsewhere)."""
    scene = Scene.from_toml(SCENES / f"{name}.toml")
    scene = scene.replace(analysis={"kind": "transient"}, **change) if change or scene.analysis.kind != "transient" \
        else scene
    sim = Simulation(scene)
    s, p = sim.system, sim.plan
    pull_in = p.pull_in_stretch if p.pull_in_stretch is not None else s.lam0 * 1.3
    names, g, _ = s.event_functions(pull_in)
    assert "pull_in" in names
    ud = D._UserData(s, D.load(), None, names, pull_in)
    rng = np.random.default_rng(7)
    y0, _ = s.initial_state()
    for _ in range(300):
        y = y0.copy()
        lam = s.lam0 * rng.uniform(0.6, 2.0)
        y[s.iL] = lam - s.lam0
        y[s.sU] = rng.uniform(0.0, 2.0, s.N) * rng.choice([1e-9, 1e-6, 1e-3])
        ud.scal[kernel.S_LAM_MAX] = s.lam_max = max(s.lam0, lam * rng.uniform(0.8, 1.2))
        ref = g(0.0, y)
        for r, nm in enumerate(names):
            code = kernel.ROOT_CODES[nm]
            got = (kernel.pull_in_value(ud.scal, y[:s.N], y[s.iL] + s.lam0) if code == 2
                   else kernel.event_value(code, ud.scal, y[s.iL] + s.lam0))
            assert got == ref[r] or (np.isnan(got) and np.isnan(ref[r])), (nm, lam)


# -- identical results ------------------------------------------------------------------------------------
def example_transients() -> list[str]:
    return sorted(p.stem for p in SCENES.glob("*.toml") if Scene.from_toml(p).analysis.kind == "transient")


@pytest.mark.parametrize("events_off", [False, True])
@pytest.mark.parametrize("name", example_transients())
def test_every_example_scene_is_bitwise_the_scikit_sundae_run(name, events_off):
    """Every example transient, with its ledger, on both storages and both row grids (IDA's thinned steps;
    uniform output times interpolated by IDA), with its events and without: the same Solution."""
    scene = Scene.from_toml(SCENES / f"{name}.toml")
    if events_off:
        scene = scene.replace(**EVENTS_OFF)
    for storage in ("dense", "band"):
        for uniform in (False, True):
            ref, direct, _ = run_both(scene, storage, uniform=uniform)
            assert_identical(ref, direct)


@pytest.mark.parametrize("change", [
    # an ideal source with the ledger: the residual reads dv_s/dt (the rate twin) on a staircase
    {"electrodes": {"sheet_resistance_ohm_per_sq": 0.0}, "drive": {"waveform": "staircase", "step_V": 900.0,
     "step_duration_s": 0.01, "steps": 3, "rise_s": 1e-3, "series_resistance_ohm": 0.0},
     "analysis": {"segments": 1, "t_end_s": 0.04}},
    # a clamped film (prescribed constant stretch) under a square wave: many restarts
    {"load": {"kind": "clamp", "stretch": 3.0}, "drive": {"waveform": "square", "frequency_Hz": 200.0,
     "rise_s": 2e-4}, "analysis": {"t_end_s": 0.012}},
    # a pwl drive through a low feed resistance: the ledger's Newton entries matter most
    {"drive": {"waveform": "pwl", "times_s": [0.0, 5e-3, 0.02], "voltages_V": [0.0, 3000.0, 1000.0],
               "series_resistance_ohm": 10.0}, "analysis": {"t_end_s": 0.03}},
])
@pytest.mark.parametrize("uniform", [False, True])
def test_drives_loads_and_sources_beyond_the_examples_are_bitwise(change, uniform):
    scene = Scene.from_toml(SCENES / "vhb_sine.toml").replace(**change)
    # 257 rows: no output time within rounding of a corner (STACK-NOTES 13)
    for storage in ("dense", "band"):
        ref, direct, _ = run_both(scene, storage, output_points=257, uniform=uniform)
        assert_identical(ref, direct)


def test_a_few_kept_rows_thin_a_long_step_grid_as_the_reference_does():
    """More steps than 2 x analysis.output_points: the stride doubles several times (solve._Rows)."""
    scene = Scene.from_toml(SCENES / "vhb_sine.toml").replace(analysis={"output_points": 40})
    ref, direct, _ = run_both(scene)
    assert ref.stats["steps"] > 16 * 40 and len(ref.t) < 40 + 3 * 25
    assert_identical(ref, direct)


@pytest.mark.parametrize("uniform", [False, True])
def test_a_stop_event_ends_both_runs_at_the_same_root(uniform):
    # the pull-in scene without electrode memory: the film runs into the percolation limit, which stops it
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(electrodes={"memory": False},
                                                                 events={"pull_in": "off"})
    ref, direct, s = run_both(scene, uniform=uniform)
    assert_identical(ref, direct)
    assert direct.stopped_early and len(direct.events) == 1
    ev = direct.events[0]
    assert ev.name == "percolation_loss" and ev.time_s == direct.t[-1] < scene.analysis.t_end_s
    # at the root the electrode has lost percolation: R_sq is 1e4 times its rest value
    assert s.sheet(ev.stretch, ev.stretch)[0] / s.sheet.R_sq0 == pytest.approx(1e4, rel=1e-6)


@pytest.mark.parametrize("uniform", [False, True])
def test_a_flagged_event_is_recorded_and_the_run_goes_on(uniform):
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(
        electrodes={"memory": False}, events={"pull_in": "off", "percolation_loss": "flag", "gent_lock": "off"},
        analysis={"t_end_s": 2e-3})
    ref, direct, _ = run_both(scene, uniform=uniform)
    assert_identical(ref, direct)
    assert not direct.stopped_early and direct.t[-1] == scene.analysis.t_end_s
    # each downward crossing of the limit (the film rings through it) is met, and is a row
    assert len(direct.events) >= 1 and {e.name for e in direct.events} == {"percolation_loss"}
    assert all(0.0 < e.time_s < direct.t[-1] and e.time_s in direct.t for e in direct.events)


def test_a_flagged_event_is_reported_once_across_later_restarts():
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(
        electrodes={"memory": False}, events={"pull_in": "off", "percolation_loss": "flag", "gent_lock": "off"},
        drive={"waveform": "pwl", "times_s": [0.0, 1e-4, 1.5e-3, 1.8e-3], "voltages_V": [0.0, 2500.0, 2500.0, 2500.0]},
        analysis={"t_end_s": 2e-3})
    ref, direct, _ = run_both(scene)
    assert_identical(ref, direct)
    times = [e.time_s for e in direct.events]
    assert len(times) >= 1 and times == sorted(set(times))


# -- the choice of path -----------------------------------------------------------------------------------
def test_simulation_runs_the_compiled_path_by_default_and_scikit_sundae_on_request(monkeypatch):
    sim = Simulation(Scene.from_toml(SCENES / "vhb_step.toml"))
    monkeypatch.delenv(D.SOLVER_ENV, raising=False)
    compiled = sim.run()
    assert compiled.stats["solver"] == "compiled"
    reference = sim.run(solver="scikit")
    assert "solver" not in reference.stats
    monkeypatch.setenv(D.SOLVER_ENV, "scikit")
    assert "solver" not in sim.run().stats
    assert sim.run(solver="compiled").stats["solver"] == "compiled"  # the keyword wins over the environment
    np.testing.assert_array_equal(compiled["stretch"], reference["stretch"])
    np.testing.assert_array_equal(compiled["current_A"], reference["current_A"])
    assert compiled.ledger() == reference.ledger()
    monkeypatch.setenv(D.SOLVER_ENV, "fast")
    with pytest.raises(ValueError, match="DYNSIM_SOLVER = 'fast'.*auto, compiled, scikit"):
        sim.run()


# -- failures ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("uniform", [False, True])
def test_too_much_work_is_the_same_solver_error_on_both_paths(uniform):
    sim = Simulation(Scene.from_toml(SCENES / "vhb_sine.toml"))
    errors = []
    for run in (solve.integrate, D.integrate):
        with pytest.raises(SolverError, match="IDA_TOO_MUCH_WORK") as info:
            run(sim.system, 0.2, sim.tolerances, max_num_steps=20, first_step=sim.plan.first_step,
                event_policy=sim.plan.events, voltage_of=sim._terminal_voltage,
                output_times=np.linspace(0.0, 0.2, 101) if uniform else None)
        errors.append(info.value)
    ref, direct = errors
    assert 0.0 < direct.time_s < 0.2 and "stretch" in direct.state and direct.hint
    assert (str(direct), direct.time_s, direct.state, direct.hint) == (str(ref), ref.time_s, ref.state, ref.hint)


@pytest.mark.parametrize("index, value, flag", [(kernel.C0_SEG, 0.0, "IDA_RES_FAIL|IDA_FIRST_RES_FAIL"),
                                                (kernel.R_S, np.nan, "IDA_REP_RES_ERR|IDA_FIRST_RES_FAIL")])
def test_a_raising_or_non_finite_residual_is_a_failure_never_a_success(index, value, flag, monkeypatch):
    """An exception inside the compiled residual (a division by zero under numba's Python error model)
    must reach IDA as -1 and a NaN residual as 1, both ending in SolverError: numba alone would print the
    exception and return 0, which IDA takes as success. The bad value is planted in the callbacks' copy of
    the parameters only (the start is computed on the good one)."""
    sim = Simulation(Scene.from_toml(SCENES / "vhb_sine.toml"))
    plain = D._UserData.__init__

    def planted(self, *args, **kwargs):
        plain(self, *args, **kwargs)
        self.P[index] = value

    monkeypatch.setattr(D._UserData, "__init__", planted)
    with pytest.raises(SolverError, match=flag) as info:
        D.integrate(sim.system, 0.01, sim.tolerances, event_policy=sim.plan.events)
    assert info.value.time_s is not None and info.value.hint


def test_memory_is_flat_over_repeated_solves():
    # 259 states, band: IDA's memory alone (about 25 vectors of 259 doubles) is about 50 kB per leaked solver
    sim = Simulation(Scene.from_toml(SCENES / "vhb_step.toml").replace(analysis={"t_end_s": 0.002,
                                                                                  "segments": 256}))
    args = (sim.system, 0.002, sim.tolerances)
    kw = dict(storage="band", first_step=sim.plan.first_step, event_policy=sim.plan.events)

    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    for uniform in (False, True):
        kw["output_times"] = np.linspace(0, 0.002, 11) if uniform else None
        for _ in range(20):
            D.integrate(*args, **kw)
        gc.collect()
        before = rss_mb()
        for _ in range(200):
            D.integrate(*args, **kw)
        gc.collect()
        assert rss_mb() - before < 3.0  # a leaked IDA memory per solve is about 10 MB here


def test_the_step_grid_holds_its_rows_once_while_it_runs():
    """Issue 12's memory target: a run on the step grid with many more IDA steps than rows (vhb_sine, N = 1000:
    ~4300 steps for 400 rows) allocates the rows once, y and the rates a row keeps of y' (solve.row_rates), not
    y' of every state nor a second buffer of steps to pick from at the end. The old buffer (every step on the
    stride until twice the rows were held) allocated 2.3x the rows' bytes here; the buffer of output_points
    slots measures 1.34x (the rest: the run's other arrays)."""
    import tracemalloc

    sc = Scene.from_toml(SCENES / "vhb_sine.toml").replace(analysis={"segments": 1000, "output_points": 400})
    sim = Simulation(sc)
    sim.run()  # compiled once
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        r = sim.run()
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert r.stats["solver"] == "compiled" and r.stats["steps"] > 5 * len(r.t) and len(r.t) == 400
    assert r.solution.rates.shape == (400, solve.N_RATES)
    row_bytes = len(r.t) * sim.system.n * 8
    assert peak < 1.6 * row_bytes, peak / row_bytes
