"""The energy ledger (MODEL.md section 9) closes on every example scene, and tighter tolerances close it better."""

import pytest

from dynsim import builtin
from dynsim.simulation import Simulation

TRANSIENT = [n for n in builtin.names() if builtin.load(n).analysis.kind == "transient"]


def test_there_are_transient_examples():
    assert {"vhb_step", "vhb_sine", "cnt_multilayer", "vhb_pull_in"} <= set(TRANSIENT)


@pytest.mark.parametrize("name", TRANSIENT)
def test_ledger_closes_on_example_scene_at_rtol_1e6(name):
    sc = builtin.load(name).replace(analysis={"rtol": 1e-6})
    led = Simulation(sc).run().ledger()
    assert led["relative_residual"] <= 1e-4, led
    assert led["source_energy_J"] > 0
    for k in ("electrode_dissipation_J", "viscous_dissipation_J", "damping_dissipation_J",
              "source_resistance_dissipation_J"):
        assert led[k] >= -1e-12 * led["source_energy_J"], (k, led[k])  # dissipation is never negative


@pytest.mark.parametrize("name", ["vhb_sine", "cnt_multilayer"])
def test_ledger_residual_falls_as_tolerance_tightens(name):
    res = [Simulation(builtin.load(name).replace(analysis={"rtol": rtol})).run().ledger()["relative_residual"]
           for rtol in (1e-4, 1e-6, 1e-8)]
    assert res[2] < res[0] / 10, res
    assert res[2] < 1e-5


def test_ledger_closes_for_prescribed_stretch_with_viscous_work():
    sc = builtin.load("cnt_multilayer").replace(
        load={"kind": "prescribed", "times_s": [0.0, 0.05, 0.1, 0.15], "stretches": [1.0, 1.1, 1.05, 1.1]})
    led = Simulation(sc).run().ledger()
    assert led["relative_residual"] < 1e-4
    assert led["viscous_dissipation_J"] > 0 and led["work_on_load_J"] != 0


def test_ledger_residual_falls_as_tolerance_tightens_with_an_ideal_source():
    """An ideal source on ideal electrodes (the charge algebraic, the source power v_s d(C v_s)/dt) driving a
    damped quasi-static film with a Maxwell branch: the balance closes, better at tighter tolerance."""
    from dynsim.scene import Scene

    sc = Scene.from_dict({
        "device": {"layer_thickness_m": 50e-6, "length_m": 0.01, "width_m": 0.01},
        "elastomer": {"shear_modulus_Pa": 50e3, "lock_Jm": 40.0, "relative_permittivity": 4.0,
                      "branches": [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05}]},
        "electrodes": {"sheet_resistance_ohm_per_sq": 0.0},
        "drive": {"waveform": "sine", "bias_V": 600.0, "amplitude_V": 300.0, "frequency_Hz": 20.0,
                  "series_resistance_ohm": 0.0},
        "membrane": {"inertia": False, "damping_Pa_s": 5.0},
        "analysis": {"kind": "transient", "t_end_s": 0.1, "segments": 1},
    })
    leds = [Simulation(sc.replace(analysis={"rtol": rtol})).run().ledger() for rtol in (1e-5, 1e-7, 1e-9)]
    res = [led["relative_residual"] for led in leds]
    assert res[2] < res[0] / 10 and res[2] < 1e-6, res
    assert leds[2]["viscous_dissipation_J"] > 0 and leds[2]["damping_dissipation_J"] > 0
    assert leds[2]["electrode_dissipation_J"] == 0.0


def test_ledger_of_a_run_in_which_nothing_moves_is_closed_not_undefined():
    """From the biased equilibrium at the source voltage nothing is exchanged: the residual is rounding, and
    relative to the energy stored at the start (Q**2 / 2C) it must read as closed, not as 0/0."""
    from dynsim.scene import Scene

    sc = Scene.from_dict({
        "device": {"layer_thickness_m": 50e-6},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": 4.0},
        "drive": {"waveform": "dc", "amplitude_V": 500.0, "series_resistance_ohm": 1e3},
        "initial": {"kind": "biased_equilibrium"},
        "analysis": {"kind": "transient", "t_end_s": 1e-3, "segments": 4}})
    r = Simulation(sc).run()
    led = r.ledger()
    stored = r["electrostatic_energy_J"][0]
    assert stored > 1e-9  # charged at the start
    assert abs(led["source_energy_J"]) < 1e-9 * stored
    assert led["relative_residual"] < 1e-8
