"""Drive circuits (MODEL.md sections 7 and 9, issue 10): closed forms of charge transfer, the energy ledger
across switching events, compiled stamps against the Python reference, netlists, presets and ngspice."""

import math

import numpy as np
import pytest

from dynsim.circuit import (ActuatorPort, Capacitor, Circuit, Coupling, CurrentSource, Diode, DiodeModel,
                            FixedCapacitor, Guard, Inductor, Resistor, State, StateMachine, Switch, SwitchModel,
                            VoltageSource, clock, threshold, transformer)
from dynsim.circuit.mna import KIND_NAMES, Assembly
from dynsim.circuit.netlist import format_netlist, format_value, from_pyspice, parse_netlist, parse_value, to_ngspice
from dynsim.circuit.presets import BuckBoost, DissipativeBaseline, Flyback, preset
from dynsim.circuit.standalone import Scales, simulate
from dynsim.errors import SceneError
from dynsim.scene import Drive


def dc(v):
    return Drive(waveform="dc", amplitude_V=v)


# -- closed forms (MODEL.md section 7) ------------------------------------------------------------------------
@pytest.mark.parametrize("Q, expected", [(5.0, 0.7476), (10.0, 0.8598)])
def test_resonant_transfer_between_equal_capacitors_stopped_at_the_first_current_zero(Q, expected):
    """C1 charged, C2 empty, L and R between them (R split between the switch and the winding); the switch
    opens at the first current zero: E(C2)/E(C1, 0) = ((1 + exp(-delta))/2)**2."""
    C, L, V0 = 1e-6, 1e-3, 1000.0
    R = math.sqrt(L / (C / 2)) / Q
    els = [Capacitor("C1", "a", "0", C, V0), Switch("S1", "a", "b", SwitchModel("SW", R / 2, 1e-12), True),
           Inductor("L1", "b", "c", L, R / 2), Capacitor("C2", "c", "0", C)]
    stop = threshold("zero", "S1", "i(L1)", 0.0, rising=False, turn_on=False, initial_on=True)
    tr = simulate(Circuit(els, (stop,)), 1e-3, rtol=1e-9, stop_when=lambda x: x.target == "after")
    zeta = 1.0 / (2.0 * Q)
    delta = math.pi * zeta / math.sqrt(1.0 - zeta**2)
    closed = ((1.0 + math.exp(-delta)) / 2.0) ** 2
    ratio = tr["v_C(C2)"][-1] ** 2 / V0**2
    assert closed == pytest.approx(expected, abs=5e-5)
    assert ratio == pytest.approx(closed, abs=1e-4)
    # it stopped at the current zero: half a damped period
    assert tr.t[-1] == pytest.approx(math.pi / math.sqrt(2.0 / (L * C) - (R / (2 * L)) ** 2), rel=1e-6)


def _rc(drive, R=1e3, C=1e-6):
    return Circuit([VoltageSource("V1", "s", "0", drive), Resistor("R1", "s", "c", R), Capacitor("C1", "c", "0", C)])


def test_step_charge_through_a_resistor_loses_half_the_energy():
    R, C, V = 1e3, 1e-6, 100.0
    tr = simulate(_rc(dc(V), R, C), 30 * R * C, rtol=1e-9)
    led = tr.ledger()
    stored = 0.5 * C * V**2
    assert led.delivered["V1"] == pytest.approx(C * V**2, rel=1e-6)
    assert led.dissipated["R1"] == pytest.approx(stored, rel=1e-6)
    assert led.stored_final["C1"] == pytest.approx(stored, rel=1e-6)


@pytest.mark.parametrize("x", [0.2, 1.0, 5.0])
def test_linear_ramp_charge_loss(x):
    """A ramp of duration T = RC/x to V through R into C dissipates C V**2 (x - x**2 (1 - exp(-1/x)))."""
    R, C, V = 1e3, 1e-6, 100.0
    T = R * C / x
    tr = simulate(_rc(Drive(waveform="ramp", amplitude_V=V, rise_s=T), R, C), T + 40 * R * C, rtol=1e-9)
    closed = C * V**2 * (x - x**2 * (1.0 - math.exp(-1.0 / x)))
    assert tr.ledger().dissipated["R1"] == pytest.approx(closed, rel=1e-5)


def test_charging_in_equal_steps_loses_one_nth():
    """N settled steps of V/N dissipate (1/N) C V**2 / 2. Each stair is a ramp of rise_s = RC/x, so the exact
    loss is N C (V/N)**2 (x - x**2 (1 - exp(-1/x))), which tends to that limit (1/(6x) relative below it)."""
    R, C, V, N = 1e3, 1e-6, 100.0, 5
    x = 1e4
    d = Drive(waveform="staircase", step_V=V / N, steps=N, step_duration_s=30 * R * C, rise_s=R * C / x)
    tr = simulate(_rc(d, R, C), N * 30 * R * C, rtol=1e-9)
    loss = tr.ledger().dissipated["R1"]
    assert loss == pytest.approx(N * C * (V / N) ** 2 * (x - x**2 * (1.0 - math.exp(-1.0 / x))), rel=1e-5)
    assert loss == pytest.approx(0.5 * C * V**2 / N, rel=1e-4)
    assert tr.stats["restarts"] >= 2 * N - 1  # every corner of the staircase restarted IDA


# -- the ledger across switching events (MODEL.md section 9) -------------------------------------------------
def test_ledger_closes_across_hundreds_of_switching_events_and_shrinks_with_the_tolerance():
    """The bidirectional buck-boost charges a 1 nF stand-in to ~2 kV and returns the charge: every joule
    drawn from the storage capacitor is stored or dissipated in a named element."""
    dea = FixedCapacitor(1e-9, 1e3)
    residual = {}
    for rtol in (1e-6, 1e-8):
        tr = simulate(BuckBoost().circuit(), 0.02, actuator=dea, rtol=rtol)
        led = tr.ledger()
        assert tr.stats["transitions"] > 500
        throughput = led.total_dissipated + 0.5 * 1e-9 * np.max(tr["v_C(XDEA)"]) ** 2
        residual[rtol] = abs(led.residual) / throughput
        assert all(v >= 0.0 for v in led.dissipated.values())  # nothing dissipates negative energy
    assert residual[1e-8] < 1e-4
    assert residual[1e-8] < 0.1 * residual[1e-6]
