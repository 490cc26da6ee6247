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
from dynsim.circuit.standalone import simulate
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


# -- compiled stamps against the Python reference -------------------------------------------------------------
DROP = DiodeModel("DDROP", "drop", 0.7, 0.5, 1e-6, 0.05)
SWITCHED = DiodeModel("DSW", "drop", 0.7, 0.5, 1e-6, 0.0)
EXP_RS = DiodeModel("DEXPRS", "exp", saturation_current_A=1e-12, emission_coefficient=2.0, series_resistance_ohm=3.0)
EXP = DiodeModel("DEXP", "exp", saturation_current_A=1e-12, emission_coefficient=2.0)


def zoo() -> Circuit:
    """Every element kind once (a three-winding coupled group, both diode forms, both port modes)."""
    return Circuit([
        VoltageSource("V1", "n1", "0", Drive(waveform="sine", bias_V=2.0, amplitude_V=3.0, frequency_Hz=1e3)),
        Resistor("R1", "n1", "n2", 10.0), Capacitor("C1", "n2", "n3", 1e-6, 1.0), Resistor("R2", "n3", "0", 50.0),
        Inductor("L1", "n2", "n4", 1e-3, 0.5), Inductor("L2", "n5", "0", 2e-3, 0.2), Inductor("L3", "n4", "n5", 3e-3),
        Coupling("K1", "L1", "L2", 0.6), Coupling("K2", "L2", "L3", -0.3),
        CurrentSource("I1", "0", "n4", Drive(waveform="ramp", amplitude_V=1.0, rise_s=1e-3)),
        Diode("D1", "n4", "n6", DROP), Diode("D2", "n6", "0", SWITCHED), Diode("D3", "n5", "n6", EXP_RS),
        Diode("D4", "n3", "n6", EXP), Switch("S1", "n6", "n7", SwitchModel("SWM", 0.2, 1e-7)),
        Resistor("R3", "n7", "0", 100.0), ActuatorPort("XDEA", "n7", "0")])


@pytest.mark.parametrize("actuator", [FixedCapacitor(2e-9, 500.0), None], ids=["stand-in", "external port"])
def test_compiled_stamps_equal_the_python_reference_for_every_element_kind(actuator):
    asm = Assembly(zoo(), actuator)
    kinds = {KIND_NAMES[k] for k in asm.E[:, 0]}
    assert kinds == set(KIND_NAMES)  # a new element kind must join the zoo
    rng = np.random.default_rng(7)
    ledger = list(asm.energy_index.values())
    for _ in range(20):
        y = rng.standard_normal(asm.n) * rng.choice([0.01, 1.0, 30.0])
        sw = rng.integers(0, 2, len(asm.elements)).astype(float)
        t = rng.uniform(0, 2e-3)
        f, f_ref = asm.rhs(t, y, sw), asm.reference_rows(t, y, sw)
        assert np.allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(f_ref)))
        J, J_ref = asm.jacobian_dense(t, y, sw), asm.reference_jacobian(t, y, sw)
        assert np.allclose(J, J_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(J_ref)))
        # and the reference Jacobian is the derivative of the reference rows (energy rows excepted)
        J_fd = np.empty_like(J_ref)
        for j in range(asm.n):
            h = 1e-6 * max(1.0, abs(y[j]))
            yp, ym = y.copy(), y.copy()
            yp[j] += h
            ym[j] -= h
            J_fd[:, j] = (asm.reference_rows(t, yp, sw) - asm.reference_rows(t, ym, sw)) / (2 * h)
        rows = np.setdiff1d(np.arange(asm.n), ledger)
        assert np.allclose(J_ref[rows], J_fd[rows], rtol=1e-5, atol=1e-6 * np.max(np.abs(J_ref)))


def test_kirchhoff_and_the_coupled_inductance_matrix():
    """KCL rows are current balances (a 2 A source into 5 ohm), and the coupled group's rates solve
    L di/dt = v - R i with L_12 = k sqrt(L1 L2)."""
    c = Circuit([CurrentSource("I1", "0", "a", dc(2.0)), Resistor("R1", "a", "0", 5.0),
                 VoltageSource("V1", "p", "0", dc(3.0)), Inductor("L1", "p", "0", 1e-3, 0.5, 1.0),
                 VoltageSource("V2", "q", "0", dc(-1.0)), Inductor("L2", "q", "0", 4e-3, 0.0, -2.0),
                 Coupling("K1", "L1", "L2", 0.5)])
    asm = Assembly(c)
    y = asm.consistent(0.0, asm.initial_state(), np.zeros(len(asm.elements)))
    assert y[asm.node_index["a"]] == pytest.approx(10.0)
    rate = asm.rhs(0.0, y, np.zeros(len(asm.elements)))
    L = np.array([[1e-3, 0.5 * math.sqrt(4e-6)], [0.5 * math.sqrt(4e-6), 4e-3]])
    expected = np.linalg.solve(L, [3.0 - 0.5 * 1.0, -1.0])
    got = [rate[asm.state_index["L1"]], rate[asm.state_index["L2"]]]
    assert got == pytest.approx(expected, rel=1e-12)
    assert asm.stored_energy(y)["L1+L2"] == pytest.approx(0.5 * np.array([1.0, -2.0]) @ L @ [1.0, -2.0])


def test_index_two_topologies_are_rejected_with_the_elements_named():
    with pytest.raises(SceneError, match="loop of capacitors and voltage sources"):
        Assembly(Circuit([VoltageSource("V1", "a", "0", dc(1.0)), Capacitor("C1", "a", "0", 1e-6)]))
    with pytest.raises(SceneError, match="cutset") as err:
        Assembly(Circuit([CurrentSource("I1", "0", "a", dc(1.0)), Inductor("L1", "a", "b", 1e-3),
                          Resistor("R1", "b", "0", 1.0)]))
    assert "I1" in str(err.value) and "L1" in str(err.value)
    with pytest.raises(SceneError, match="float"):
        Assembly(Circuit([VoltageSource("V1", "a", "0", dc(1.0)), Resistor("R1", "a", "0", 1.0),
                          Resistor("R2", "x", "y", 1.0)]))
    with pytest.raises(SceneError, match="coupling"):
        Coupling("K1", "L1", "L2", 1.0)


# -- controllers ------------------------------------------------------------------------------------------------
def _switched_rc(machine, extra=()):
    sm = SwitchModel("SWM", 1.0, 1e-9)
    return Circuit([VoltageSource("V1", "s", "0", dc(10.0)), Switch("S1", "s", "c", sm),
                    Resistor("R1", "c", "o", 100.0), Capacitor("C1", "o", "0", 1e-6), Switch("S2", "o", "0", sm),
                    *extra], (machine,))


def test_clock_switches_at_its_period_and_every_restart_is_consistent():
    T, duty = 1e-3, 0.3
    tr = simulate(_switched_rc(clock("clk", ("S1",), T, duty, switches_low=("S2",))), 5.5 * T, rtol=1e-8)
    times = [t for t, _ in tr.switching_times("S1")]
    expected = [0.0] + [x for k in range(6) for x in (k * T + duty * T, (k + 1) * T) if x < 5.5 * T]
    assert times == pytest.approx(expected, abs=1e-15)
    asm = tr.assembly
    for k in np.nonzero(np.diff(tr.t) == 0.0)[0]:  # the samples after each switching instant
        f = asm.rhs(tr.t[k + 1], tr.y[k + 1], tr.sw[k + 1])
        assert np.max(np.abs(f[asm.algebraic_idx])) < 1e-12
        diff = [i for i, d in enumerate(asm.layout.differential) if d]
        assert np.array_equal(tr.y[k, diff], tr.y[k + 1, diff])  # states carried over unchanged


def test_spice_switches_follow_their_control_with_hysteresis():
    """S: on above VT + VH, off below VT - VH (ngspice's semantics); the control is a triangle 0-5-0 V."""
    text = """
    VC ctl 0 PWL(0 0 1m 5 2m 0)
    RC ctl 0 1k
    V1 s 0 DC 10
    S1 s o ctl 0 SWC
    R1 o 0 1k
    .model SWC SW(RON=1 ROFF=1e9 VT=2.5 VH=0.5)
    """
    tr = simulate(parse_netlist(text), 2e-3, rtol=1e-9)
    (t0, on0), (t1, on1), (t2, on2) = tr.switching_times("S1")
    assert (on0, on1, on2) == (False, True, False)
    assert t1 == pytest.approx(0.6e-3, rel=1e-9) and t2 == pytest.approx(2e-3 - 0.4e-3, rel=1e-9)


def test_switched_diode_turns_off_at_its_current_zero():
    """A half-wave rectifier: the diode conducts while the sine exceeds V_f and stops at its current zero."""
    c = Circuit([VoltageSource("V1", "a", "0", Drive(waveform="sine", amplitude_V=10.0, frequency_Hz=50.0)),
                 Diode("D1", "a", "b", SWITCHED), Resistor("R1", "b", "0", 100.0)])
    tr = simulate(c, 0.03, rtol=1e-9)
    times = [t for t, on in tr.switching_times("D1")]
    w, Vf, Ron, Goff, R = 2 * math.pi * 50.0, 0.7, 0.5, 1e-6, 100.0
    # on: the diode's own voltage (the source minus the divider G_off R) reaches V_f on the rising sine;
    # off: its current (G_off v + (v - V_f)/R_on, with nothing across R) reaches zero on the falling sine
    on_at = math.asin(Vf * (1.0 + Goff * R) / 10.0) / w
    off_at = math.pi / w - math.asin(Vf / (1.0 + Goff * Ron) / 10.0) / w
    assert times[1] == pytest.approx(on_at, rel=1e-9)
    assert times[2] == pytest.approx(off_at, rel=1e-9)
    assert len(times) == 5  # on and off in each of the two positive half periods (plus t = 0)


# -- netlists -----------------------------------------------------------------------------------------------------
NETLIST = """* every supported line
.title zoo
VIN in 0 DC 2.5k
V2 p 0 PULSE(0 5 1u 10n 10n 2u 5u)
V3 s 0 DC 0 AC 1 SIN(1 2 1k)
I1 0 q PWL(0 0 1m 2m 2m 0) ; a triangle
R1 in st 1k
CST st 0 100n IC=2.5k
S1 st x SWM
D1 x st DF
S2 x 0 SWM ON
D2 0 x DX
L1 x tab 10mH RSER=2.5
+ IC=1m
L2 a 0 1m
R2 a 0 1meg
K1 L1 L2 0.5
XDEA tab 0 dea
SC q 0 p 0 SWC
R3 q 0 1k
WW s 0 V2 WM
.model SWM SW(RON=0.5 ROFF=1g)
.model SWC SW(RON=1 ROFF=1e12 VT=2.5 VH=0.1)
.model WM CSW(RON=1 ROFF=1e9 IT=1m IH=0)
.model DF D(VF=0.8 RON=0.2 GOFF=1n VSMOOTH=10m)
.model DX D(IS=1e-14 N=1.5 RS=0.1)
.end
"""


def test_netlist_round_trip():
    first = parse_netlist(NETLIST)
    text = format_netlist(first)
    second = parse_netlist(text)
    assert second.elements == first.elements and second.title == "zoo"
    assert format_netlist(second) == text
    L1 = first.element("L1")
    assert (L1.inductance_H, L1.winding_resistance_ohm, L1.initial_A) == (10e-3, 2.5, 1e-3)
    assert first.element("V2").drive.duty == pytest.approx((10e-9 + 2e-6) / 5e-6)
    assert first.element("SC").control == ("v", "p", "0") and first.element("WW").control == ("i", "V2")


@pytest.mark.parametrize("x", [1e-9, 2.2e-6, 2500.0, 0.0047, 1.0 / 3.0, 6.02e23, -15e3, 1.5e-12, 1e-20])
def test_values_print_and_read_back_exactly(x):
    assert parse_value(format_value(x)) == x


def test_spice_suffixes_are_case_insensitive_and_units_ignored():
    assert [parse_value(s) for s in ("1M", "1meg", "10uF", "1kOhm", "2.2n", "5")] == [1e-3, 1e6, 1e-5, 1e3, 2.2e-9, 5.0]


@pytest.mark.parametrize("line, fragment", [
    (".tran 1u 1m", "unsupported card .tran"),
    ("Q1 c b e QMOD", "unsupported element letter Q"),
    ("X1 a b opamp", "the actuator is the only subcircuit"),
    ("D1 a 0 NOPE", "unknown model"),
    ("V1 a 0 PULSE(0 1 0 1n 2n 1u 2u)", "tr = tf"),
    ("V1 a 0 SIN(0 1 1k 1m)", "delay, damping and phase 0"),
    ("R1 a 0 1x5", "not a number"),
])
def test_unsupported_lines_are_rejected_naming_the_line(line, fragment):
    text = f"R9 a 0 1k\nV9 a 0 DC 1\n{line}\n"
    with pytest.raises(SceneError) as err:
        parse_netlist(text)
    assert err.value.key == "circuit.netlist line 3" and err.value.value == line
    assert fragment in str(err.value)


def test_bad_model_parameter_names_the_line():
    with pytest.raises(SceneError, match=r"line 2.*unsupported parameter BV"):
        parse_netlist("D1 a 0 DM\n.model DM D(IS=1e-14 BV=100)\nR1 a 0 1\n")


def test_pyspice_circuit_imports_as_the_same_elements():
    from PySpice.Spice.Netlist import Circuit as PyCircuit
    from PySpice.Unit import u_H, u_kOhm, u_nF, u_ns, u_us, u_V

    c = PyCircuit("pyspice")
    c.V("1", "sup", c.gnd, 10 @ u_V)
    c.R("1", "sup", "out", 1 @ u_kOhm)
    c.C("1", "out", c.gnd, 100 @ u_nF)
    c.L("1", "out", "x", 1e-3 @ u_H)
    c.L("2", "x", c.gnd, 2e-3 @ u_H)
    c.CoupledInductor("1", "L1", "L2", 0.9)
    c.model("DM", "D", IS=1e-14, N=1, RS=0.1)
    c.D("1", "x", "out", model="DM")
    c.PulseVoltageSource("2", "p", c.gnd, initial_value=0 @ u_V, pulsed_value=5 @ u_V, pulse_width=1 @ u_us,
                         period=2 @ u_us, rise_time=1 @ u_ns, fall_time=1 @ u_ns)
    c.SinusoidalVoltageSource("3", "s", c.gnd, amplitude=1 @ u_V, frequency=1e3)
    c.PieceWiseLinearVoltageSource("4", "w", c.gnd, values=[(0, 0), (1e-3, 5)])
    c.X("DEA", "dea", "out", c.gnd)
    text = """V1 sup 0 10
    R1 sup out 1k
    C1 out 0 100n
    L1 out x 1m
    L2 x 0 2m
    K1 L1 L2 0.9
    D1 x out DM
    V2 p 0 PULSE(0 5 0 1n 1n 1u 2u)
    V3 s 0 SIN(0 1 1k)
    V4 w 0 PWL(0 0 1m 5)
    XDEA out 0 dea
    .model DM D(IS=1e-14 N=1 RS=0.1)
    """
    imported = from_pyspice(c)
    assert imported.elements == parse_netlist(text).elements and imported.title == "pyspice"


@pytest.mark.parametrize("cls", [DissipativeBaseline, BuckBoost, Flyback])
def test_presets_print_as_the_netlist_they_stand_for(cls):
    p = cls()
    circuit = p.circuit()
    assert parse_netlist(p.netlist()).elements == circuit.elements
    assert any(isinstance(el, ActuatorPort) for el in circuit.elements) and circuit.controllers


def test_preset_by_name_with_plain_parameters():
    p = preset("buck_boost", inductance_H=5e-3, reference={"waveform": "sine", "bias_V": 1000.0,
                                                           "amplitude_V": 500.0, "frequency_Hz": 10.0})
    assert p.circuit().element("L1").inductance_H == 5e-3 and p.reference.waveform == "sine"
    with pytest.raises(SceneError, match="driver.inductanse_H"):
        preset("buck_boost", inductanse_H=1.0)
    with pytest.raises(SceneError, match="5 <= value <= 24"):
        preset("flyback", supply_V=48.0)


def test_transformer_data_give_the_coupled_inductances():
    lp, ls, k = transformer("T", ("a", "b"), ("c", "d"), 10.0, 1e-3, 1e-5, 2e-3)
    assert lp.inductance_H == pytest.approx(1.01e-3) and ls.inductance_H == pytest.approx(0.102)
    # mutual inductance n L_m referred to the primary, leakage left over on each side
    assert k.coupling * math.sqrt(lp.inductance_H * ls.inductance_H) == pytest.approx(10.0 * 1e-3)


# -- ngspice ------------------------------------------------------------------------------------------------------
def test_switched_rlc_agrees_with_ngspice_driven_by_the_logged_switching_times():
    """A synchronous buck into an RC load in boundary conduction (S1 on to 0.5 A, S2 on to the current zero);
    ngspice gets S1, S2 as S switches whose gates replay dynsim's switching log."""
    from dynsim.spice.ngspice import run_ngspice

    els, bcm = _bcm_buck()
    c = Circuit(els, (bcm,))
    t_end = 2e-3
    grid = np.linspace(0.0, t_end, 2001)
    tr = simulate(c, t_end, rtol=1e-9, output_times=grid)
    assert tr.stats["transitions"] > 15
    deck = to_ngspice(c, t_end, 10e-9, switch_log=tr.switch_log, options={"reltol": 1e-7, "abstol": 1e-12,
                                                                         "vntol": 1e-9})
    plot = run_ngspice(deck, timeout_s=300).plot("tran")
    t_ng = plot["time"]
    keep = np.diff(tr.t, prepend=-1.0) > 0  # one sample per time (dynsim logs both sides of a switching)
    for name, vec in (("v(out)", "v(out)"), ("i(L1)", "i(l1)")):
        ours = tr[name][keep]
        theirs = np.interp(tr.t[keep], t_ng, plot[vec])
        swing = np.ptp(ours)
        assert np.max(np.abs(ours - theirs)) < 1e-3 * swing, name


@pytest.mark.parametrize("model", [DROP, SWITCHED], ids=["smooth", "switched"])
def test_rectifier_with_each_forward_drop_diode_agrees_with_ngspice(model):
    """A bridge-less half-wave rectifier into RC: ngspice gets the diode as a B source of the same law."""
    from dynsim.spice.ngspice import run_ngspice

    c = Circuit([VoltageSource("V1", "a", "0", Drive(waveform="sine", amplitude_V=10.0, frequency_Hz=1e3)),
                 Diode("D1", "a", "b", model), Resistor("R1", "b", "o", 5.0), Capacitor("C1", "o", "0", 20e-6),
                 Resistor("R2", "o", "0", 200.0)])
    t_end = 3e-3
    grid = np.linspace(0.0, t_end, 601)
    tr = simulate(c, t_end, rtol=1e-9, output_times=grid)
    plot = run_ngspice(to_ngspice(c, t_end, 50e-9, options={"reltol": 1e-7, "abstol": 1e-12, "vntol": 1e-9}),
                       timeout_s=300).plot("tran")
    keep = np.diff(tr.t, prepend=-1.0) > 0
    ours = tr["v(o)"][keep]
    theirs = np.interp(tr.t[keep], plot["time"], plot["v(o)"])
    assert np.max(np.abs(ours - theirs)) < 1e-3 * np.ptp(ours)


# -- presets in a full actuation cycle ------------------------------------------------------------------------------
def _actuation_cycle(p, source):
    """(peak voltage, charging efficiency, recovery efficiency, run) of one reference period on a 1 nF
    stand-in: charging = stored at the peak / drawn until then, recovery = returned after it / stored."""
    from dynsim.circuit.standalone import actuation_cycle

    tr = simulate(p.circuit(), 1.0 / p.reference.frequency_Hz, actuator=FixedCapacitor(1e-9, 100.0), rtol=1e-6)
    e = actuation_cycle(tr, source)
    v = tr["v_C(XDEA)"]
    assert e.stored_J == pytest.approx(0.5e-9 * np.max(v) ** 2, rel=1e-12)
    return np.max(v), e.charging_efficiency, e.recovery_efficiency, tr


def test_buck_boost_recovery_rises_with_the_inductor_quality_factor():
    from dynsim.circuit.presets import trapezoid

    rec = {}
    for R in (1.0, 100.0):
        peak, charging, recovery, tr = _actuation_cycle(
            BuckBoost(winding_resistance_ohm=R, reference=trapezoid(1000.0, 100.0, 2e-3)), "CST")
        assert 1000.0 - 2 * 50.0 < peak < 1000.0 + 50.0  # within the band of the reference's plateau
        assert 0.5 < charging < 1.0 and 0.5 < recovery < 1.0
        assert tr["v_C(XDEA)"][-1] < 0.05 * peak  # the charge came back
        rec[R] = recovery
    assert rec[1.0] > rec[100.0]


def test_flyback_charges_and_returns_the_charge_in_a_physical_band():
    from dynsim.circuit.presets import trapezoid

    peak, charging, recovery, tr = _actuation_cycle(Flyback(reference=trapezoid(1000.0, 100.0, 2e-3)), "VIN")
    assert 1000.0 - 2 * 20.0 < peak < 1000.0 + 20.0
    assert 0.3 < charging < 1.0 and 0.3 < recovery < 1.0
    led = tr.ledger()
    assert abs(led.residual) < 1e-3 * (led.total_dissipated + 0.5e-9 * peak**2)  # at rtol 1e-6
    assert tr.stats["transitions"] > 200


def _bcm_buck():
    sm = SwitchModel("SWM", 0.05, 1e-9)
    on = State("on", ("S1",), (Guard("off", "i(L1)", True, 0.5),))
    off = State("off", ("S2",), (Guard("on", "i(L1)", False, 0.0),))
    els = [VoltageSource("V1", "sup", "0", dc(10.0)), Switch("S1", "sup", "sw", sm), Switch("S2", "sw", "0", sm),
           Inductor("L1", "sw", "out", 1e-3, 1.0), Capacitor("C1", "out", "0", 10e-6), Resistor("R1", "out", "0", 20.0)]
    return els, StateMachine("bcm", ("S1", "S2"), (on, off), "on")


def test_replaying_the_switching_log_reproduces_the_run():
    """Schedules built from the logged instants drive the same circuit to the same waveforms: the log is a
    complete record of the controller (what the ngspice replay relies on)."""
    from dynsim.circuit import schedule

    els, bcm = _bcm_buck()
    grid = np.linspace(0.0, 1e-3, 501)
    live = simulate(Circuit(els, (bcm,)), 1e-3, rtol=1e-9, output_times=grid)
    replay_machines = []
    for name in ("S1", "S2"):
        log = live.switching_times(name)
        replay_machines.append(schedule(f"replay_{name}", name, [t for t, _ in log[1:]], initial_on=log[0][1]))
    replay = simulate(Circuit(els, tuple(replay_machines)), 1e-3, rtol=1e-9, output_times=grid)
    a, b = (np.interp(grid, tr.t, tr["i(L1)"]) for tr in (live, replay))
    assert np.max(np.abs(a - b)) < 1e-6 * np.ptp(a)


def test_hysteresis_follower_keeps_the_voltage_in_its_band():
    """Bang-bang charging and discharging through resistors keeps v within [ref - band, ref] + one step."""
    from dynsim.circuit import hysteresis_follower

    sm = SwitchModel("SWM", 1.0, 1e-12)
    ref = Drive(waveform="sine", bias_V=50.0, amplitude_V=20.0, frequency_Hz=50.0)
    follow = hysteresis_follower("follow", "v(o)", ref, 2.0, charge=("SC",), discharge=("SD",))
    c = Circuit([VoltageSource("V1", "s", "0", dc(100.0)), Switch("SC", "s", "c", sm), Resistor("RC", "c", "o", 100.0),
                 Capacitor("C1", "o", "0", 1e-6), Switch("SD", "o", "d", sm), Resistor("RD", "d", "0", 100.0)],
                (follow,))
    grid = np.linspace(0.0, 0.04, 4001)
    tr = simulate(c, 0.04, rtol=1e-8, output_times=grid)
    settled = tr.t > 5e-3
    err = tr["v(o)"][settled] - np.array([50.0 + 20.0 * math.sin(2 * math.pi * 50.0 * t) for t in tr.t[settled]])
    assert np.max(np.abs(err)) < 2.0 + 0.5  # the band plus the reference's motion within one RC
    assert tr.stats["transitions"] > 50


def test_switch_log_collapses_toggles_at_one_instant():
    """A switch turned off and on again at the same instant keeps one entry: its last state (a log that went
    back in time made ngspice abort with "breakpoint in the past")."""
    from dynsim.circuit.controllers import ControllerRuntime, Transition, clock
    from dynsim.circuit.mna import Assembly

    els = [VoltageSource("V1", "a", "0", dc(1.0)), Switch("S1", "a", "b", SwitchModel("SW", 1.0, 1e-12)),
           Resistor("R1", "b", "0", 1.0)]
    c = Circuit(els, (clock("ck", ("S1",), 1e-3),))
    rt = ControllerRuntime(list(c.controllers), Assembly(c))
    rt.start(0.0)
    rt.log += [Transition(1e-3, "ck", "high", "low"), Transition(1e-3, "ck", "low", "high"),
               Transition(2e-3, "ck", "high", "low")]
    log = rt.switch_log()["S1"]
    assert log == [(0.0, True), (2e-3, False)]
    assert all(b[0] > a[0] for a, b in zip(log, log[1:]))
