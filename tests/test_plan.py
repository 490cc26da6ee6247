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
    rate rings; the estimate (of the plan's swing) bounds the measured stretch error either way, and the
    current's (a ringing of a 1e-5 stretch is a current error of several % at 1 Hz)."""
    sc = _film(damping, initial)
    t = np.linspace(0.0, sc.analysis.t_end_s, 20001)
    full = _run(sc, t)
    qs_scene = sc.replace(membrane={"inertia": False, "damping_Pa_s": damping})
    qs = _run(qs_scene, t)
    measured = np.max(np.abs(qs["stretch"] - full["stretch"]))
    late = t > 1e-3 * t[-1]
    measured_i = np.max(np.abs(qs["current_A"] - full["current_A"])[late]) / np.max(np.abs(full["current_A"][late]))
    with pytest.warns(fid.FidelityWarning, match="membrane.inertia = false"):
        plan = make_plan(qs_scene)
    d = next(d for d in plan.decisions if d.what == "inertia")
    est = d.error * plan.stretch_swing
    assert measured <= BOUND * est
    assert est <= PESSIMISM * measured
    # the current: the ringing's rate times the voltage (from rest it is the current's own size)
    assert measured_i <= BOUND * d.current_error and d.current_error <= PESSIMISM * measured_i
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


# -- the electrode line at linear edges ---------------------------------------------------------------------
def _clamped_edge(N, wf, ratio, lumped=False, target=None):
    """The clamped line of :func:`_clamped_line` (RC 85 us) driven by linear edges of ``ratio`` x RC: a step
    from 0 to 500 V after 2 RC, or a 300 +- 200 V square of 40 RC periods (its switch-on excluded below)."""
    RC = 8.5e-5
    Tr = ratio * RC
    if wf == "step":
        drive = {"waveform": "step", "amplitude_V": 500.0, "bias_V": 0.0, "rise_s": Tr, "start_s": 2 * RC}
        t_end = 13 * RC + Tr
    else:
        f = 1 / (40 * RC + 4 * Tr)
        drive = {"waveform": "square", "amplitude_V": 200.0, "bias_V": 300.0, "rise_s": Tr, "frequency_Hz": f}
        t_end = 2 / f
    sc = _clamped_line(N).replace(drive=dict(drive, series_resistance_ohm=1e4), initial={"kind": "rest"},
                                  analysis={"t_end_s": t_end, "electrode_model": "lumped" if lumped else "ladder"})
    return sc.replace(analysis={"fidelity_target": target}) if target else sc


@pytest.mark.parametrize("wf, ratio", [("step", 0.1), ("step", 10.0), ("square", 1.0)])
def test_edge_line_estimate_matches_the_ladder_error_of_a_run(wf, ratio):
    """A linear edge's corners: the current's error of the N-segment ladder against a 256-segment run,
    relative to its peak (after the square's switch-on), is first order in 1/N, not the band's second order,
    and the time-domain estimate (Laplace inversion of the corners' ramp responses) gives it within 20 %;
    the plan's own N for a 1 % target meets it."""
    ref_sc = _clamped_edge(256, wf, ratio)
    t = np.linspace(0.0, ref_sc.analysis.t_end_s, 20001)
    ref = _run(ref_sc, t)
    late = ref["time_s"] > (0.0 if wf == "step" else 20 * 8.5e-5)
    peak = np.max(np.abs(ref["current_A"][late]))
    measured = {}
    for N, lumped in ((1, True), (2, False), (8, False)):
        sc = _clamped_edge(N, wf, ratio, lumped)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fid.FidelityWarning)
            est = next(d for d in make_plan(sc).decisions if d.what == "electrode line").error
        measured[N] = np.max(np.abs(_run(sc, t)["current_A"] - ref["current_A"])[late]) / peak
        assert est / 1.2 <= measured[N] <= 1.2 * est
    assert measured[2] / measured[8] < 6.0  # first order: 4x per 4x in N (the band's second order: 16x)
    auto = make_plan(with_fidelity(_clamped_edge(1, wf, ratio, target=1e-2), "auto"))
    sc = _clamped_edge(auto.segments, wf, ratio, auto.lumped)
    assert np.max(np.abs(_run(sc, t)["current_A"] - ref["current_A"])[late]) / peak <= 1e-2


@pytest.mark.parametrize("name, t_end, Ns, order", [("vhb_step", 0.05, (1, 2, 8), True),
                                                   ("cnt_multilayer", 0.15, (4, 16), True),
                                                   ("vhb_sine", 0.05, (1, 2, 8), False)])
def test_line_stretch_estimate_bounds_the_stretch_error_of_a_run(name, t_end, Ns, order):
    """The line also moves the stretch, through the charge the Maxwell stress follows. At an edge (vhb_step's
    1 ms step, 50 ms): the ladder's series resistance is ``R/3 (1 + 1/(2 N^2))``, so its charge lags the
    exact line's by ``C R / (6 N^2)``: a stretch error second order in 1/N (4x per doubling), estimated from
    the relative charge error in the time domain times the edge's stretch (twice, on an inertial film). On
    a sine (cnt_multilayer, w RC ~ 2): the charge's relative error at the drive frequency times the stretch
    per volt. vhb_sine switches 2 kV on from rest: that jump is an edge too, whose charge sets the ringing
    the undamped film keeps (and the current it carries). Against 128 segments, the estimates bound the
    measured stretch and current errors within the band."""
    from dynsim import builtin

    sc = builtin.load(name).replace(analysis={"t_end_s": t_end, "ledger": False, "rtol": 1e-9})
    t = np.linspace(0.0, t_end, 4001)

    def stretch(N):
        r = _run(sc.replace(analysis={"segments": N, "electrode_model": "lumped" if N == 1 else "ladder"}), t)
        return np.interp(t, r["time_s"], r["stretch"]), np.interp(t, r["time_s"], r["current_A"])

    from dynsim.plan import _feed_time

    ref, i_ref = stretch(128)
    late = t >= min(20 * _feed_time(sc), 0.5 * t_end)  # after the switch-on charging
    measured = {}
    for N in Ns:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fid.FidelityWarning)
            plan = make_plan(sc.replace(analysis={"segments": N, "electrode_model": "lumped" if N == 1 else "ladder"}))
        d = next(d for d in plan.decisions if d.what == "electrode line")
        est = d.stretch_error * plan.stretch_swing
        lam, i = stretch(N)
        measured[N] = np.max(np.abs(lam - ref))
        assert measured[N] <= BOUND * est and est <= PESSIMISM * measured[N]
        current = np.max(np.abs(i - i_ref)[late]) / np.max(np.abs(i_ref[late]))
        assert current <= BOUND * (d.error + d.current_error)
    if order:
        assert measured[Ns[-2]] / measured[Ns[-1]] > 12.0  # second order: 16x per 4x in N


# -- inertia at edges ---------------------------------------------------------------------------------------
def _edge_film(drive, damping=0.0):
    """The film of :func:`_film` (resonance ~150 Hz) driven by linear edges from rest, 0.1 s."""
    return Scene.from_dict({
        "device": {"layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"shear_modulus_Pa": 50e3, "relative_permittivity": 4.8},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e3},
        "drive": dict({"series_resistance_ohm": 1e4}, **drive),
        "membrane": {"damping_Pa_s": damping},
        "analysis": {"kind": "transient", "t_end_s": 0.1, "segments": 1, "electrode_model": "lumped",
                     "ledger": False},
    })


@pytest.mark.parametrize("drive, damping", [
    ({"waveform": "step", "amplitude_V": 6000.0, "rise_s": 3e-4}, 0.0),  # w0 T_r ~ 0.9: rings like a step
    ({"waveform": "step", "amplitude_V": 6000.0, "rise_s": 3e-2, "start_s": 0.01}, 0.0),  # w0 T_r ~ 90
    ({"waveform": "ramp", "amplitude_V": 6000.0, "rise_s": 0.05}, 0.0),  # x_qs ~ t^2: its curvature
    ({"waveform": "square", "amplitude_V": 3000.0, "bias_V": 3000.0, "frequency_Hz": 20.0, "rise_s": 2e-3}, 30.0),
    ({"waveform": "staircase", "step_V": 1000.0, "steps": 6, "step_duration_s": 0.015, "rise_s": 1e-3}, 0.0),
])
def test_edge_inertia_estimate_bounds_the_quasi_static_error(drive, damping):
    """Edges ring at their spectrum at the resonance (a linear edge: ``dX sinc(w0 T_r/2)``, a ramp's
    curvature too): dropping inertia against the inertial run, the estimate from the corners of the
    quasi-static stretch bounds the stretch and current errors (the current after 0.1 ms) within the band."""
    sc = _edge_film(drive, damping)
    t = np.linspace(0.0, 0.1, 40001)
    full = _run(sc, t)
    qs_scene = sc.replace(membrane={"inertia": False, "damping_Pa_s": damping})
    qs = _run(qs_scene, t)
    late = full["time_s"] > 1e-4
    measured = np.max(np.abs(qs["stretch"] - full["stretch"]))
    measured_i = np.max(np.abs(qs["current_A"] - full["current_A"])[late]) / np.max(np.abs(full["current_A"][late]))
    with pytest.warns(fid.FidelityWarning, match="membrane.inertia = false"):
        plan = make_plan(qs_scene)
    d = next(d for d in plan.decisions if d.what == "inertia")
    est = d.error * plan.stretch_swing
    assert measured <= BOUND * est and est <= PESSIMISM * measured
    assert measured_i <= BOUND * d.current_error and d.current_error <= PESSIMISM * measured_i


# -- viscous branches ---------------------------------------------------------------------------------------
def _viscous_film(tau, bias):
    """A quasi-static film (inertia off: the branch alone differs) with one Maxwell branch of ``tau``, driven
    by 9 kV peak at 1 Hz for half a period: a biased sine from its equilibrium, or (bias 0) an AC sine from
    rest, whose stretch ~ v^2 starts without a rate jump."""
    return Scene.from_dict({
        "device": {"layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"shear_modulus_Pa": 50e3, "relative_permittivity": 4.8,
                      "branches": [{"shear_modulus_Pa": 20e3, "relaxation_time_s": tau}]},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e3},
        "drive": {"waveform": "sine", "bias_V": bias, "amplitude_V": 9000.0 - bias, "frequency_Hz": 1.0,
                  "series_resistance_ohm": 1e4},
        "membrane": {"inertia": False},
        "initial": {"kind": "rest" if bias == 0.0 else "biased_equilibrium"},
        "analysis": {"kind": "transient", "t_end_s": 0.5, "segments": 1, "electrode_model": "lumped",
                     "ledger": False, "rtol": 1e-9},
    })


@pytest.mark.parametrize("tau, bias, meets", [(1e-5, 0.0, "relaxed"), (5e3, 6000.0, "frozen"),
                                              (0.1, 6000.0, "dynamic"), (1e-5, 6000.0, "dynamic")])
def test_branch_estimates_bound_the_frozen_and_relaxed_errors(tau, bias, meets):
    """Each viscous-branch decision against the full run: frozen (the dashpot held: tau -> 1e12 s) and
    relaxed (the branch removed, as the plan's scene drops it). The estimates (frozen: the branch's creep
    ``k_b/k swing (1 - e^{-t/tau})``; relaxed: its lag ``w tau`` and its stiffening after a rate jump of the
    quasi-static stretch) bound the measured stretch and current errors (after the switch-on window) within
    the band; the plan's choice meets the target, a dynamic branch's alternatives both miss it. The last
    case is relaxed-looking (10 us) but its biased start jumps the stretch rate: the film is stiffer for
    ~tau, a current error of 1 %."""
    from dynsim.plan import _feed_time

    sc = _viscous_film(tau, bias)
    t = np.unique(np.concatenate([np.geomspace(1e-8, 0.5, 3000), np.linspace(0.0, 0.5, 4001)]))
    full = _run(sc, t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fid.FidelityWarning)
        plan = make_plan(sc)
        auto = make_plan(with_fidelity(sc, "auto"))
    d = next(d for d in plan.decisions if d.what.startswith("branch 0"))
    assert d.meets == meets
    late = t >= min(20 * _feed_time(sc), 0.01 * t[-1])
    peak = np.max(np.abs(full["current_A"][late]))
    models = {"frozen": sc.replace(elastomer={"branches": [{"shear_modulus_Pa": 20e3, "relaxation_time_s": 1e12}]}),
              "relaxed": auto.scene.replace(membrane={"inertia": False}) if meets == "relaxed" else
              sc.replace(elastomer={"branches": []})}
    if meets == "relaxed":
        assert not auto.scene.elastomer.branches  # the plan's choice: the branch removed
    for model in ([meets] if meets != "dynamic" else ["frozen", "relaxed"]):
        r = _run(models[model], t)
        stretch = np.max(np.abs(r["stretch"] - full["stretch"])) / plan.stretch_swing
        current = np.max(np.abs(r["current_A"] - full["current_A"])[late]) / peak
        est_stretch, est_current = d.alternatives[model]
        assert stretch <= BOUND * est_stretch and est_stretch <= PESSIMISM * stretch, model
        assert current <= BOUND * est_current and est_current <= PESSIMISM * current, model
        if meets == "dynamic":  # the cheaper model really misses the target
            assert stretch > fid.STRETCH_SHARE * plan.target or current > plan.target
        else:
            assert stretch <= fid.STRETCH_SHARE * plan.target and current <= plan.target


# -- the 5x scene -------------------------------------------------------------------------------------------
def test_quasi_static_example_drops_inertia_line_and_branches_within_its_stated_error():
    """examples/quasi_static_ac.toml (issue 12's 5x target): the plan drops inertia (a smooth start: the
    stretch ~ v^2 has no rate jump), lumps the line, relaxes the 10 us branch and keeps the 1e5 s one
    (frozen would do); against the full model at rtol 1e-8 the plan's run (its own tolerance included) is
    within its stated stretch and current errors, and the statement is not vacuous (within 30x)."""
    from pathlib import Path

    from dynsim.plan import compare_fidelity

    sc = Scene.from_toml(Path(__file__).parent.parent / "examples" / "quasi_static_ac.toml")
    c = compare_fidelity(sc, repeats=1)
    plan = c["plan"]
    assert not plan.inertia and plan.lumped and len(plan.scene.elastomer.branches) == 1
    assert c["stretch_error_auto"] <= c["stated_stretch_error"] <= PESSIMISM * c["stretch_error_auto"]
    assert c["current_error_auto"] <= c["stated_current_error"] <= PESSIMISM * c["current_error_auto"]
    assert c["steps_auto"] * 4 < c["steps_scene"]  # the ringing inertia resolves


def test_line_stretch_estimate_on_a_switched_on_inertial_film_falls_with_n():
    """The benchmark scene (bias switched on from rest, inertial film, 1 MOhm/sq): the line's stretch error
    falls with N (second order), and the estimate stays above the measured error by less than 30x. Before,
    the exact line's w (RC)^2 / 45 term was charged to the ladder too, a floor at 1e-3 of the swing that
    warned every N up to 4096 (measured 5.9e-6 at N = 64, 9e-8 at 512)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
    from reference import reference_scene

    def run(N):
        sc = reference_scene(N, rtol=1e-8).replace(analysis={"output_points": 1001, "output_grid": "uniform",
                                                              "t_end_s": 0.02})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return Simulation(sc).run()

    ref = run(1024)
    for N in (16, 64):
        measured = np.max(np.abs(run(N)["stretch"] - ref["stretch"])) / np.ptp(ref["stretch"])
        line = next(d for d in make_plan(reference_scene(N)).decisions if d.what == "electrode line")
        assert measured <= 1.5 * line.stretch_error <= 45.0 * measured, (N, measured, line.stretch_error)


# -- the plan's set-up costs (issue 12 item 5): the shortcuts must not change what it decides -----------------
def test_long_ladder_by_matrix_power_is_the_continued_fraction():
    """Above ``_LADDER_POWER_MIN`` segments the ladder's impedance at complex frequencies is the Moebius map of
    one segment raised to the (N - 1)-th power by squaring: it is the ladder the continued fraction defines
    (to round-off, over the Laplace inversion's contour, where the real part of s changes sign), and at the
    drive frequency it converges to the exact line as 1/N^2."""
    R, C = 2e6, 2e-9
    t = np.geomspace(1e-3 * R * C / 1024**2, 30 * R * C, 40)
    s = fid._TALBOT_DELTA[None, :] / t[:, None]
    for N in (fid._LADDER_POWER_MIN, 100, 1024):
        yc, Z = s * C / N, 1.0 / (s * C / N)
        for _ in range(N - 1):
            Z = 1.0 / (yc + 1.0 / (R / N + Z))
        Z = R / (2 * N) + Z
        assert np.max(np.abs(fid._ladder_impedance_s(s, R, C, N, False) / Z - 1.0)) < 1e-11, N
    w = np.array([2j * math.pi * 5e3])
    exact = fid._line_impedance_s(w, R, C)
    e = [abs(fid._ladder_impedance_s(w, R, C, N, False)[0] / exact[0] - 1) for N in (256, 512, 1024)]
    assert e[0] / e[1] == pytest.approx(4.0, rel=0.02) and e[1] / e[2] == pytest.approx(4.0, rel=0.02)


def test_cached_relaxed_curve_follows_the_film():
    """The plan's relaxed curve is cached per mechanical parameters: a plan built again gives the same swing
    and pull-in as the uncached :func:`solve_quasistatic`, and a film that differs only in its modulus or its
    prestretch gets its own curve, whatever was planned before."""
    from dynsim.analysis.quasistatic import solve_quasistatic
    from dynsim.blocks.drive import Waveform
    from dynsim.mechanics import Mechanics
    from dynsim.plan import _quasistatic_view, _swing

    base = _film(f=50.0)
    soft = base.replace(elastomer={"shear_modulus_Pa": 30e3})
    swings = []
    for sc in (base, soft, base, soft.replace(drive={"bias_V": 4000.0}), base.replace(load={"prestretch": 1.5})):
        p = make_plan(sc)
        qs = solve_quasistatic(_quasistatic_view(sc))
        assert p.stretch_swing == _swing(sc, qs, Mechanics.from_scene(sc), Waveform(sc.drive), False)
        assert p.pull_in_stretch == (qs.emi.stretch if qs.emi is not None else None)
        swings.append(p.stretch_swing)
    assert len(set(swings)) == 4  # the two moduli, the lower bias and the prestretch


@pytest.mark.parametrize("R_s", [1e5, 2.2e5])
def test_rate_of_charge_below_the_drop_threshold_is_as_accurate_as_the_link_current(R_s):
    """vhb_sine's feed (a drop of ~0.04 of the drive at 100 kOhm, ~0.09 at 220 kOhm: below
    ``CURRENT_DROP_RATE_OF_CHARGE``): the plan reads the terminal current as the rate of the total charge, and
    on the same trajectory (the tolerances do not depend on the formula) that is within 1.3x of the link
    current's error against a tight run, at a loose and a moderate rtol; a drop above the threshold keeps the
    link current."""
    from dynsim import builtin
    from dynsim.plan import CURRENT_DROP_RATE_OF_CHARGE

    def sc(rtol, R=R_s):
        return builtin.load("vhb_sine").replace(
            drive={"series_resistance_ohm": R}, events={"pull_in": "off", "gent_lock": "off"},
            analysis={"rtol": rtol, "t_end_s": 0.05, "ledger": False, "output_grid": "uniform",
                      "output_points": 1001})

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fid.FidelityWarning)
        ref = Simulation(sc(1e-10)).run()
        late = ref.t >= 0.2 * ref.t[-1]
        amp = 0.5 * np.ptp(ref["current_A"][late])
        for rtol in (1e-3, 1e-5):
            rate, link = Simulation(sc(rtol)), Simulation(sc(rtol))
            assert rate.plan.current_output == "rate_of_charge"
            link.plan.current_output = "link"
            e_rate, e_link = (np.max(np.abs(s.run()["current_A"] - ref["current_A"])[late]) / amp
                              for s in (rate, link))
            assert e_rate <= 1.3 * e_link, (rtol, e_rate, e_link)
        above = Simulation(sc(1e-3, R=10 * R_s))
        drop = float(next(d for d in above.plan.decisions if d.what == "terminal current").reason.split("~")[1].split()[0])
        assert drop > CURRENT_DROP_RATE_OF_CHARGE and above.plan.current_output == "link"


@pytest.mark.parametrize("tau0", [None, 1e-5])
def test_tridiagonal_newton_band_costs_no_steps_even_with_a_fast_branch(tau0):
    """Band storage (n > DENSE_MAX_STATES) keeps the Newton matrix tridiagonal (NEWTON_HALF_BANDWIDTH = 1),
    dropping the branches' coupling to the stretch that half-bandwidth K + 2 kept: on vhb_sine at N = 160
    (branches of 0.6-61 s, and moved to 10 us - 10 ms, faster than the steps) it takes the residual evaluations
    of the whole mechanical block within 20 % (the step counts' own scatter), at rtol 1e-4 and 1e-6, to the
    same stretch within the tolerance's reach (the residual is exact either way)."""
    from dynsim import builtin
    from dynsim.system import NEWTON_HALF_BANDWIDTH

    s = builtin.load("vhb_sine").replace(events={"pull_in": "off", "gent_lock": "off"}, analysis={
        "segments": 160, "t_end_s": 0.05, "ledger": False, "output_grid": "uniform", "output_points": 501})
    if tau0 is not None:
        s = s.replace(elastomer={"branches": [{"shear_modulus_Pa": b.shear_modulus_Pa, "lock_Jm": b.lock_Jm,
                                               "relaxation_time_s": tau0 * 10**k}
                                              for k, b in enumerate(s.elastomer.branches)]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fid.FidelityWarning)
        for rtol in (1e-4, 1e-6):
            out = {}
            for hb in (NEWTON_HALF_BANDWIDTH, len(s.elastomer.branches) + 2):
                sim = Simulation(s.replace(analysis={"rtol": rtol}))
                assert sim.plan.storage == "band" and sim.system.newton_band == NEWTON_HALF_BANDWIDTH
                sim.system.newton_band = hb
                out[hb] = sim.run()
            tri, block = out[NEWTON_HALF_BANDWIDTH], out[len(s.elastomer.branches) + 2]
            ratio = tri.stats["residual_evaluations"] / block.stats["residual_evaluations"]
            assert ratio < 1.2, (rtol, ratio)
            assert np.max(np.abs(tri["stretch"] - block["stretch"])) < 300 * rtol * np.ptp(block["stretch"])


def test_jacobian_storage_band_without_the_ledger_dense_with_it():
    """Without the ledger the plan takes band storage from BAND_MIN_STATES states (vhb_sine at N = 64, 69
    states): within 1.3x dense's residual evaluations, to the same stretch and current within the tolerance's
    reach. With the ledger (vhb_step, 20 states) it keeps dense: on band the ledger's Newton iterates lag the
    charges (its rows' entries are dense only) and IDA takes over twice the steps."""
    from dynsim import builtin
    from dynsim.plan import BAND_MIN_STATES

    def pair(scene):
        out = {}
        for st in ("auto", "dense", "band"):
            sim = Simulation(scene.replace(analysis={"linear_solver": st}))
            out[st] = (sim.plan.storage, sim.run())
        return out

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fid.FidelityWarning)
        sine = builtin.load("vhb_sine").replace(analysis={"segments": 64, "ledger": False, "rtol": 1e-6,
                                                          "t_end_s": 0.05, "output_grid": "uniform"})
        r = pair(sine)
        assert r["auto"][0] == "band" and r["auto"][1].system.n > BAND_MIN_STATES
        band, dense = r["band"][1], r["dense"][1]
        assert band.stats["residual_evaluations"] < 1.3 * dense.stats["residual_evaluations"]
        for q in ("stretch", "current_A"):
            assert np.max(np.abs(band[q] - dense[q])) < 100 * 1e-6 * np.ptp(dense[q]), q
        r = pair(builtin.load("vhb_step"))
        assert r["auto"][0] == "dense"
        assert r["band"][1].stats["steps"] > 2 * r["dense"][1].stats["steps"]
