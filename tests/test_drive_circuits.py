"""Drive circuits solved with the actuator in one DAE (issue 10; MODEL.md sections 7, 9; docs/circuits.md).

The closed forms run on a clamped film with ideal electrodes, whose capacitance C = eps0 eps_r A / H is written
here from the geometry (not taken from dynsim), so that the circuit sees the actuator through the port row of
the coupled system: a wrong port row, a missing current term or a wrong capacitance fails them. The ledger and
the converter tests run the real actuator (a moving, viscoelastic film behind a resistive electrode line).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynsim.efficiency import cycle_efficiencies, efficiency_summary
from dynsim.errors import SceneError
from dynsim.scene import Scene
from dynsim.simulation import Simulation

EPS0 = 8.8541878128e-12
H, L0, W0, EPS_R = 50e-6, 0.02, 0.02, 3.0
C_FILM = EPS0 * EPS_R * L0 * W0 / H  # 2.125e-10 F


def clamped(netlist: str, t_end: float, rtol: float = 1e-8, controllers=(), **analysis) -> Scene:
    """A clamped film (stretch 1) with ideal electrodes behind the circuit ``netlist``."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": H, "length_m": L0, "width_m": W0},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": EPS_R},
        "electrodes": {"sheet_resistance_ohm_per_sq": 0.0},
        "load": {"kind": "clamp", "stretch": 1.0},
        "circuit": {"netlist": netlist, "controllers": list(controllers)},
        "analysis": {"kind": "transient", "t_end_s": t_end, "segments": 1, "rtol": rtol, **analysis},
    })


def test_film_capacitance_is_the_closed_form():
    sim = Simulation(clamped("V1 in 0 DC 1\nR1 in tab 1k\nXDEA tab 0 dea\n", 1e-6))
    assert sim.system.C0 * sim.system.N == pytest.approx(C_FILM, rel=1e-12)


@pytest.mark.parametrize("Q, expected", [(5.0, 0.7476), (10.0, 0.8598)])
def test_resonant_transfer_between_equal_capacitors(Q, expected):
    """C1 = C_film charged to V0 discharges through L and R into the film; a switched diode stops the transfer
    at the first current zero. Energy ratio ((1 + exp(-delta)) / 2)**2 (MODEL.md section 7)."""
    L, V0 = 10e-3, 1000.0
    Cs = C_FILM / 2
    R = math.sqrt(L / Cs) / Q
    zeta = 1.0 / (2.0 * Q)
    delta = math.pi * zeta / math.sqrt(1.0 - zeta**2)
    ratio = ((1.0 + math.exp(-delta)) / 2.0) ** 2
    assert ratio == pytest.approx(expected, abs=1e-4)
    # a switch (R/2 on) and the winding (R/2) in series; the switch opens at the first current zero
    net = (f"C1 a 0 {C_FILM!r} IC={V0}\nS1 a b SWX ON\nL1 b tab {L!r} RSER={R / 2!r}\nXDEA tab 0 dea\n"
           f".model SWX SW(RON={R / 2!r} ROFF=1e15)\n")
    stop = {"kind": "threshold", "name": "zero", "switch": "S1", "signal": "i(L1)", "level": 0.0,
            "rising": False, "turn_on": False, "initial_on": True}
    half_period = math.pi * math.sqrt(L * Cs)
    r = Simulation(clamped(net, 1.5 * half_period, controllers=[stop])).run()
    E1 = 0.5 * C_FILM * V0**2
    E2 = r["electrostatic_energy_J"][-1]
    assert E2 / E1 == pytest.approx(ratio, abs=1e-4)
    # the switch opened once, at the current zero after half a period of the damped ring
    off = [t for t, on in r.solution.switch_log["S1"] if not on]
    omega_d = math.sqrt(1.0 / (L * Cs) - (R / (2 * L)) ** 2)
    assert off == [pytest.approx(math.pi / omega_d, rel=1e-6)]
    assert r.ledger()["relative_residual"] < 1e-6


def test_step_charge_through_a_resistor_loses_half():
    V, R = 1000.0, 10e3
    tau = R * C_FILM
    r = Simulation(clamped(f"V1 in 0 DC {V}\nR1 in tab {R}\nXDEA tab 0 dea\n", 40 * tau)).run()
    led = r.ledger()
    stored = r["electrostatic_energy_J"][-1]
    assert stored == pytest.approx(0.5 * C_FILM * V**2, rel=1e-8)
    assert led["circuit_dissipation_J"]["R1"] == pytest.approx(0.5 * C_FILM * V**2, rel=1e-6)
    assert led["sources_J"]["V1"] == pytest.approx(C_FILM * V**2, rel=1e-6)


@pytest.mark.parametrize("x", [0.1, 1.0, 5.0])
def test_ramp_charge_loss(x):
    """A linear ramp of duration T through R into C loses C V**2 (x - x**2 (1 - exp(-1/x))), x = RC/T."""
    V, R = 1000.0, 10e3
    T = R * C_FILM / x
    t_end = T + 40 * R * C_FILM
    r = Simulation(clamped(f"V1 in 0 PWL(0 0 {T!r} {V})\nR1 in tab {R}\nXDEA tab 0 dea\n", t_end)).run()
    loss = C_FILM * V**2 * (x - x**2 * (1.0 - math.exp(-1.0 / x)))
    assert r.ledger()["circuit_dissipation_J"]["R1"] == pytest.approx(loss, rel=1e-5)


@pytest.mark.parametrize("N", [1, 4])
def test_staircase_charge_loss(N):
    """Charging in N equal steps (each settled) loses (1/N) C V**2 / 2."""
    V, R = 1000.0, 10e3
    tau = R * C_FILM
    dwell = 30 * tau
    pts = ["0 0"]
    for k in range(1, N + 1):
        t0 = (k - 1) * dwell + 1e-3 * tau
        pts.append(f"{t0!r} {V * (k - 1) / N!r} {t0 + 1e-6 * tau!r} {V * k / N!r}")
    r = Simulation(clamped(f"V1 in 0 PWL({' '.join(pts)})\nR1 in tab {R}\nXDEA tab 0 dea\n", N * dwell)).run()
    assert r.ledger()["circuit_dissipation_J"]["R1"] == pytest.approx(0.5 * C_FILM * V**2 / N, rel=2e-4)


# -- the real actuator ------------------------------------------------------------------------------------
def vhb_film(driver: dict, t_end: float, rtol: float = 1e-6, sheet: float = 100.0, segments: int = 4,
             law: str = "constant") -> Scene:
    """The VHB film of vhb_step (prestretch 3, three Maxwell branches, inertia) behind a drive preset."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"preset": "VHB4910_Wang2016"},
        "electrodes": {"preset": "carbon_grease", "sheet_resistance_ohm_per_sq": sheet, "law": law},
        "load": {"prestretch": 3.0},
        "driver": driver,
        "analysis": {"kind": "transient", "t_end_s": t_end, "segments": segments, "rtol": rtol},
    })


def test_buck_boost_ledger_closes_across_switching():
    """Drawn = returned + stored + every loss + mechanical work, across hundreds of switching events, and the
    residual falls with the tolerance."""
    residuals = {}
    for rtol in (1e-5, 1e-7):
        r = Simulation(vhb_film({"topology": "buck_boost"}, 0.004, rtol=rtol)).run()
        assert r.stats["transitions"] > 200
        led = r.ledger()
        residuals[rtol] = led["relative_residual"]
        assert led["electrode_dissipation_J"] > 0 and led["viscous_dissipation_J"] > 0
        assert abs(led["port_mismatch_J"]) < 1e-9 * led["electrostatic_change_J"]
    assert residuals[1e-7] < 1e-5
    assert residuals[1e-7] < 0.2 * residuals[1e-5]


def test_buck_boost_recovery_rises_with_inductor_quality():
    """One actuation cycle each: more winding resistance (lower Q) recovers less; efficiencies in (0, 1)."""
    rec = {}
    for R_w in (2.0, 200.0, 2000.0):
        r = Simulation(vhb_film({"topology": "buck_boost", "winding_resistance_ohm": R_w,
                                 "reference": {"waveform": "square", "bias_V": 1000.0, "amplitude_V": 1000.0,
                                               "frequency_Hz": 100.0, "rise_s": 2e-3}}, 0.01)).run()
        cy = cycle_efficiencies(r)
        assert len(cy) == 1
        c = cy[0]
        rec[R_w] = c.round_trip_efficiency
        assert 0.0 < c.charging_efficiency < 1.0
        assert 0.0 < c.round_trip_efficiency < 1.0
        # the cycle's books: what was drawn and not returned is lost, kept or worked
        assert c.losses_J["L1_J"] > 0
    assert rec[2.0] > rec[200.0] + 0.005 > rec[2000.0] + 0.05


def pulses(result, *switches) -> int:
    """How many times the switches turned on."""
    return sum(on for s in switches for _, on in result.solution.switch_log[s])


def test_buck_boost_runs_1000_switching_cycles():
    r = Simulation(vhb_film({"topology": "buck_boost", "peak_current_A": 0.02,
                             "reference": {"waveform": "square", "bias_V": 1000.0, "amplitude_V": 1000.0,
                                           "frequency_Hz": 200.0, "rise_s": 1e-3}}, 0.01)).run()
    assert pulses(r, "S1", "S2") >= 1000
    assert r.ledger()["relative_residual"] < 1e-4
    e = efficiency_summary(r)
    assert len(e["cycles"]) == 2
    assert 0.3 < e["mean"]["round_trip_efficiency"] < 1.0


def test_flyback_runs_1000_switching_cycles():
    """A 12 V flyback in boundary conduction at 0.1 A peak: about 2000 pulses in one 100 Hz actuation cycle.
    Its snubbers cost C V**2 per pulse at the kilovolt secondary, so at this low peak current the round trip is
    poor (docs/circuits.md section 5); the ledger's residual here is the integration error of ~4000 restarts
    (it falls 10x per 10x rtol: tests below)."""
    r = Simulation(vhb_film({"topology": "flyback", "peak_current_A": 0.1,
                             "reference": {"waveform": "square", "bias_V": 500.0, "amplitude_V": 500.0,
                                           "frequency_Hz": 100.0, "rise_s": 2e-3}}, 0.01)).run()
    assert pulses(r, "SP", "SS") >= 1000
    assert r.ledger()["relative_residual"] < 2e-2
    c = cycle_efficiencies(r)[0]
    assert 0.0 < c.round_trip_efficiency < c.charging_efficiency < 1.0
    assert c.losses_J["RSNP_J"] + c.losses_J["RSNS_J"] > 0.5 * (c.drawn_J - c.returned_J)


def test_flyback_ledger_residual_falls_with_the_tolerance():
    res = {}
    for rtol in (1e-6, 1e-8):
        r = Simulation(vhb_film({"topology": "flyback"}, 0.002, rtol=rtol)).run()
        assert r.stats["transitions"] > 250
        res[rtol] = abs(r.ledger()["residual_J"])
    assert res[1e-8] < 0.1 * res[1e-6]


# -- scene validation -------------------------------------------------------------------------------------
@pytest.mark.parametrize("data, key", [
    ({"driver": {"topology": "buck_bost"}}, "driver.topology"),
    ({"driver": {"topology": "buck_boost", "inductance": 1e-3}}, "driver.inductance"),
    ({"driver": {"topology": "buck_boost", "inductance_H": -1.0}}, "driver.inductance_H"),
    ({"driver": {"topology": "buck_boost"}, "drive": {"amplitude_V": 100.0}}, "drive.amplitude_V"),
    ({"circuit": {"netlist": "V1 in 0 DC 1\nR1 in tab 1k\nQ1 a b c\nXDEA tab 0 dea\n"}}, "circuit.netlist line 3"),
    ({"circuit": {"netlist": "V1 in 0 DC 1\nR1 in 0 1k\n"}}, "circuit.netlist"),
    ({"circuit": {"netlist": "V1 in 0 DC 1\nS1 in tab SWX\nXDEA tab 0 dea\n.model SWX SW(RON=1)\n",
                  "controllers": [{"kind": "clok", "name": "c"}]}}, "circuit.controllers[0].kind"),
    ({"circuit": {"netlist": "V1 in 0 DC 1\nS1 in tab SWX\nXDEA tab 0 dea\n.model SWX SW(RON=1)\n",
                  "controllers": [{"kind": "clock", "name": "c", "switches_high": ["S1"], "period": 1.0}]}},
     "circuit.controllers[0].period"),
    ({"circuit": {"netlist": "V1 in 0 DC 1\nR1 in tab 1k\nXDEA tab 0 dea\n"}, "driver": {"topology": "buck_boost"}},
     "driver.topology"),
])
def test_bad_circuit_scenes_name_the_key(data, key):
    base = {"analysis": {"kind": "transient", "t_end_s": 1e-3}}
    with pytest.raises(SceneError) as exc:
        Simulation(Scene.from_dict({**base, **data}))
    assert exc.value.key.startswith(key), exc.value


def test_a_circuit_scene_round_trips_through_toml():
    import tomllib

    sc = vhb_film({"topology": "buck_boost", "inductance_H": 5e-3,
                   "reference": {"waveform": "square", "bias_V": 1000.0, "amplitude_V": 1000.0,
                                 "frequency_Hz": 100.0, "rise_s": 2e-3}}, 0.01)
    again = Scene.from_dict(tomllib.loads(sc.to_toml()))
    assert again == sc
    assert again.drive_circuit() == sc.drive_circuit()


@pytest.mark.parametrize("segments, sheet", [(1, 0.0), (4, 1e3), (1, 1e3)])
def test_coupled_jacobian_equals_finite_differences(segments, sheet):
    """The port row's entries (kernel) and the circuit's (MNA) against central differences of the rows, on a
    moving, charged film with a percolating electrode line."""
    from dynsim.circuit.controllers import ControllerRuntime
    from dynsim.circuit.standalone import implied_controllers

    sc = vhb_film({"topology": "buck_boost"}, 1e-3, sheet=sheet, segments=segments,
                  law="percolation" if sheet else "constant")
    s = Simulation(sc).system
    rt = ControllerRuntime(list(s.circuit.circuit.controllers) + implied_controllers(s.circuit.circuit), s.circuit)
    s.sw = rt.sw
    s.sw[s.circuit.switch_index["S1"]] = 1.0
    rng = np.random.default_rng(3)
    y, _ = s.initial_state()
    y = y + rng.normal(0.0, 1.0, s.n) * np.where(np.array(s.layout.units) == "V", 300.0, 1e-3)
    y[s.iL] = 0.1
    J = s.jacobian_dense(1e-4, y)
    # every row but the energy quadratures (they never feed back: no entries, by design), entry by entry
    # against its row's scale
    rows = np.array([i for i, u in enumerate(s.layout.units) if u != "J"])
    FD = np.zeros_like(J)
    for c in range(s.sQ.start):
        h = 1e-6 * max(abs(y[c]), 1.0)
        yp, ym = y.copy(), y.copy()
        yp[c] += h
        ym[c] -= h
        FD[:, c] = (s.rhs(1e-4, yp) - s.rhs(1e-4, ym)) / (2 * h)
    for r in rows:
        scale = np.abs(FD[r]).max()
        bad = np.abs(J[r, :s.sQ.start] - FD[r, :s.sQ.start]) > 1e-5 * np.abs(FD[r, :s.sQ.start]) + 1e-8 * scale
        assert not bad.any(), (s.layout.names[r], [s.layout.names[c] for c in np.nonzero(bad)[0]])


def test_the_plan_replaces_the_converter_by_its_averaged_model_when_asked(tmp_path):
    """analysis.driver_model = 'averaged' runs the Thevenin stand-in (no switching) and reports the converter's
    efficiencies from its loss model, close to the switched run's (tests/test_averaged.py has the tolerances);
    'auto' keeps the switched model for a single actuation cycle."""
    from dynsim.jobs import run_scene

    drv = {"topology": "buck_boost", "reference": {"waveform": "square", "bias_V": 1000.0, "amplitude_V": 1000.0,
                                                   "frequency_Hz": 100.0, "rise_s": 2e-3}}
    sc = vhb_film(drv, 0.01)
    avg = sc.replace(analysis={"driver_model": "averaged"})
    sim = Simulation(avg)
    assert sim.averaged and sim.system.circuit is None
    assert any(d.choice == "cycle-averaged converter" for d in sim.plan.decisions)
    auto = Simulation(sc.replace(analysis={"driver_model": "auto"}))
    assert not auto.averaged and any(d.choice == "switched converter" for d in auto.plan.decisions)
    s_avg = run_scene(avg, tmp_path / "avg")
    s_sw = run_scene(sc.replace(outputs={"plots": False}), tmp_path / "sw")
    assert s_avg["efficiency"]["model"] == "cycle-averaged"
    assert s_avg["efficiency"]["mean"]["round_trip_efficiency"] == pytest.approx(
        s_sw["efficiency"]["mean"]["round_trip_efficiency"], abs=0.015)


def test_a_pyspice_circuit_drives_the_actuator():
    """A PySpice Circuit (through dynsim.circuit.netlist.from_pyspice) on the clamped film: an RC charge with
    the closed form v(t) = V (1 - exp(-t / RC)) at the tab and half the energy lost in the resistor."""
    from PySpice.Spice.Netlist import Circuit as PyCircuit
    from PySpice.Unit import u_kOhm, u_V

    from dynsim.circuit.netlist import from_pyspice

    c = PyCircuit("rc on the film")
    c.V("1", "sup", c.gnd, 1000 @ u_V)
    c.R("1", "sup", "tab", 10 @ u_kOhm)
    c.X("DEA", "dea", "tab", c.gnd)
    scene = clamped("", 40 * 10e3 * C_FILM)
    scene = Scene.from_dict({**scene.to_dict(), "circuit": {}})
    r = Simulation(scene, circuit=from_pyspice(c)).run()
    tau = 10e3 * C_FILM
    v = r["terminal_voltage_V"]
    assert np.allclose(v, 1000.0 * (1 - np.exp(-r.t / tau)), atol=1e-5 * 1000.0)
    assert r.ledger()["circuit_dissipation_J"]["R1"] == pytest.approx(0.5 * C_FILM * 1000.0**2, rel=1e-6)
