"""An ideal voltage source on ideal electrodes (issue 9 item 7): series and sheet resistance 0, the charge
follows ``C(lam) v_s(t)`` algebraically (no dummy resistance).

Checked against physics written here, not taken from dynsim: the voltage-driven one-degree-of-freedom
oscillator ``m_eff lam'' = s_e(lam, v) - s_el(lam)`` integrated with scipy; the source energy
``int v dQ`` along that reference and the ledger; ``i = C dv/dt`` on a clamped film; the quasi-static curve
(all rows algebraic) and the creep of a Maxwell branch under voltage control.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from dynsim.analysis.frequency import small_signal
from dynsim.errors import SceneError
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.system import DeaSystem

EPS0 = 8.8541878128e-12
MU, JM, EPS_R, H, L, RHO = 50e3, 40.0, 4.0, 50e-6, 0.01, 1000.0
EPS, A0, M_EFF = EPS0 * EPS_R, L * L, RHO * L * L / 12.0


def film(mode="equibiaxial", **sections) -> Scene:
    """One Gent layer, 1 cm square, 50 um, no damping, driven by an ideal source on ideal electrodes."""
    data = {
        "device": {"mode": mode, "layer_thickness_m": H, "length_m": L, "width_m": L},
        "elastomer": {"shear_modulus_Pa": MU, "lock_Jm": JM, "relative_permittivity": EPS_R,
                      "density_kg_per_m3": RHO},
        "electrodes": {"sheet_resistance_ohm_per_sq": 0.0},
        "drive": {"waveform": "step", "amplitude_V": 1000.0, "start_s": 1e-4, "rise_s": 2e-4,
                  "series_resistance_ohm": 0.0},
        "analysis": {"kind": "transient", "t_end_s": 3e-3, "segments": 1, "rtol": 1e-9, "output_points": 3001},
    }
    return Scene.from_dict(data).replace(**sections)  # replace: a new waveform drops the step's keys


# -- MODEL.md sections 1, 2, 4 written independently: (c(lam), s_el(lam), e(lam)) per mode ---------------
def closed_forms(mode):
    if mode == "equibiaxial":
        def s_el(lam, mu=MU):
            return mu * (lam - lam**-5) / (1 - (2 * lam**2 + lam**-4 - 3) / JM)
        return (lambda lam: lam**4), s_el, (lambda lam: EPS * lam**3 / H**2)

    def s_el(lam, mu=MU):
        return mu * (lam - lam**-3) / (1 - (lam**2 + lam**-2 - 2) / JM)
    return (lambda lam: lam**2), s_el, (lambda lam: EPS * lam / H**2)


def ramp(t, start, rise, A):
    return A * min(max((t - start) / rise, 0.0), 1.0)


@pytest.mark.parametrize("mode", ["equibiaxial", "pure_shear"])
def test_voltage_step_rings_as_the_one_dof_oscillator_and_the_ledger_closes(mode):
    sc = film(mode)
    d = sc.drive
    cap, s_el, e = closed_forms(mode)

    def v(t):
        return ramp(t, d.start_s, d.rise_s, d.amplitude_V)

    def rhs(t, z):
        lam, w = z
        return [w, (e(lam) * v(t) ** 2 - s_el(lam)) / M_EFF]

    r = Simulation(sc).run()
    ref = solve_ivp(rhs, (0.0, sc.analysis.t_end_s), [1.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14,
                    t_eval=r.t, max_step=d.rise_s / 20, dense_output=True)
    lam_ref = ref.y[0]
    assert np.ptp(lam_ref) > 0.05  # a real swing
    assert np.max(np.abs(r["stretch"] - lam_ref)) < 1e-7 * np.ptp(lam_ref) + 1e-9
    # the charge follows C(lam) v_s(t); the source energy is int v dQ along the reference
    C0 = EPS * A0 / H
    assert np.max(np.abs(r["charge_C"] - C0 * cap(r["stretch"]) * r["source_voltage_V"])) < 1e-7 * C0 * d.amplitude_V
    tt = np.linspace(0.0, sc.analysis.t_end_s, 200001)
    Q = C0 * cap(ref.sol(tt)[0]) * np.array([v(x) for x in tt])
    V = np.array([v(x) for x in tt])
    E_source = float(np.sum(0.5 * (V[1:] + V[:-1]) * np.diff(Q)))
    led = r.ledger()
    assert led["source_energy_J"] == pytest.approx(E_source, rel=1e-6)
    # source energy = electrostatic + elastic + kinetic: nothing is dissipated on ideal parts
    assert led["electrode_dissipation_J"] == 0.0
    assert abs(led["source_resistance_dissipation_J"]) < 1e-9 * led["source_energy_J"]
    assert led["relative_residual"] < 1e-7, led


def test_current_on_a_clamped_film_is_c_dv_dt():
    """Clamped at 1.3 (C constant), a 0.5 ms ramp to 800 V from t = 0: ``i = C dv/dt`` exactly, from the first
    sample (the start's derivative is consistent), and 0 after the ramp; the charge is C v."""
    rise, A, lam = 5e-4, 800.0, 1.3
    sc = film(load={"kind": "clamp", "stretch": lam}, drive={"waveform": "ramp", "amplitude_V": A, "start_s": 0.0,
                                                            "rise_s": rise},
              analysis={"t_end_s": 1e-3, "output_points": 101})
    C = EPS * A0 * lam**4 / H
    r = Simulation(sc).run()
    t, i = r.t, r["current_A"]
    during, after = t < rise * (1 - 1e-9), t > rise * (1 + 1e-9)
    assert np.max(np.abs(i[during] - C * A / rise)) < 1e-9 * C * A / rise
    assert np.max(np.abs(i[after])) < 1e-9 * C * A / rise
    assert i[0] == pytest.approx(C * A / rise, rel=1e-9)
    assert np.max(np.abs(r["charge_C"] - C * r["source_voltage_V"])) < 1e-12 * C * A
    assert np.max(np.abs(r["terminal_voltage_V"] - r["source_voltage_V"])) < 1e-9 * A
    assert r.ledger()["relative_residual"] < 1e-9


def test_quasi_static_film_traces_its_equilibrium_curve_with_every_row_algebraic():
    """No inertia, no damping, no branch, no ledger: every row is algebraic, and the film follows the relaxed
    curve ``s_el(lam) = e(lam) v**2`` of the source's voltage (below the EMI)."""
    sc = film(membrane={"inertia": False}, drive={"waveform": "ramp", "amplitude_V": 1200.0, "start_s": 0.0,
                                                  "rise_s": 1.0},
              analysis={"t_end_s": 1.0, "ledger": False, "output_points": 201, "rtol": 1e-8})
    sim = Simulation(sc)
    assert sim.system.mass.sum() == 0.0
    r = sim.run()
    _, s_el, e = closed_forms("equibiaxial")
    v = r["source_voltage_V"]
    lam_eq = np.array([1.0 if x == 0 else brentq(lambda z: s_el(z) - e(z) * x**2, 1.0, 1.26) for x in v])
    assert lam_eq[-1] > 1.1
    assert np.max(np.abs(r["stretch"] - lam_eq)) < 1e-8


def test_quasi_static_branch_creeps_from_the_unrelaxed_to_the_relaxed_equilibrium():
    """A Maxwell branch (40 kPa, 50 ms) under a fast 900 V step held by the ideal source: right after the
    edge the branch has not flowed (``s_el + s_k(xi = 1) = e v**2``), at the end it carries nothing
    (``s_el = e v**2``); the ledger closes with a positive viscous dissipation."""
    mu_k, tau, A, t_edge = 40e3, 0.05, 900.0, 2e-5
    sc = film(membrane={"inertia": False}, elastomer={"branches": [{"shear_modulus_Pa": mu_k, "relaxation_time_s": tau}]},
              drive={"amplitude_V": A, "start_s": 1e-5, "rise_s": t_edge},
              analysis={"t_end_s": 2.0, "output_points": 2001, "rtol": 1e-8})
    r = Simulation(sc).run()
    _, s_el, e = closed_forms("equibiaxial")
    s_k = (lambda z: mu_k * (z - z**-5))  # neo-Hookean branch at xi = 1
    lam_unrelaxed = brentq(lambda z: s_el(z) + s_k(z) - e(z) * A**2, 1.0, 1.2)
    lam_relaxed = brentq(lambda z: s_el(z) - e(z) * A**2, 1.0, 1.26)
    k = np.searchsorted(r.t, 1e-5 + t_edge)
    assert r["stretch"][k] == pytest.approx(lam_unrelaxed, abs=2e-3 * (lam_unrelaxed - 1))  # flow ~ t_edge / tau
    assert r["stretch"][-1] == pytest.approx(lam_relaxed, abs=1e-7)
    led = r.ledger()
    assert led["viscous_dissipation_J"] > 0.01 * led["source_energy_J"]
    assert led["relative_residual"] < 1e-6, led


@pytest.mark.parametrize("sections", [
    dict(load={"spring_N_per_m": 20.0}),
    dict(membrane={"inertia": False}, elastomer={"branches": [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05}]}),
    dict(load={"kind": "clamp", "stretch": 1.2}),
], ids=["inertia", "quasi_static_branch", "clamp"])
def test_ideal_source_jacobian_equals_finite_differences(sections):
    sc = film(**sections, drive={"waveform": "sine", "bias_V": 300.0, "amplitude_V": 400.0})
    s = DeaSystem.from_scene(sc, ledger=False)
    rng = np.random.default_rng(3)
    y = np.zeros(s.n)
    y[s.iL] = 0.05 * rng.standard_normal() if not s.prescribed else 0.0
    if s.iW is not None:
        y[s.iW] = rng.standard_normal()
    y[s.sX] = 0.03 * rng.standard_normal(s.K)
    y[s.sU] = 500.0
    t = 3.7e-3
    J = s.jacobian_dense(t, y)
    for k in range(s.n):
        h = 1e-6 * max(1.0, abs(y[k]))
        yp_, ym = y.copy(), y.copy()
        yp_[k] += h
        ym[k] -= h
        col = (s.rhs(t, yp_) - s.rhs(t, ym)) / (2 * h)
        assert np.allclose(J[:, k], col, rtol=1e-6, atol=1e-6 * np.max(np.abs(col)) + 1e-12), k


def test_rest_start_is_charged_by_the_source_at_t0():
    """A DC source at 700 V from t = 0: the rest start is the film at rest at stretch 1 holding C(1) 700."""
    sc = film(drive={"waveform": "dc", "amplitude_V": 700.0}, analysis={"t_end_s": 1e-4})
    r = Simulation(sc).run()
    assert r["charge_C"][0] == pytest.approx(EPS * A0 / H * 700.0, rel=1e-12)
    assert r["stretch"][0] == 1.0 and r["stretch"][-1] > 1.0


def test_ideal_source_refusals_name_the_key():
    with pytest.raises(SceneError) as exc:
        Simulation(film(drive={"current_limit_A": 1e-3}))
    assert exc.value.key == "drive.current_limit_A"
    # the linear model of an ideal source is not implemented: a clear refusal, not a wrong number
    with pytest.raises(SceneError) as exc:
        small_signal(film(analysis={"kind": "small_signal"}, drive={"bias_V": 300.0}))
    assert exc.value.key == "drive.series_resistance_ohm"
    assert math.isfinite(Simulation(film()).run()["current_A"].max())
