"""The compiled IDA path (dynsim.ida_direct, issue 12): the same IDA library driven with compiled callbacks must
give the trajectory of the scikit-sundae path to the bit, fail where it fails, and refuse what it cannot run.

Bitwise equality is the right demand: both paths hand IDA the same options in the same order and callbacks
with the same arithmetic, so IDA takes the same steps; any drift is a bug (a waveform twin off by one rounding,
a Jacobian entry written to the wrong band slot, a missed restart)."""

from __future__ import annotations

import gc
import glob
import os
from pathlib import Path

import numpy as np
import pytest

from dynsim import ida_direct as D
from dynsim import kernel
from dynsim.blocks.drive import Waveform
from dynsim.errors import SolverError
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.solve import integrate

SCENES = Path(__file__).parent.parent / "dynsim" / "scenes"
EVENTS_OFF = {"events": {"pull_in": "off", "gent_lock": "off", "percolation_loss": "off"}}

pytestmark = pytest.mark.skipif(not D.available(), reason=f"compiled IDA path unavailable: {D.available().reason}")


def run_both(scene: Scene, storage: str | None = None, output_points: int | None = None):
    """(scikit-sundae Solution, direct (t, Y, YP, stats), system) with the options Simulation.run uses.

    Without the ledger: on the dense path solve.integrate adds the ledger rows' Newton entries by finite
    differences (a Python step the compiled Jacobian does not take yet), so only ledger-free runs can be
    bitwise equal; the waveform rate twin is checked on its own below."""
    scene = scene.replace(analysis={"ledger": False})
    sim = Simulation(scene)
    s, p, a = sim.system, sim.plan, scene.analysis
    outs = np.linspace(0.0, a.t_end_s, output_points or a.output_points)
    kw = dict(storage=storage or p.storage, max_order=a.max_order, max_step=a.max_step_s, first_step=p.first_step,
              output_times=outs, event_policy=p.events, pull_in_stretch=p.pull_in_stretch)
    assert D.available_for(s, p.events, p.pull_in_stretch), D.available_for(s, p.events, p.pull_in_stretch).reason
    ref = integrate(s, a.t_end_s, sim.tolerances, **kw)
    return ref, D.integrate_direct(s, a.t_end_s, sim.tolerances, **kw), s


ROWS_DIFFER = pytest.mark.xfail(strict=True, reason=(
    "solve.integrate now also writes a row at every interval edge and event (issue 9 item 9); the compiled path "
    "writes only the output times: the trajectories agree, the row sets differ until the compiled path is wired "
    "into solve.integrate (issue 12)"))


def assert_identical(ref, direct):
    t, Y, YP, st = direct
    assert Y.shape == ref.y.shape
    np.testing.assert_array_equal(t, ref.t)
    np.testing.assert_array_equal(Y, ref.y)
    np.testing.assert_array_equal(YP, ref.yp)
    assert st["residual_evaluations"] == ref.stats["residual_evaluations"]
    assert st["jacobian_evaluations"] == ref.stats["jacobian_evaluations"]
    assert st["step_attempts"] == ref.stats["step_attempts"]
    assert st["integration_intervals"] == ref.stats["integration_intervals"] and st["restarts"] == ref.stats["restarts"]
    assert st["stopped"] == ref.stopped_early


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


def test_unsupported_systems_are_refused_with_a_reason():
    base = Scene.from_toml(SCENES / "vhb_sine.toml")
    for change, words in [({"drive": {"waveform": "function", "function": "math:sin"}}, "function"),
                          ({"load": {"kind": "prescribed", "times_s": [0.0, 0.1], "stretches": [3.0, 3.1]}},
                           "prescribed stretch history")]:
        s = Simulation(base.replace(**change)).system
        verdict = D.available_for(s)
        assert not verdict and words in verdict.reason
        with pytest.raises(ValueError, match="cannot run"):
            D.integrate_direct(s, 0.01, Simulation(base).tolerances)
    cnt = Simulation(Scene.from_toml(SCENES / "cnt_multilayer.toml"))
    assert "remembered maximum stretch" in D.available_for(cnt.system).reason
    pull = Simulation(Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(electrodes={"memory": False}))
    verdict = D.available_for(pull.system, pull.plan.events, pull.plan.pull_in_stretch)
    assert not verdict and "pull_in" in verdict.reason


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


# -- identical trajectories -------------------------------------------------------------------------------
def example_transients() -> list[str]:
    return sorted(p.stem for p in SCENES.glob("*.toml") if Scene.from_toml(p).analysis.kind == "transient")


@pytest.mark.parametrize("events_off", [False, True])
@pytest.mark.parametrize("name", [pytest.param(n, marks=ROWS_DIFFER) if n == "vhb_step" else n
                                  for n in example_transients()])
def test_every_supported_example_scene_is_bitwise_the_scikit_sundae_run(name, events_off):
    scene = Scene.from_toml(SCENES / f"{name}.toml")
    if events_off:
        scene = scene.replace(**EVENTS_OFF)
    sim = Simulation(scene)
    if not D.available_for(sim.system, sim.plan.events, sim.plan.pull_in_stretch):
        pytest.skip(D.available_for(sim.system, sim.plan.events, sim.plan.pull_in_stretch).reason)
    for storage in ("dense", "band"):
        ref, direct, _ = run_both(scene, storage)
        assert_identical(ref, direct)


@pytest.mark.parametrize("change", [
    # an ideal source with the ledger: the residual reads dv_s/dt (the rate twin) on a staircase
    {"electrodes": {"sheet_resistance_ohm_per_sq": 0.0}, "drive": {"waveform": "staircase", "step_V": 900.0,
     "step_duration_s": 0.01, "steps": 3, "rise_s": 1e-3, "series_resistance_ohm": 0.0},
     "analysis": {"segments": 1, "t_end_s": 0.04}},
    # a clamped film (prescribed constant stretch) under a square wave: many restarts
    {"load": {"kind": "clamp", "stretch": 3.0}, "drive": {"waveform": "square", "frequency_Hz": 200.0,
     "rise_s": 2e-4}, "analysis": {"t_end_s": 0.012}},
    # a pwl drive
    {"drive": {"waveform": "pwl", "times_s": [0.0, 5e-3, 0.02], "voltages_V": [0.0, 3000.0, 1000.0]},
     "analysis": {"t_end_s": 0.03}},
])
def test_drives_loads_and_sources_beyond_the_examples_are_bitwise(change):
    scene = Scene.from_toml(SCENES / "vhb_sine.toml").replace(**change)
    ref, direct, _ = run_both(scene, output_points=257)  # no output within rounding of a corner (STACK-NOTES 13)
    assert_identical(ref, direct)


def test_a_stop_event_ends_both_runs_at_the_same_root():
    # the pull-in scene without electrode memory: the film runs into the percolation limit, which stops it
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(electrodes={"memory": False},
                                                                 events={"pull_in": "off"})
    ref, direct, s = run_both(scene)
    assert_identical(ref, direct)
    t, Y, _, st = direct
    assert st["stopped"] and len(ref.events) == len(st["events"]) == 1
    (name, t_ev, y_ev), ev = st["events"][0], ref.events[0]
    assert name == ev.name == "percolation_loss" and t_ev == ev.time_s == t[-1] < scene.analysis.t_end_s
    assert y_ev[s.iL] + s.lam0 == ev.stretch
    # at the root the electrode has lost percolation: R_sq is 1e4 times its rest value
    lam = y_ev[s.iL] + s.lam0
    assert s.sheet(lam, lam)[0] / s.sheet.R_sq0 == pytest.approx(1e4, rel=1e-6)


@ROWS_DIFFER
def test_a_flagged_event_is_recorded_and_the_run_goes_on():
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(
        electrodes={"memory": False}, events={"pull_in": "off", "percolation_loss": "flag", "gent_lock": "off"},
        analysis={"t_end_s": 2e-3})
    ref, direct, _ = run_both(scene)
    assert_identical(ref, direct)
    t, _, _, st = direct
    assert not st["stopped"] and t[-1] == scene.analysis.t_end_s
    # each downward crossing of the limit (the film rings through it) is met, at the same roots
    assert len(st["events"]) >= 1 and {e[0] for e in st["events"]} == {"percolation_loss"}
    assert [e[1] for e in st["events"]] == [e.time_s for e in ref.events]
    assert all(0.0 < e[1] < t[-1] for e in st["events"])


# -- failures ---------------------------------------------------------------------------------------------
def test_too_much_work_raises_solver_error_with_time_and_stretch():
    sim = Simulation(Scene.from_toml(SCENES / "vhb_sine.toml"))
    with pytest.raises(SolverError, match="IDA_TOO_MUCH_WORK") as info:
        D.integrate_direct(sim.system, 0.2, sim.tolerances, max_num_steps=20, first_step=sim.plan.first_step,
                           event_policy=sim.plan.events)
    err = info.value
    assert 0.0 < err.time_s < 0.2 and "stretch" in err.state and "max_num_steps" in err.hint


@pytest.mark.parametrize("index, value, flag", [(kernel.C0_SEG, 0.0, "IDA_RES_FAIL|IDA_FIRST_RES_FAIL"),
                                                (kernel.R_S, np.nan, "IDA_REP_RES_ERR|IDA_FIRST_RES_FAIL")])
def test_a_raising_or_non_finite_residual_is_a_failure_never_a_success(index, value, flag):
    """An exception inside the compiled residual (a division by zero under numba's Python error model)
    must reach IDA as -1 and a NaN residual as 1, both ending in SolverError: numba alone would print the
    exception and return 0, which IDA takes as success."""
    sim = Simulation(Scene.from_toml(SCENES / "vhb_sine.toml"))
    s = sim.system
    y0, yp0 = s.initial_state()
    s._P = s._P.copy()
    s._P[index] = value
    with pytest.raises(SolverError, match=flag) as info:
        D.integrate_direct(s, 0.01, sim.tolerances, y0=y0, yp0=yp0, event_policy=sim.plan.events)
    assert info.value.time_s is not None and info.value.hint


def test_memory_is_flat_over_repeated_solves():
    # 259 states, band: IDA's memory alone (about 25 vectors of 259 doubles) is about 50 kB per leaked solver
    sim = Simulation(Scene.from_toml(SCENES / "vhb_step.toml").replace(analysis={"t_end_s": 0.002,
                                                                                  "segments": 256}))
    args = (sim.system, 0.002, sim.tolerances)
    kw = dict(storage="band", first_step=sim.plan.first_step, event_policy=sim.plan.events,
              output_times=np.linspace(0, 0.002, 11))

    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    for _ in range(20):
        D.integrate_direct(*args, **kw)
    gc.collect()
    before = rss_mb()
    for _ in range(200):
        D.integrate_direct(*args, **kw)
    gc.collect()
    assert rss_mb() - before < 3.0  # a leaked IDA memory per solve is about 10 MB here


@ROWS_DIFFER
def test_a_flagged_event_is_reported_once_across_later_restarts():
    """scikit-sundae keeps every root of a solver's life, so solve.integrate reports a flagged event again in
    each later segment; the compiled path reports each crossing once (the trajectories are the same)."""
    scene = Scene.from_toml(SCENES / "vhb_pull_in.toml").replace(
        electrodes={"memory": False}, events={"pull_in": "off", "percolation_loss": "flag", "gent_lock": "off"},
        drive={"waveform": "pwl", "times_s": [0.0, 1e-4, 1.5e-3, 1.8e-3], "voltages_V": [0.0, 2500.0, 2500.0, 2500.0]},
        analysis={"t_end_s": 2e-3})
    ref, (t, Y, _, st), _ = run_both(scene)
    np.testing.assert_array_equal(Y, ref.y)
    times = [e[1] for e in st["events"]]
    assert times == sorted(set(times)) == sorted({e.time_s for e in ref.events}) and len(times) >= 1
