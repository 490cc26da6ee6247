"""Property-based tests (issue 13): random valid transient scenes drawn across the documented ranges.

For every scene the run completes or raises a :class:`~dynsim.errors.DynsimError` (never another exception
type); when it runs, its outputs are finite, the energy ledger closes, the result does not depend on the
output grid, and the same scene twice gives identical results.

The generator lives here and covers every scene key: ``FUZZ`` maps each key of each section to a strategy
(or to a reason why a transient ignores it), and :func:`test_every_scene_key_is_fuzzed` fails when a section
gains a key that the generator does not draw, so that a new key is fuzzed from the day it lands.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from dynsim import materials
from dynsim.errors import DynsimError
from dynsim.kinematics import MODES, gent_lock_stretch
from dynsim.result import OUTPUTS
from dynsim.errors import SceneError
from dynsim.breakdown.spec import BreakdownSpec
from dynsim.scene import _READ_ONLY_WHEN as READ_ONLY_WHEN
from dynsim.scene import SECTIONS, Branch, Scene
from dynsim.simulation import Simulation

from test_stress import wall_clock_guard


def log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: float(10.0**x))


def maybe(strategy, none_weight: int = 1):
    return st.one_of(*([st.none()] * none_weight), strategy)


# A value drawn for a key, or a string saying why transients ignore it (the key keeps its default).
IGNORED = "ignored by a transient"
FUZZ: dict[str, dict] = {
    "device": {
        "mode": st.sampled_from(["equibiaxial", "pure_shear"]),
        "layers": st.integers(1, 20),
        "layer_thickness_m": log_uniform(10e-6, 2e-3),
        "length_m": log_uniform(2e-3, 0.05),
        "width_m": log_uniform(2e-3, 0.05),
    },
    "elastomer": {
        "preset": maybe(st.sampled_from(sorted(materials.ELASTOMERS)), 3),
        "shear_modulus_Pa": log_uniform(1e4, 1e6),
        "lock_Jm": st.one_of(st.just(math.inf), log_uniform(5.0, 200.0)),
        "relative_permittivity": st.floats(1.0, 10.0),
        "density_kg_per_m3": st.floats(500.0, 3000.0),
        "branches": st.lists(st.fixed_dictionaries({}), max_size=2),  # filled from FUZZ_BRANCH
    },
    "electrodes": {
        "preset": maybe(st.sampled_from(sorted(materials.ELECTRODES)), 3),
        "law": st.sampled_from(["constant", "percolation"]),
        "sheet_resistance_ohm_per_sq": st.one_of(st.just(0.0), log_uniform(1.0, 1e7)),
        "density_ratio": st.floats(1.3, 10.0),
        "exponent": st.floats(1.0, 3.0),
        "memory": st.booleans(),
        "thickness_m": st.one_of(st.just(0.0), log_uniform(1e-7, 1e-5)),
        "shear_modulus_Pa": st.one_of(st.just(0.0), log_uniform(1e5, 1e7)),
        "capacitance_factor": st.floats(0.3, 1.0),
    },
    "drive": {
        "waveform": st.sampled_from(["dc", "step", "ramp", "sine", "square", "pwl", "staircase", "function"]),
        "amplitude_V": st.floats(-1500.0, 1500.0),
        "bias_V": st.floats(-500.0, 500.0),
        "frequency_Hz": log_uniform(10.0, 1e4),
        "start_s": st.floats(0.0, 1e-3),
        "rise_s": log_uniform(1e-6, 1e-3),
        "duty": st.floats(0.1, 0.9),
        "times_s": st.just(None),  # pwl: drawn with voltages_V below
        "voltages_V": st.just(None),
        "step_V": st.floats(-300.0, 300.0),
        "step_duration_s": log_uniform(1e-4, 2e-3),
        "steps": st.integers(1, 5),
        "function": st.just("stress_cases:smooth_pulse_V"),
        "series_resistance_ohm": st.one_of(st.just(0.0), log_uniform(1.0, 1e6)),
        "current_limit_A": maybe(log_uniform(1e-5, 1e-1), 3),
    },
    "load": {
        "kind": st.sampled_from(["force", "force", "clamp", "prescribed"]),
        "dead_load_N": st.floats(0.0, 0.05),
        "true_stress_Pa": st.floats(0.0, 5e3),
        "prestretch": maybe(st.floats(1.0, 2.0), 2),
        "spring_N_per_m": st.one_of(st.just(0.0), log_uniform(1.0, 1e3)),
        "spring_rest_stretch": maybe(st.floats(1.0, 1.5), 3),
        "mass_kg": st.one_of(st.just(0.0), log_uniform(1e-6, 1e-3)),
        "stretch": st.floats(1.0, 1.8),
        "times_s": st.just(None),  # prescribed: drawn with stretches below
        "stretches": st.just(None),
    },
    "membrane": {
        "inertia": st.booleans(),
        "kappa": st.floats(3.0, 12.0),
        "damping_Pa_s": st.one_of(st.just(0.0), log_uniform(0.1, 100.0)),
    },
    "analysis": {
        "kind": st.just("transient"),
        "voltage_max_V": IGNORED, "points": IGNORED,
        "t_end_s": log_uniform(1e-4, 1e-2),
        "segments": st.integers(1, 16),
        "rtol": log_uniform(1e-7, 1e-4),
        "output_points": st.integers(2, 300),
        "electrode_model": st.sampled_from(["ladder", "lumped"]),
        "ledger": st.just(True),  # the ledger is what the properties check
        "linear_solver": st.sampled_from(["auto", "dense", "band"]),
        "max_order": st.integers(1, 5),
        "max_step_s": st.just(0.0),
        "output_grid": st.sampled_from(["steps", "uniform"]),
        "driver_model": "drive circuits: tests/test_averaged.py, tests/test_drive_circuits.py",
        "fidelity": st.just("scene"),  # tests/test_plan.py checks the plan's choices against full runs
        "fidelity_target": "the plan's warnings and choices: tests/test_plan.py",
        "memory_limit_bytes": IGNORED,  # the stress tests and test_solve check the refusal
        "atol_stretch": maybe(log_uniform(1e-9, 1e-5), 3),
        "atol_voltage_V": maybe(log_uniform(1e-6, 1e-2), 3),
        "atol_current_A": maybe(log_uniform(1e-12, 1e-6), 3),
        "f_start_Hz": IGNORED, "f_stop_Hz": IGNORED, "frequency_points": IGNORED,
        "large_signal_points": IGNORED, "transfer_functions": IGNORED, "exact_line": IGNORED,
        "periodic_tol": IGNORED, "max_periods": IGNORED, "samples_per_period": IGNORED,
        "harmonics": IGNORED, "pss_extrapolation": IGNORED,
    },
    "initial": {
        "kind": st.sampled_from(["rest", "rest", "biased_equilibrium", "state"]),
        "stretch": st.just(None),  # drawn consistently with the kind and the load below
        "stretch_rate_per_s": st.just(None),
        "voltage_V": st.just(None),
        "charge_C": st.just(None),
        "viscous_stretches": st.just(None),
    },
    "events": {
        "pull_in": st.sampled_from(["stop", "flag", "off"]),
        "gent_lock": st.sampled_from(["stop", "flag"]),
        "percolation_loss": st.sampled_from(["stop", "flag"]),
    },
    "outputs": {
        "quantities": st.lists(st.sampled_from(sorted(OUTPUTS)), max_size=4, unique=True),
        "plots": st.just(False),
    },
    # the Thevenin drive above is what these properties fuzz; drive circuits have their own tests
    # (tests/test_drive_circuits.py: closed forms, ledger across switching, 1000-cycle runs)
    "circuit": {"netlist": "drive circuits: tests/test_drive_circuits.py",
                "controllers": "drive circuits: tests/test_drive_circuits.py"},
    "driver": {"topology": "drive circuits: tests/test_drive_circuits.py",
               "parameters": "drive circuits: tests/test_drive_circuits.py"},
}
# soft breakdown has its own tests (tests/test_breakdown_dae.py, tests/test_breakdown_population.py)
FUZZ["breakdown"] = {f.name: "soft breakdown: tests/test_breakdown_dae.py" for f in dataclasses.fields(BreakdownSpec)}
FUZZ_BRANCH = {
    "shear_modulus_Pa": log_uniform(1e3, 1e5),
    "relaxation_time_s": log_uniform(1e-4, 10.0),
    "lock_Jm": st.one_of(st.just(math.inf), log_uniform(20.0, 200.0)),
}


def test_every_scene_key_is_fuzzed():
    """A new scene key must get a strategy (or a reason) here."""
    for name, cls in SECTIONS.items():
        keys = {f.name for f in dataclasses.fields(cls)}
        assert name in FUZZ, f"section [{name}] is not fuzzed"
        assert keys == set(FUZZ[name]), f"[{name}]: not fuzzed {keys - set(FUZZ[name])}, stale {set(FUZZ[name]) - keys}"
    assert {f.name for f in dataclasses.fields(Branch)} == set(FUZZ_BRANCH)


@st.composite
def transient_scenes(draw) -> dict:
    """Plain scene data: every fuzzed key drawn, then the few couplings that validity needs made consistent
    (a scene that is still invalid is rejected by the validator: that is part of the property)."""
    data: dict = {}
    for section, keys in FUZZ.items():
        values = {}
        for key, strategy in keys.items():
            if isinstance(strategy, str):
                continue
            v = draw(strategy)
            if v is not None:
                values[key] = v
        data[section] = values
    el, ed, dr, ld, an = data["elastomer"], data["electrodes"], data["drive"], data["load"], data["analysis"]
    el["branches"] = [{k: draw(s) for k, s in FUZZ_BRANCH.items()} for _ in el["branches"]]
    if ed.get("shear_modulus_Pa", 0.0) > 0.0 and ed.get("thickness_m", 0.0) == 0.0:
        ed["thickness_m"] = 1e-6
    t_end = an["t_end_s"]
    if dr["waveform"] == "pwl":
        n = draw(st.integers(2, 5))
        dr["times_s"] = sorted(draw(st.lists(st.floats(0.0, t_end), min_size=n, max_size=n, unique=True)))
        dr["voltages_V"] = draw(st.lists(st.floats(-1000.0, 1000.0), min_size=n, max_size=n))
    else:
        dr.pop("times_s", None), dr.pop("voltages_V", None)
    if ld["kind"] == "prescribed":
        n = draw(st.integers(2, 4))
        ld["times_s"] = sorted(draw(st.lists(st.floats(0.0, t_end), min_size=n, max_size=n, unique=True)))
        ld["stretches"] = draw(st.lists(st.floats(1.0, 1.5), min_size=n, max_size=n))
    else:
        ld.pop("times_s", None), ld.pop("stretches", None)
    if ld.get("prestretch") is not None:
        ld.pop("dead_load_N", None)
    if an["electrode_model"] == "lumped":
        an["segments"] = 1
    if ed.get("sheet_resistance_ohm_per_sq", 1.0) == 0.0:
        an["segments"] = 1
        if dr.get("series_resistance_ohm", 0.0) == 0.0:
            dr["series_resistance_ohm"] = 10.0
    ini = data["initial"]
    free = ld["kind"] == "force"
    if ini["kind"] == "biased_equilibrium":
        if draw(st.booleans()):
            ini["voltage_V"] = draw(st.floats(0.0, 600.0))
    elif ini["kind"] == "state":
        if free and (data["membrane"]["inertia"] or data["membrane"].get("damping_Pa_s", 0.0) > 0.0):
            ini["stretch"] = draw(st.floats(1.0, 1.3))
            if data["membrane"]["inertia"] and draw(st.booleans()):
                ini["stretch_rate_per_s"] = draw(st.floats(-10.0, 10.0))
        if draw(st.booleans()):
            ini["voltage_V"] = draw(st.floats(0.0, 500.0))
        elif draw(st.booleans()):
            ini["charge_C"] = draw(log_uniform(1e-12, 1e-8))
        if el["branches"] and draw(st.booleans()):
            ini["viscous_stretches"] = [draw(st.floats(1.0, 1.2)) for _ in el["branches"]]
    # keys the drawn selections do not read are contradictions (scene._READ_ONLY_WHEN): leave them out
    for target, selector, readers in READ_ONLY_WHEN:
        sel_section, sel_key = selector.split(".")
        if sel_section == "analysis" or data[sel_section].get(sel_key) in readers:
            continue
        section, _, key = target.partition(".")
        if key:
            data[section].pop(key, None)
        elif data[sel_section].get(sel_key) is not None:
            data[section] = {}
    # keep the film well inside its lock so that most draws run (the lock event is the stress suite's)
    mode = MODES[data["device"]["mode"]]
    lock = gent_lock_stretch(el.get("lock_Jm", math.inf), mode)
    for key in ("prestretch", "spring_rest_stretch", "stretch"):
        if ld.get(key) is not None and not ld[key] < 0.8 * lock:
            ld.pop(key)
    if ld.get("stretches"):
        ld["stretches"] = [min(s, 1.0 + 0.5 * (lock - 1.0)) for s in ld["stretches"]]
    return data


PROPERTY_SETTINGS = settings(max_examples=20, deadline=None, derandomize=True, database=None,
                             suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _run(scene: Scene, output_times=None):
    with wall_clock_guard(120.0):
        sim = Simulation(scene)
        r = sim.run(output_times=output_times)
        outs = {n: r[n] for n in ("stretch", "current_A", "charge_C", "terminal_voltage_V")}
        return r, outs, r.ledger()


@PROPERTY_SETTINGS
@given(transient_scenes())
def test_random_valid_scenes_run_or_raise_a_dynsim_error(data):
    try:
        scene = Scene.from_dict(data)
    except SceneError:
        assume(False)  # the generator drew an invalid combination; hypothesis fails the test if it mostly does
    try:
        r, outs, ledger = _run(scene)
    except DynsimError:
        return  # a clear, typed refusal or solver failure is an allowed outcome; anything else fails the test
    for n, v in outs.items():
        assert np.all(np.isfinite(v)), n
    assert np.all(np.isfinite(list(ledger.values())))
    rtol = scene.analysis.rtol

    # independent of the output grid: the same end state on a grid of different times (a run that an event
    # stopped stops there again: at a fold of the quasi-static film the state races, so a grid ending at the
    # first run's last time would compare states a rounding of the event time apart)
    other = np.linspace(0.0, scene.analysis.t_end_s, 7)
    r2, outs2, _ = _run(scene, output_times=other)
    assert r2.t[-1] == pytest.approx(r.t[-1], rel=10 * rtol)
    for n in outs:
        scale = max(float(np.ptp(outs[n])), float(np.max(np.abs(outs[n]))) * 1e-6, 1e-300)
        assert abs(outs2[n][-1] - outs[n][-1]) <= 1e-6 * scale + 10 * rtol * abs(outs[n][-1]), n

    # reproducible: the same scene twice, bit for bit
    r3, outs3, ledger3 = _run(scene)
    for n in outs:
        assert np.array_equal(outs[n], outs3[n]), n
    assert ledger3 == ledger


def _at_orders(orders) -> st.SearchStrategy:
    """The random scenes with ``analysis.max_order`` drawn from ``orders`` (the generator's other keys as drawn)."""
    return st.tuples(transient_scenes(), st.sampled_from(orders)).map(
        lambda x: {**x[0], "analysis": {**x[0]["analysis"], "max_order": x[1]}})


def _ledger_closes(data) -> None:
    try:
        scene = Scene.from_dict(data)
    except SceneError:
        assume(False)
    try:
        _, _, ledger = _run(scene)
    except DynsimError:
        return
    assert ledger["relative_residual"] < max(100.0 * scene.analysis.rtol, 1e-6), ledger


@settings(PROPERTY_SETTINGS, phases=[Phase.explicit, Phase.generate])
@given(_at_orders([2, 3, 4, 5]))
def test_random_valid_scenes_close_the_energy_ledger(data):
    """Within 100 x rtol at BDF orders 2-5 (docs/ledger.md; the plan's estimate of the source energy). Order 1
    is warned by the plan: backward Euler's states miss rtol too, and the ledger tracks them
    (test_ledger_accuracy.py::test_at_bdf_order_1_the_ledger_is_as_accurate_as_the_states)."""
    _ledger_closes(data)


_ORDER_1_SCENE = {  # drawn by tests/fuzz_report.py --seed 1: a current-limited dc charge on a spring-loaded film
    "device": {"mode": "equibiaxial", "layers": 9, "layer_thickness_m": 0.001, "length_m": 0.0035, "width_m": 0.028},
    "elastomer": {"shear_modulus_Pa": 977237.0, "relative_permittivity": 6.56, "density_kg_per_m3": 1311.0},
    "electrodes": {"sheet_resistance_ohm_per_sq": 1.0, "capacitance_factor": 0.3},
    "drive": {"waveform": "dc", "amplitude_V": 0.47, "series_resistance_ohm": 0.0, "current_limit_A": 1e-05},
    "load": {"kind": "force", "spring_rest_stretch": 1.2, "mass_kg": 1e-06},
    "membrane": {"inertia": False},
    "analysis": {"t_end_s": 1e-4, "segments": 1, "rtol": 1e-07, "output_points": 2}}


@pytest.mark.parametrize("order", [2, 3, 5])
def test_the_ledger_closes_at_every_bdf_order(order):
    """The same scene at BDF orders 2, 3 and 5: the ledger within 100 rtol (measured: 2e-6 rtol)."""
    data = {**_ORDER_1_SCENE, "analysis": {**_ORDER_1_SCENE["analysis"], "max_order": order}}
    scene = Scene.from_dict(data)
    _, _, ledger = _run(scene)
    assert ledger["relative_residual"] < 100.0 * scene.analysis.rtol, ledger


def test_at_bdf_order_1_the_ledger_residual_is_backward_eulers_numerical_dissipation():
    """At order 1 (warned by the plan) the same scene's ledger does not close at 100 rtol for every rtol (169
    rtol at 1e-7), although backward Euler follows this charge ramp exactly: what it shows is the method's own
    energy error. Backward Euler's dissipation integrates ``(v_s - v_n) i0`` as ``sum h_n P_n``, so the
    residual is ``sum v_n dQ_n - dE_electrostatic`` over the accepted steps (``sum dQ_n**2 / 2C``), the closed
    form checked here on a grid that keeps every step (measured: to 8e-6 at rtol 1e-6)."""
    import warnings

    from dynsim.fidelity import FidelityWarning

    data = {**_ORDER_1_SCENE, "analysis": {**_ORDER_1_SCENE["analysis"], "max_order": 1, "rtol": 1e-6,
                                           "output_points": 100_000}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(Scene.from_dict(data))
    assert any(isinstance(w.message, FidelityWarning) and "max_order = 1" in str(w.message) for w in caught)
    r = sim.run()
    assert len(r.t) == r.stats["steps"] + 1  # every accepted step is a row
    ledger = r.ledger()
    Q, v, E = r["charge_C"], r["terminal_voltage_V"], r["electrostatic_energy_J"]
    dissipation = float(np.sum(v[1:] * np.diff(Q)) - (E[-1] - E[0]) - ledger["electrode_dissipation_J"])
    assert dissipation > 0.0
    assert ledger["residual_J"] == pytest.approx(dissipation, rel=0.02), (ledger, dissipation)
