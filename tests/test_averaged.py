"""The cycle-averaged converter model against the switched one (issue 10 item 5; docs/circuits.md section 8).

One switched pulse of each preset (the circuit alone, on a large fixed capacitor) checks the per-pulse closed
forms; short coupled runs (one actuation cycle of the VHB film) check the averaged tab voltage, round-trip
efficiency and losses against the switched run of the same scene. The tolerances are the errors measured on
these scenes (stated in docs/circuits.md section 8) with a margin; a wrong lag, a wrong slew limit, a wrong
loss per pulse or a wrong port energy fails them.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dynsim.circuit.averaged import (averaged_efficiency, averaged_scene, averaging_admissible, max_average_current,
                                     pulse_energies)
from dynsim.circuit.mna import FixedCapacitor
from dynsim.circuit.presets import preset
from dynsim.circuit.standalone import simulate
from dynsim.efficiency import efficiency_summary
from dynsim.errors import SceneError
from dynsim.simulation import Simulation

from test_drive_circuits import vhb_film


def _one_pulse(conv, V0: float):
    """A single charging pulse of ``conv`` into 10 nF at ``V0`` (its voltage moves by a few tenths of a
    percent): the ledger of the switched circuit from the first turn-on to the return current's zero. The
    energy tolerances scale with the largest stored energy: small capacitors keep them below 1e-12 J."""
    circuit = conv.circuit()
    tr = simulate(circuit, 1e-3, actuator=FixedCapacitor(10e-9, 0.0, V0), rtol=1e-10,
                  stop_when=lambda x: x.source.endswith("off") and x.target in ("idle", "charge_on",
                                                                                   "charge_on_blank"))
    led = tr.ledger()
    stored = led.stored_final["XDEA"] - led.stored_initial["XDEA"]
    return led.dissipated, stored


@pytest.mark.parametrize("R_w", [5.0, 500.0])
def test_buck_boost_pulse_losses_are_the_triangle_closed_form(R_w):
    """Winding I**2 R (t_on + t_off) / 3, switches I**2 R_on t / 3, energy V I (t_on + t_off) / 2."""
    V0 = 800.0
    conv = preset("buck_boost", winding_resistance_ohm=R_w, storage_F=10e-9,
                  reference={"waveform": "dc", "amplitude_V": V0 + 200.0})
    diss, stored = _one_pulse(conv, V0)
    p = pulse_energies(conv, V0, True)
    I, Vs = conv.peak_current_A, conv.storage_V
    t_on = conv.inductance_H * I / (Vs - V0)
    t_off = conv.inductance_H * I / V0
    assert float(p.losses_J["L1"]) == pytest.approx(I**2 * R_w * (t_on + t_off) / 3, rel=0.02)
    assert diss["L1"] == pytest.approx(float(p.losses_J["L1"]), rel=0.02)
    # each switch also leaks G_off Vs**2 while the other one holds the switch node (not part of the pulse)
    g = conv.switch.off_conductance_S
    assert diss["S1"] - g * Vs**2 * t_off == pytest.approx(float(p.losses_J["S1"]), rel=0.02)
    assert diss["S2"] - g * Vs**2 * t_on == pytest.approx(float(p.losses_J["S2"]), rel=0.02)
    assert stored == pytest.approx(float(p.tab_energy_J), rel=0.02)


def test_flyback_pulse_energy_and_secondary_snubber():
    """One flyback charging pulse: the secondary snubber's C (n V_in + V)**2 within 3 % (it starts discharged,
    as in a pulse train; the primary's starts at the supply, so the first pulse is not a train's) and the
    energy into the tab within 8 % (the magnetising energy less the snubbers' swing; measured 6 % low: the
    leakage rings the return current)."""
    V0 = 1000.0
    conv = preset("flyback", reference={"waveform": "dc", "amplitude_V": V0 + 100.0})
    diss, stored = _one_pulse(conv, V0)
    p = pulse_energies(conv, V0, True)
    assert diss["RSNS"] == pytest.approx(float(p.losses_J["RSNS"]), rel=0.03)
    assert stored == pytest.approx(float(p.tab_energy_J), rel=0.08)


# -- the coupled actuator ----------------------------------------------------------------------------------
REF = {"waveform": "square", "bias_V": 750.0, "amplitude_V": 750.0, "frequency_Hz": 200.0, "rise_s": 1e-3}
CASES = {"buck_boost": {"topology": "buck_boost", "reference": REF},
         "flyback": {"topology": "flyback", "reference": REF}}


@pytest.fixture(scope="module", params=list(CASES))
def pair(request):
    sc = vhb_film(CASES[request.param], 1.0 / REF["frequency_Hz"], rtol=1e-5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sw = Simulation(sc).run()
        av = Simulation(averaged_scene(sc)).run()
    return request.param, sc, sw, av


def _plateaus(t: np.ndarray) -> np.ndarray:
    """Rows away from the reference's edges: the last 60 % of each plateau (high and low)."""
    T, tr = 1.0 / REF["frequency_Hz"], REF["rise_s"]
    x = t % T
    high = (x > tr + 0.4 * (0.5 * T - tr)) & (x < 0.5 * T)
    low = x > 0.5 * T + tr + 0.4 * (0.5 * T - tr)
    return high | low


def test_averaged_tab_voltage_follows_the_switched(pair):
    """Away from the edges the averaged tab voltage is within 2.5 % of the peak of the switched one's (the
    band is 50 V / 20 V, a pulse a few volts); the averaged run has no switching events."""
    name, sc, sw, av = pair
    assert av.system.circuit is None and sw.stats["transitions"] > 100
    t = sw.t
    v_av = np.interp(t, av.t, av["terminal_voltage_V"])
    m = _plateaus(t)
    err = np.max(np.abs(sw["terminal_voltage_V"][m] - v_av[m])) / (2 * REF["amplitude_V"])
    assert err < 0.025, err


def test_averaged_efficiency_agrees_with_the_switched(pair):
    """Round trip within 0.015 (absolute); the largest converter loss (the buck-boost's switches, diodes and
    winding together; the flyback's two snubbers) within 15 %; the same keys as efficiency_summary."""
    name, sc, sw, av = pair
    e_sw, e_av = efficiency_summary(sw), averaged_efficiency(av, sc)
    assert e_av.keys() == e_sw.keys() and e_av["mean"].keys() == e_sw["mean"].keys()
    assert e_av["mean"]["losses_J"].keys() == e_sw["mean"]["losses_J"].keys()
    assert e_av["supply"] == e_sw["supply"] and len(e_av["cycles"]) == len(e_sw["cycles"]) == 1
    a, s = e_av["mean"], e_sw["mean"]
    assert a["round_trip_efficiency"] == pytest.approx(s["round_trip_efficiency"], abs=0.015)
    main = ("S1_J", "D1_J", "S2_J", "D2_J", "L1_J") if name == "buck_boost" else ("RSNP_J", "RSNS_J")
    loss_av = sum(a["losses_J"][k] for k in main)
    loss_sw = sum(s["losses_J"][k] for k in main)
    assert loss_av == pytest.approx(loss_sw, rel=0.15)
    assert a["stored_J"] == pytest.approx(s["stored_J"], rel=0.05)


# -- the criterion and bad input -------------------------------------------------------------------------------
def test_admissible_for_the_presets_not_for_a_slow_converter():
    ok, why, err = averaging_admissible(vhb_film(CASES["buck_boost"], 0.005))
    assert ok and 0.0 < err < 0.05, why
    # a 100 H inductor at 50 mA: microsecond pulses become milliseconds, near the film's resonance
    slow = vhb_film({"topology": "buck_boost", "inductance_H": 100.0, "reference": REF}, 0.005)
    ok, why, _ = averaging_admissible(slow)
    assert not ok and "keep the switched model" in why


def test_flyback_average_current_is_power_limited():
    """Back-to-back pulses: the flyback's average tab current falls as I_pk V_in / (2 (V + n V_in)) (no
    losses); the buck-boost's is I_pk / 2 at every voltage."""
    fb = preset("flyback", primary_snubber_F=1e-18, secondary_snubber_F=1e-21)  # snubbers negligible
    V = np.array([200.0, 1000.0, 3000.0])
    closed = fb.peak_current_A * fb.supply_V / (2 * (V + fb.turns_ratio * fb.supply_V))
    assert np.allclose(max_average_current(fb, V), closed, rtol=0.02)
    bb = preset("buck_boost")
    assert np.allclose(max_average_current(bb, V[:2]), 0.5 * bb.peak_current_A, rtol=1e-12)


def test_a_scene_without_a_bcm_converter_is_refused():
    with pytest.raises(SceneError) as exc:
        averaged_scene(vhb_film({"topology": "dissipative"}, 0.005))
    assert exc.value.key == "driver.topology"
