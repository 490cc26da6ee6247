"""Start states (issue 9 item 6): the ``[initial]`` section and ``Simulation.run(y0=...)``.

Each start is checked against physics that does not come from dynsim: a biased equilibrium solved from the
Gent closed form stays put with no current; a displaced, moving film rings at the lumped oscillator's
``omega0**2 = k / (rho L0**2 / kappa)`` with the phase its rate gives; a charge on an open circuit settles at
the charge-controlled equilibrium ``s(lam) = Q**2 / (eps A0**2 lam**5)``; a film at its source's voltage
draws no current; the stored energies at t = 0 are the closed forms and the ledger closes from them. Bad
values raise SceneError naming the key.
"""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from dynsim.errors import SceneError
from dynsim.scene import Scene
from dynsim.simulation import Simulation

EPS0 = 8.8541878128e-12
MU, JM, EPS_R, H, L, RHO = 50e3, 40.0, 4.0, 50e-6, 0.01, 1000.0
EPS, A0 = EPS0 * EPS_R, L * L


def film(**sections) -> Scene:
    """A one-layer equibiaxial Gent film, 1 cm square, 50 um thick; any section overridden."""
    data = {
        "device": {"mode": "equibiaxial", "layer_thickness_m": H, "length_m": L, "width_m": L},
        "elastomer": {"shear_modulus_Pa": MU, "lock_Jm": JM, "relative_permittivity": EPS_R,
                      "density_kg_per_m3": RHO},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e4},
        "drive": {"waveform": "dc", "amplitude_V": 0.0, "series_resistance_ohm": 1e4},
        "analysis": {"kind": "transient", "t_end_s": 0.01, "segments": 8, "rtol": 1e-8},
    }
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


# -- closed forms of MODEL.md sections 1, 2 and 4 (equibiaxial Gent), written here independently -----------
def gent_g(lam, Jm=JM):
    return 1.0 - (2 * lam**2 + lam**-4 - 3) / Jm


def gent_stress(lam, mu=MU, Jm=JM):
    return mu * (lam - lam**-5) / gent_g(lam, Jm)


def gent_stiffness(lam, mu=MU, Jm=JM):
    g, dg = gent_g(lam, Jm), -(4 * lam - 4 * lam**-5) / Jm
    return mu * ((1 + 5 * lam**-6) * g - (lam - lam**-5) * dg) / g**2


def gent_energy_density(lam, mu=MU, Jm=JM):
    return -0.5 * mu * Jm * math.log(gent_g(lam, Jm))


def capacitance(lam):
    return EPS * A0 * lam**4 / H


def test_biased_equilibrium_start_stays_there_with_no_current():
    """Prestretch 1.2 (a dead load), a Maxwell branch, a resistive line of 8 segments, the source at 800 V:
    the start is the relaxed equilibrium ``s(lam) - s(1.2) = eps lam**3 V**2 / H**2`` and nothing moves."""
    V, lam_p = 800.0, 1.2
    sc = film(elastomer={"branches": [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05}]},
              load={"prestretch": lam_p}, drive={"amplitude_V": V}, membrane={"damping_Pa_s": 1.0},
              initial={"kind": "biased_equilibrium"}, analysis={"t_end_s": 0.05})
    lam_eq = brentq(lambda z: gent_stress(z) - gent_stress(lam_p) - EPS * z**3 * V**2 / H**2, lam_p, 1.6)
    r = Simulation(sc).run()
    assert np.max(np.abs(r["stretch"] - lam_eq)) < 1e-10
    assert np.max(np.abs(r["current_A"])) < 1e-10 * V / 1e4  # against the source's short-circuit current
    assert np.max(np.abs(r.segment_voltages_V() - V)) < 1e-9 * V
    assert r["viscous_stretch_0"][0] == pytest.approx(lam_eq, abs=1e-12)  # relaxed: xi = lam


def test_displaced_moving_start_rings_at_the_lumped_oscillator_frequency():
    """Undamped Gent film prestretched to 1.3, no voltage, started at lam0 + a with rate b: it rings as
    ``lam0 + a cos(w0 t) + (b / w0) sin(w0 t)``, ``w0**2 = k / (rho L0**2 / 12)``, k the Gent tangent stiffness
    (a dead load adds none)."""
    lam0, a = 1.3, 1e-4
    w0 = math.sqrt(gent_stiffness(lam0) / (RHO * L**2 / 12.0))
    b = -0.7 * a * w0
    T = 2 * math.pi / w0
    sc = film(load={"prestretch": lam0}, initial={"kind": "state", "stretch": lam0 + a, "stretch_rate_per_s": b},
              analysis={"t_end_s": 6 * T, "output_points": 1201})
    r = Simulation(sc).run()
    t, lam = r.t, r["stretch"]
    expected = lam0 + a * np.cos(w0 * t) + (b / w0) * np.sin(w0 * t)
    assert np.max(np.abs(lam - expected)) < 1e-3 * a
    assert r["stretch_rate_per_s"][0] == b
    # the frequency from upward crossings of lam0 (linear interpolation), over five periods
    x = lam - lam0
    k = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    crossings = t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])
    period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert len(crossings) >= 5 and period == pytest.approx(T, rel=1e-6)
    assert np.max(np.abs(r["charge_C"])) == 0.0  # no voltage anywhere: no charge moves


def test_charge_on_an_open_circuit_settles_at_the_charge_controlled_equilibrium():
    """A charge Q on ideal electrodes behind 1e15 ohm (an open circuit), the source at 0 V, a damped film
    starting at rest: the charge stays and the film settles where ``s(lam) = Q**2 / (eps A0**2 lam**5)``
    (the Maxwell stress ``eps lam**3 phi**2 / H**2`` with ``phi = Q / C(lam)``)."""
    Q = capacitance(1.0) * 1800.0  # 1800 V at rest: past the voltage EMI (1290 V), stable under charge control
    sc = film(electrodes={"sheet_resistance_ohm_per_sq": 0.0}, drive={"series_resistance_ohm": 1e15},
              membrane={"damping_Pa_s": 60.0}, initial={"kind": "state", "charge_C": Q},
              analysis={"segments": 1, "t_end_s": 0.01})
    r = Simulation(sc).run()
    q = r["charge_C"]
    assert q[0] == pytest.approx(Q, rel=1e-12)
    assert r["terminal_voltage_V"][0] == pytest.approx(Q / capacitance(1.0), rel=1e-12)
    assert np.max(np.abs(q - Q)) < 1e-5 * Q  # the leak through 1e15 ohm: t_end / (R C) ~ 1e-7
    lam_eq = brentq(lambda z: gent_stress(z) - q[-1] ** 2 / (EPS * A0**2 * z**5), 1.0, 2.0)
    assert lam_eq > 1.05
    assert r["stretch"][-1] == pytest.approx(lam_eq, abs=1e-7)
    assert r["terminal_voltage_V"][-1] == pytest.approx(q[-1] / capacitance(lam_eq), rel=1e-6)


@pytest.mark.parametrize("given", ["voltage_V", "charge_C"])
def test_film_at_its_source_voltage_draws_no_current(given):
    """A clamped film (stretch 1.2) started with every segment at 600 V (or with the charge ``C(1.2) 600``
    spread over them), the source at 600 V behind 10 kOhm and a line of 8 segments: no current, no change."""
    V = 600.0
    sc = film(load={"kind": "clamp", "stretch": 1.2}, drive={"amplitude_V": V},
              initial={"kind": "state", given: V if given == "voltage_V" else capacitance(1.2) * V})
    r = Simulation(sc).run()
    assert np.max(np.abs(r["current_A"])) < 1e-12 * V / 1e4
    assert np.max(np.abs(r.segment_voltages_V() - V)) < 1e-10 * V
    assert r["charge_C"][0] == pytest.approx(capacitance(1.2) * V, rel=1e-12)
    # the same film started uncharged does draw the charging current (the check can fail)
    r0 = Simulation(sc.replace(initial={"kind": "rest", given: None})).run()
    assert np.max(r0["current_A"]) > 0.01 * V / 1e4


def test_ledger_closes_from_a_non_rest_start_and_counts_the_stored_energies_at_t0():
    """Stretch 1.05 moving at 2/s, 300 V on the segments, a branch at xi = 1.02, then a step to 600 V: the
    stored energies at t = 0 are the closed forms, and the ledger closes only because they count."""
    lam, rate, V, xi = 1.05, 2.0, 300.0, 1.02
    mu_k, J_k = 40e3, 30.0
    sc = film(elastomer={"branches": [{"shear_modulus_Pa": mu_k, "relaxation_time_s": 0.05, "lock_Jm": J_k}]},
              membrane={"damping_Pa_s": 0.5}, analysis={"segments": 4, "t_end_s": 0.02},
              drive={"waveform": "step", "amplitude_V": 600.0, "start_s": 1e-3, "rise_s": 1e-3},
              initial={"kind": "state", "stretch": lam, "stretch_rate_per_s": rate, "voltage_V": V,
                       "viscous_stretches": [xi]})
    r = Simulation(sc).run()
    vol = A0 * H
    assert r["electrostatic_energy_J"][0] == pytest.approx(0.5 * capacitance(lam) * V**2, rel=1e-12)
    assert r["kinetic_energy_J"][0] == pytest.approx(0.5 * 2 * vol * (RHO * L**2 / 12) * rate**2, rel=1e-12)
    elastic0 = vol * (gent_energy_density(lam) + gent_energy_density(lam / xi, mu_k, J_k))
    assert r["elastic_energy_J"][0] == pytest.approx(elastic0, rel=1e-12)
    led = r.ledger()
    assert led["relative_residual"] < 1e-6, led
    stored0 = r["electrostatic_energy_J"][0] + r["kinetic_energy_J"][0] + r["elastic_energy_J"][0]
    assert stored0 > 1e3 * abs(led["residual_J"])  # the balance would miss by the stored energies otherwise


@pytest.mark.parametrize("sections, key", [
    (dict(initial={"kind": "state", "stretch": -3.9}), "initial.stretch"),
    (dict(initial={"kind": "state", "stretch": 5.0}), "initial.stretch"),  # the lock is at 4.64
    (dict(initial={"kind": "state", "stretch": 0.3}), "initial.stretch"),  # so is I1 - 3 = Jm in compression
    (dict(initial={"kind": "state", "viscous_stretches": [1.0, 1.0]}), "initial.viscous_stretches"),
    (dict(initial={"kind": "state", "viscous_stretches": [-1.0]}), "initial.viscous_stretches[0]"),
    (dict(initial={"kind": "state", "viscous_stretches": [0.35]}), "initial.viscous_stretches[0]"),  # 1/0.35 locks
    (dict(initial={"kind": "state", "voltage_V": 100.0, "charge_C": 1e-9}), "initial.charge_C"),
    (dict(initial={"kind": "rest", "voltage_V": 100.0}), "initial.voltage_V"),
    (dict(initial={"kind": "biased_equilibrium", "stretch": 1.1}), "initial.stretch"),
    (dict(initial={"kind": "biased_equilibrium", "voltage_V": 5000.0}), "initial.voltage_V"),  # past the EMI
    (dict(initial={"kind": "state", "stretch_rate_per_s": 1.0}, membrane={"inertia": False, "damping_Pa_s": 1.0}),
     "initial.stretch_rate_per_s"),
    (dict(initial={"kind": "state", "stretch": 1.3}, load={"kind": "clamp", "stretch": 1.2}), "initial.stretch"),
    (dict(initial={"kind": "state", "stretch": 1.1}, membrane={"inertia": False}), "initial.stretch"),
    (dict(initial={"kind": "state", "voltage_V": 100.0}, drive={"series_resistance_ohm": 0.0, "amplitude_V": 50.0},
          electrodes={"sheet_resistance_ohm_per_sq": 0.0}, analysis={"segments": 1}), "initial.voltage_V"),
    (dict(initial={"kind": "state", "stretch": 1.8},
          electrodes={"law": "percolation", "sheet_resistance_ohm_per_sq": 1e5, "density_ratio": 3.0}),
     "initial.stretch"),  # past the loss of percolation (rho0 / rho_c = 3: area stretch 3)
])
def test_bad_start_raises_scene_error_naming_the_key(sections, key):
    branches = {"branches": [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05, "lock_Jm": 10.0}]}
    with pytest.raises(SceneError) as exc:
        Simulation(film(elastomer=branches, **sections)).run(t_end=1e-4)
    assert exc.value.key == key
    assert key in str(exc.value)


def test_run_y0_takes_a_named_start_or_a_checked_vector():
    sim = Simulation(film(elastomer={"branches": [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05}]},
                          analysis={"t_end_s": 1e-4}))
    s = sim.system
    r = sim.run(y0={"kind": "state", "stretch": 1.05, "voltage_V": 200.0})
    assert r["stretch"][0] == 1.05 and r["terminal_voltage_V"][0] < 200.0 < r.segment_voltages_V()[0, 0] + 1e-9
    with pytest.raises(SceneError, match="y0") as exc:
        sim.run(y0=np.zeros(s.n - 1))
    assert exc.value.key == "y0" and str(s.n) in exc.value.valid
    y = np.zeros(s.n)
    y[s.iL] = -3.9 - s.lam0  # stretch -3.9
    with pytest.raises(SceneError) as exc:
        sim.run(y0=y)
    assert exc.value.key.startswith(f"y0[{s.iL}]") and exc.value.value == pytest.approx(-3.9)
    y[s.iL] = 0.0
    y[s.sU.start] = np.nan
    with pytest.raises(SceneError) as exc:
        sim.run(y0=y)
    assert exc.value.key == "y0"
    y[s.sU.start] = 0.0
    assert sim.run(y0=y)["stretch"][-1] == pytest.approx(s.lam0)  # a valid vector still runs (large signal)


def test_cli_exits_2_on_a_bad_start_and_writes_nothing(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text('[analysis]\nkind = "transient"\n[initial]\nkind = "state"\nstretch = -3.9\n')
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "run", str(scene), "--out", str(out)],
                       capture_output=True, text=True, cwd=Path(__file__).parent.parent)
    assert p.returncode == 2 and "initial.stretch" in p.stderr
    assert not out.exists() or not any(out.iterdir())


def test_a_biased_equilibrium_at_a_vanishing_bias_is_the_rest_state():
    """Found by the fuzzer: a bias whose square underflows (5.9e-184 V) on a loaded film made the root bracket
    empty (a ValueError from brentq). The film stays at its rest stretch, uncharged to the last digit."""
    from dynsim.linearize import operating_point
    from dynsim.system import DeaSystem

    sc = Scene.from_dict({
        "device": {"mode": "pure_shear", "layers": 7, "layer_thickness_m": 1.2060073574827498e-05,
                   "length_m": 0.013292654252866406, "width_m": 0.010750577347496832},
        "elastomer": {"shear_modulus_Pa": 679541.5475367074, "lock_Jm": 26.487173659227725,
                      "relative_permittivity": 5.783407506141232},
        "load": {"dead_load_N": 0.030839777786278305, "true_stress_Pa": 4985.642708257939,
                 "spring_N_per_m": 2.319580180711993, "spring_rest_stretch": 1.198105815285154},
        "analysis": {"kind": "transient"}})
    system = DeaSystem.from_scene(sc)
    y = operating_point(system, 5.858001507009749e-184)
    assert y[system.iL] == 0.0 and np.all(np.abs(y[system.sU]) < 1e-180)
