"""Closed forms that the self-consistent checks (ledger, ngspice built from the same functions) cannot see
(issue 9 item 13): the RC line on the sparse small-signal path, the admittance behind a source resistance,
the membrane's resonance frequency, and the true-stress load in the energy ledger. Each was seen to fail
against its planted bug (the issue lists them). The physics helpers are test_outputs' (written from
MODEL.md, not from dynsim)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import trapezoid

import dynsim.linearize as linearize
from dynsim.analysis.frequency import small_signal
from dynsim.linearize import operating_point
from dynsim.plan import planned_system
from dynsim.simulation import Simulation
from test_outputs import (MODES, capacitance, elastic_s, electrode_weight, equilibrium_stretch, film, load_s,
                          line_resistance, maxwell_s, multiplicity, volume)

LOADS = {"dead_load_N": 0.01, "true_stress_Pa": 4e3, "spring_N_per_m": 1.0, "spring_rest_stretch": 1.05}


# -- the RC line (MODEL.md section 6) on both small-signal paths ---------------------------------------------
def clamped_line(N, R_s=0.0):
    """Equibiaxial film clamped at 1.2 on a 1 MOhm/sq line of N segments (N + 1 states: above 200 the
    small-signal solve is sparse)."""
    return film("equibiaxial", electrodes={"sheet_resistance_ohm_per_sq": 1e6},
                drive={"waveform": "sine", "bias_V": 500.0, "amplitude_V": 5.0, "series_resistance_ohm": R_s},
                load={"kind": "clamp", "stretch": 1.2}, analysis={"kind": "small_signal", "segments": N})


def line_closed_form(sc, wRC):
    """(omega, Y_line): the continuous line's input admittance sqrt(j w C/R) tanh(sqrt(j w R C))."""
    R = line_resistance(sc, sc.electrodes.sheet_resistance_ohm_per_sq, 1.2)
    C = capacitance(sc, 1.2)
    w = wRC / (R * C)
    return w, np.sqrt(1j * w * C / R) * np.tanh(np.sqrt(1j * w * R * C))


WRC = np.geomspace(1e-2, 1e2, 41)  # w R C from the capacitive limit to deep in the line's sqrt(w) regime


def test_rc_line_admittance_converges_as_one_over_N_squared_on_dense_and_sparse_paths(monkeypatch):
    errs = {}
    for N in (64, 256):
        sc = clamped_line(N)
        w, Y = line_closed_form(sc, WRC)
        lad = small_signal(sc, w / (2 * np.pi), ["admittance_S"])["admittance_S"].data
        errs[N] = np.max(np.abs(lad / Y - 1))
    # the two paths are exercised: dense solves up to _DENSE_MAX states, sparse LU above
    assert planned_system(clamped_line(64)).n <= linearize._DENSE_MAX < planned_system(clamped_line(256)).n
    # the midpoint ladder is second order: 4x the segments, 16x less error (measured 3.05e-3 and 1.91e-4)
    assert errs[256] < 2.5e-4
    assert 14.0 < errs[64] / errs[256] < 18.0, errs
    # the dense path on the very same 256-segment scene agrees with the sparse one to rounding
    sc = clamped_line(256)
    w, _ = line_closed_form(sc, WRC[::5])  # 9 frequencies: 257 x 257 dense complex solves are slow
    sparse = small_signal(sc, w / (2 * np.pi), ["admittance_S"])["admittance_S"].data
    monkeypatch.setattr(linearize, "_DENSE_MAX", 10**6)
    dense = small_signal(sc, w / (2 * np.pi), ["admittance_S"])["admittance_S"].data
    assert np.max(np.abs(dense / sparse - 1)) < 1e-10


@pytest.mark.parametrize("N", [64, 256])
def test_admittance_behind_a_source_resistance_is_seen_at_the_tab(N):
    """With R_s = 0.4 R (linearize.response): admittance_S = Y_line at the tab, impedance_ohm = 1/Y_line,
    current_A per source volt = 1/(R_s + 1/Y_line); the ladder's own error bounds each (see above)."""
    sc0 = clamped_line(N)
    R = line_resistance(sc0, 1e6, 1.2)
    sc = clamped_line(N, R_s=0.4 * R)
    w, Y = line_closed_form(sc, WRC)
    ss = small_signal(sc, w / (2 * np.pi), ["admittance_S", "impedance_ohm", "current_A"])
    tol = 4e-3 if N == 64 else 2.5e-4
    assert np.max(np.abs(ss["admittance_S"].data / Y - 1)) < tol
    assert np.max(np.abs(ss["impedance_ohm"].data * Y - 1)) < tol
    i = 1 / (0.4 * R + 1 / Y)
    assert np.max(np.abs(ss["current_A"].data / i - 1)) < tol
    # and the source resistance matters here: the current is far from the tab admittance at high w R C
    assert np.max(np.abs(i / Y - 1)) > 0.5


# -- the membrane's resonance (MODEL.md section 4) ------------------------------------------------------------
def voltage_held_film(mode):
    """Elastic Gent film with stiff electrodes under the DC film's loads, ideal electrodes behind 10 ohm (w R C
    ~ 1e-5 at the resonance: the source holds the voltage), no damping."""
    return film(mode, load=LOADS, electrodes={"sheet_resistance_ohm_per_sq": 0.0},
                drive={"waveform": "dc", "amplitude_V": 500.0, "series_resistance_ohm": 10.0},
                analysis={"kind": "small_signal", "segments": 1})


def resonance_closed_form(sc, V_b):
    """(lam_b, f_n): linearizing (rho L0**2/kappa) d2lam/dt2 = s_load + s_e - s_el about the relaxed stretch at
    V_b with the voltage held gives w_n**2 = k_eff / (rho L0**2/kappa), k_eff = d/dlam (s_el - s_load - s_e)
    the tangent stiffness of the net nominal stress (softened by the Maxwell stress). From the Gent formula
    of MODEL.md section 2, differentiated numerically here."""
    lam = equilibrium_stretch(sc, V_b)

    def net(x):
        return elastic_s(sc, x) - load_s(sc, x) - maxwell_s(sc, x, V_b**2)

    h = 1e-6
    k_eff = (net(lam + h) - net(lam - h)) / (2 * h)
    m_eff = sc.elastomer.density_kg_per_m3 * sc.device.length_m**2 / sc.membrane.kappa
    return lam, np.sqrt(k_eff / m_eff) / (2 * np.pi)


@pytest.mark.parametrize("mode", MODES)
def test_small_signal_resonance_of_an_undamped_membrane(mode):
    sc = voltage_held_film(mode)
    _, f_n = resonance_closed_form(sc, 500.0)
    f = f_n * np.linspace(0.987, 1.011, 4001)  # resolution 6e-6 f_n, f_n not on the grid's centre
    H = small_signal(sc, f, ["stretch"])["stretch"]
    f_peak = f[np.argmax(H.magnitude)]
    assert f_peak == pytest.approx(f_n, rel=1e-5)
    assert H.magnitude.max() > 1e3 * H.magnitude[0]  # a sharp, undamped resonance


@pytest.mark.parametrize("mode", MODES)
def test_transient_rings_at_the_membrane_resonance(mode):
    """Released 1e-4 above its biased equilibrium, the film rings at f_n (amplitude-dependent shift ~1e-8)."""
    sc = voltage_held_film(mode)
    lam_b, f_n = resonance_closed_form(sc, 500.0)
    sc = sc.replace(analysis={"kind": "transient", "t_end_s": 20 / f_n, "output_points": 4001, "rtol": 1e-8})
    sim = Simulation(sc)
    y0 = operating_point(sim.system, 500.0)
    assert y0[sim.system.iL] + sim.system.lam0 == pytest.approx(lam_b, rel=1e-10)
    y0[sim.system.iL] += 1e-4
    r = sim.run(y0=y0)
    x = r["stretch"] - lam_b
    assert np.max(np.abs(x)) == pytest.approx(1e-4, rel=1e-3)  # undamped
    k = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    t_up = r.t[k] - x[k] * (r.t[k + 1] - r.t[k]) / (x[k + 1] - x[k])  # upward zero crossings
    assert len(t_up) >= 18
    assert np.mean(np.diff(t_up)) == pytest.approx(1 / f_n, rel=1e-5)


# -- a true-stress load in the energy ledger (MODEL.md sections 4 and 9) -------------------------------------
@pytest.mark.parametrize("mode", MODES)
def test_ledger_closes_with_a_true_stress_load(mode):
    """The film under a constant true stress of 20 kPa stepped to 700 V: the load's work is a third of the
    source energy, so a wrong sign of its potential leaves a residual of ~0.5; and the work is
    -m V int s_load dlam = -m V sigma (1 + t_p/H) ln(lam1/lam0) (the nominal stress is sigma lam2 lam3)."""
    sc = film(mode, load={"true_stress_Pa": 2e4}, membrane={"damping_Pa_s": 5.0}, analysis={"t_end_s": 5e-3})
    r = Simulation(sc).run()
    led = r.ledger()
    assert led["relative_residual"] < 1e-5, led
    lam = r["stretch"]
    assert lam[-1] > 1.03 * lam[0]
    mV = multiplicity(mode) * volume(sc)
    work = -mV * trapezoid(r["load_stress_Pa"], lam)
    closed = -mV * 2e4 * (1 + electrode_weight(sc)) * np.log(lam[-1] / lam[0])
    assert work == pytest.approx(closed, rel=1e-6)
    assert led["work_on_load_J"] == pytest.approx(closed, rel=1e-9)
    assert abs(closed) > 0.1 * led["source_energy_J"]
