"""The plan's fidelity decisions (issue 12 item 2): each estimated error against a full-fidelity run.

Every estimate must bound the error measured between the cheaper model and the full one within a stated
factor (``BOUND``) and must not be vacuous (at most ``PESSIMISM`` times the measured error)."""

import cmath
import math
import warnings

import numpy as np
import pytest

from dynsim import fidelity as fid
from dynsim.plan import make_plan, with_fidelity
from dynsim.scene import Scene
from dynsim.simulation import Simulation

BOUND = 1.5  # measured error <= BOUND x estimate
PESSIMISM = 30.0  # estimate <= PESSIMISM x measured error


def _run(scene, times, **replace):
    sc = scene.replace(**replace) if replace else scene
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fid.FidelityWarning)
        return Simulation(sc).run(output_times=times)


def test_ladder_matches_the_issue_phase_and_converges_second_order():
    """2 MOhm / 2 nF at 5 kHz: 16 segments are 3.5 degrees off the exact line's phase (issue 12); the error
    falls as 1/N^2; at low frequency the ladder and the lumped line tend to R/3 + 1/(j w C)."""
    R, C, w = 2e6, 2e-9, 2 * math.pi * 5e3
    phase = math.degrees(cmath.phase(fid.ladder_impedance(w, R, C, 16)) - cmath.phase(fid.line_impedance(w, R, C)))
    assert phase == pytest.approx(3.5, abs=0.05)
    e = [fid.line_current_error(w, R, C, 0.0, N) for N in (64, 128, 256)]
    assert e[0] / e[1] == pytest.approx(4.0, rel=0.02) and e[1] / e[2] == pytest.approx(4.0, rel=0.01)
    w_low = 1e-3 / (R * C)
    for Z in (fid.ladder_impedance(w_low, R, C, 1, True), fid.line_impedance(w_low, R, C)):
        assert (Z - 1 / (1j * w_low * C)).real == pytest.approx(R / 3, rel=1e-5)
    N, lumped, err = fid.choose_line(w, R, C, 0.0, 1e-3)
    assert not lumped and err <= 1e-3 < fid.line_current_error(w, R, C, 0.0, N - 1)


def _clamped_line(N, f=2000.0):
    """A clamped film (no mechanics) on resistive electrodes, driven by a biased sine from its equilibrium:
    the current is the line's alone."""
    return Scene.from_dict({
        "device": {"layer_thickness_m": 50e-6, "length_m": 0.02, "width_m": 0.02},
        "electrodes": {"sheet_resistance_ohm_per_sq": 2e5},
        "drive": {"waveform": "sine", "bias_V": 500.0, "amplitude_V": 200.0, "frequency_Hz": f,
                  "series_resistance_ohm": 1e4},
        "load": {"kind": "clamp", "stretch": 1.0},
        "initial": {"kind": "biased_equilibrium"},
        "analysis": {"kind": "transient", "t_end_s": 4.0 / f, "segments": N, "ledger": False, "rtol": 1e-8},
    })


def test_segment_estimate_bounds_the_ladder_error_of_a_run():
    """The N-segment run's current against a 256-segment run, over the last period: the estimate (the
    ladder against the exact line at the drive frequency) bounds it, and a given N that misses the target
    warns with the N that meets it."""
    f = 2000.0
    t = np.linspace(0.0, 4.0 / f, 4001)
    late = t >= 3.0 / f
    ref = _run(_clamped_line(256, f), t)["current_A"]
    amp = 0.5 * np.ptp(ref[late])
    for N in (2, 4, 8):
        sc = _clamped_line(N, f)
        with pytest.warns(fid.FidelityWarning, match=r"segments = %d: .* segments meet it" % N):
            plan = make_plan(sc)
        est = next(d for d in plan.decisions if d.what == "electrode line").error
        est_ref = next(d for d in make_plan(_clamped_line(256, f)).decisions if d.what == "electrode line").error
        measured = np.max(np.abs(_run(sc, t)["current_A"] - ref)[late]) / amp
        assert measured <= BOUND * (est + est_ref)
        assert est <= PESSIMISM * measured


def _film(damping=0.0, initial="rest", f=1.0, branches=()):
    """An elastic film on ideal-ish electrodes, a biased sine: the mechanics alone decides."""
    return Scene.from_dict({
        "device": {"layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"shear_modulus_Pa": 50e3, "relative_permittivity": 4.8, "branches": list(branches)},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e3},
        "drive": {"waveform": "sine", "bias_V": 6000.0, "amplitude_V": 3000.0, "frequency_Hz": f,
                  "series_resistance_ohm": 1e4},
        "membrane": {"damping_Pa_s": damping},
        "initial": {"kind": initial},
        "analysis": {"kind": "transient", "t_end_s": 0.5 / f, "segments": 1, "electrode_model": "lumped",
                     "ledger": False},
    })


@pytest.mark.parametrize("damping, initial", [(0.0, "rest"), (0.0, "biased_equilibrium"),
                                              (30.0, "biased_equilibrium")])
def test_inertia_estimate_bounds_the_quasi_static_error(damping, initial):
    """Dropping inertia against the inertial run: from rest the switch-on ringing of an undamped film never
    decays (an error of the order of the swing: inertia needed); from the biased equilibrium only the initial
    rate rings; the estimate (of the plan's swing) bounds the measured stretch error either way."""
    sc = _film(damping, initial)
    t = np.linspace(0.0, sc.analysis.t_end_s, 20001)
    full = _run(sc, t)["stretch"]
    qs_scene = sc.replace(membrane={"inertia": False, "damping_Pa_s": damping})
    measured = np.max(np.abs(_run(qs_scene, t)["stretch"] - full))
    with pytest.warns(fid.FidelityWarning, match="membrane.inertia = false"):
        plan = make_plan(qs_scene)
    est = next(d for d in plan.decisions if d.what == "inertia").error * plan.stretch_swing
    assert measured <= BOUND * est
    assert est <= PESSIMISM * measured
    auto = next(d for d in make_plan(with_fidelity(sc, "auto")).decisions if d.what == "inertia")
    assert auto.choice == "on"  # both miss the stretch target of 1e-4 of the swing


def test_cli_plan_prints_decisions_and_estimates(capsys):
    """``dynsim plan SCENE --json``: every decision with its estimated error; a scene's N that misses the
    target is reported with the N that meets it; a bad fidelity value is a SceneError (status 2)."""
    import json

    from dynsim.cli import main

    assert main(["plan", "cnt_multilayer", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    line = next(d for d in out["decisions"] if d["what"] == "electrode line")
    assert line["error"] > out["target"] and "segments" in line["meets"]
    assert any("analysis.segments = 16" in w for w in out["warnings"])
    assert main(["plan", "cnt_multilayer", "--auto"]) == 0
    text = capsys.readouterr().out
    assert "electrode line" in text and "energy ledger          off" in text
