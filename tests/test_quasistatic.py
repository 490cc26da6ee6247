"""Quasi-static electromechanics against the closed forms of MODEL.md section 4 and the seed's numbers."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from dynsim.analysis.quasistatic import blocking_stress, solve_quasistatic
from dynsim.mechanics import EPS0, Mechanics

from conftest import film


def test_equibiaxial_neo_hookean_emi_matches_seed():
    r = solve_quasistatic(film())
    # closed form: lam**2 - lam**-4 = phi~**2 lam**4 peaks at lam = 4**(1/6)
    lam_c = 4.0 ** (1.0 / 6.0)
    assert r.emi.stretch == pytest.approx(lam_c, rel=1e-9)
    assert r.emi.stretch == pytest.approx(1.2599, abs=5e-5)
    assert r.emi.phi_nondim == pytest.approx(math.sqrt(lam_c**-2 - lam_c**-8), rel=1e-9)
    assert r.emi.phi_nondim == pytest.approx(0.6874, abs=5e-5)
    assert r.emi.thickness_stretch == pytest.approx(0.63, abs=5e-3)
    # neo-Hookean has no lock: a voltage ramp finds no state to snap to
    assert r.snap.stretch is None


@pytest.mark.parametrize("f, seed_ratio", [(1.0, 1.61 / 1.21), (-1.0, 1.06 / 0.87)])
def test_true_prestress_shifts_instability_as_in_seed(f, seed_ratio):
    mu = 1e5
    r = solve_quasistatic(film(mu=mu, load={"true_stress_Pa": f * mu}))
    lam0 = brentq(lambda x: x**2 - x**-4 - f, 0.5, 3.0)
    lam_c = brentq(lambda x: x**6 - 2 * f * x**4 - 4, 0.8, 3.0)  # d/dlam of phi~**2 = lam**-2 - lam**-8 - f lam**-4
    assert r.rest_stretch == pytest.approx(lam0, rel=1e-9)
    assert r.emi.stretch == pytest.approx(lam_c, rel=1e-8)
    assert r.emi.stretch / r.rest_stretch == pytest.approx(seed_ratio, abs=0.01)


def _has_emi(Jm):
    return solve_quasistatic(film(Jm=Jm)).emi is not None


def test_gent_instability_vanishes_below_jm_7_3():
    assert not _has_emi(7.0) and not _has_emi(7.25)
    assert _has_emi(7.5) and _has_emi(15.0)
    lo, hi = 7.0, 8.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _has_emi(mid) else (mid, hi)
    assert 7.3 <= hi <= 7.4  # seed: 7.3-7.4


def test_gent_snap_lands_on_stable_branch_below_lock():
    scene = film(Jm=15.0)
    r = solve_quasistatic(scene)
    mech = Mechanics.from_scene(scene)
    assert r.snap.stretch is not None
    assert r.emi.stretch < r.snap.stretch < r.lock_stretch
    assert math.sqrt(mech.voltage_squared(r.snap.stretch)) == pytest.approx(r.emi.voltage_V, rel=1e-9)
    assert mech.voltage_squared_slope(r.snap.stretch) > 0
    assert r.lock_stretch == pytest.approx(3.0, abs=0.01)  # seed: Jm = 15 <-> locking stretch 3.0


def test_pure_shear_neo_hookean_is_monotonic_unless_compressed():
    r = solve_quasistatic(film(mode="pure_shear"))
    assert r.emi is None and r.stable.all()
    assert np.all(np.diff(r.voltage_V) > 0)
    # closed form lam**2 - lam**-2 = phi~**2 lam**2 along the curve
    mech = Mechanics.from_scene(film(mode="pure_shear"))
    phit2 = mech.eps / mech.mu_a * (r.voltage_V / mech.H) ** 2
    lam = r.stretch
    assert np.allclose(lam**2 - lam**-2, phit2 * lam**2, rtol=1e-9, atol=1e-12)
    compressed = solve_quasistatic(film(mode="pure_shear", load={"true_stress_Pa": -0.5e5}))
    assert compressed.emi is not None


@pytest.mark.parametrize("mu", [1e4, 1e6])
def test_blocking_stress_is_eps_E_squared(mu):
    scene = film(mu=mu)
    mech = Mechanics.from_scene(scene)
    v = np.array([0.0, 500.0, 2000.0])
    E = v / scene.device.layer_thickness_m
    assert np.allclose(blocking_stress(mech, v, 1.0), 4.0 * EPS0 * E**2, rtol=1e-12)
    r = solve_quasistatic(film(mu=mu, load={"kind": "clamp", "stretch": 1.0}))
    assert np.allclose(r.blocking_stress_Pa, 4.0 * EPS0 * (r.blocking_voltage_V / 50e-6) ** 2, rtol=1e-12)


def test_dead_load_equilibrium_closed_form():
    F = 0.05  # N on a 20 mm x 50 um face
    scene = film(load={"dead_load_N": F})
    r = solve_quasistatic(scene)
    mech = Mechanics.from_scene(scene)
    s = F / (0.02 * 50e-6)
    lam, phi = r.stretch[::50], r.voltage_V[::50]
    lhs = mech.mu_a * (lam - lam**-5)
    rhs = mech.eps * lam**3 * phi**2 / mech.H**2 + s
    assert np.allclose(lhs, rhs, rtol=1e-9)


def test_prestretch_sets_rest_stretch():
    r = solve_quasistatic(film(Jm=100.0, load={"prestretch": 2.5}))
    assert r.rest_stretch == pytest.approx(2.5, rel=1e-10)


def _electrode_scene(t_p, mu_p=1e6, f=0.0, mu=1e5):
    return film(mu=mu, electrodes={"thickness_m": t_p, "shear_modulus_Pa": mu_p}, load={"true_stress_Pa": f * mu})


def test_finite_thickness_electrode_tends_to_thin_electrode():
    thin = solve_quasistatic(film())
    devs = []
    for t_p in (1e-6, 1e-7, 1e-8, 1e-9):
        r = solve_quasistatic(_electrode_scene(t_p))
        devs.append(abs(r.emi.voltage_V - thin.emi.voltage_V) / thin.emi.voltage_V)
    assert devs[0] > devs[1] > devs[2] > devs[3]
    assert devs[3] < 3e-4
    assert devs[2] / devs[3] == pytest.approx(10.0, rel=0.01)  # first order in t_p


@pytest.mark.parametrize("f", [0.0, 0.5, -0.5])
def test_finite_thickness_electrode_follows_seed_eq29(f):
    mu, mu_p, t_p, H = 1e5, 2e6, 2e-6, 50e-6
    scene = _electrode_scene(t_p, mu_p, f, mu)
    r = solve_quasistatic(scene)
    t_p0, t_a0 = 2 * t_p, H  # one layer: two electrode layers
    a = mu_p * t_p0 / (mu * t_a0)
    b = t_p0 / t_a0
    lam = r.stretch[1:]
    phit2 = 4.0 * EPS0 / mu * (r.voltage_V[1:] / H) ** 2
    # seed Eq. 29: lam**2 - lam**-4 - phi~**2 lam**4 / (1 + a) - f (1 + b)/(1 + a) = 0
    resid = lam**2 - lam**-4 - phit2 * lam**4 / (1 + a) - f * (1 + b) / (1 + a)
    assert np.max(np.abs(resid)) < 1e-9 * np.max(lam**2)
    if f == 0.0:
        # the voltage scale grows by sqrt(1 + a): the EMI stretch stays, its voltage scales
        thin = solve_quasistatic(film(mu=mu))
        assert r.emi.stretch == pytest.approx(thin.emi.stretch, rel=1e-9)
        assert r.emi.voltage_V / thin.emi.voltage_V == pytest.approx(math.sqrt(1 + a), rel=1e-9)
