"""A transient of a circuit alone (the actuator replaced by a fixed capacitor model), integrated by IDA
through scikit-sundae, restarted at every switching instant and source breakpoint (MODEL.md sections 7, 9).

Between two switching instants the DAE is smooth: IDA integrates it with the analytic Newton matrix and the
controllers' guards as root functions. At a root (or a timer's ``tstop``) the controllers take their
transitions, the switch vector changes, the algebraic unknowns are solved anew for the unchanged
differential states (capacitor voltages, inductor currents, energies: :meth:`Assembly.consistent`) and IDA
restarts from those consistent values. Each element's energy is a quadrature in the DAE, so the ledger
(energy from each source = change of stored energy + every dissipation) closes to the integration tolerance
across any number of switching events.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from sksundae.ida import IDA

from ..blocks.drive import NextBreakpoint
from ..errors import SceneError, SolverError
from . import mna
from .controllers import Condition, ControllerRuntime, Guard, State, StateMachine, Transition, comparator
from .elements import ActuatorPort, Capacitor, Circuit, CurrentSource, Diode, Inductor, Resistor, Switch, VoltageSource
from .mna import Assembly, FixedCapacitor


def implied_controllers(circuit: Circuit) -> list:
    """The machines that elements imply: the comparator of each SPICE S/W switch that its own control voltage or
    current drives, and the knee of each switched diode (on when its voltage rises through ``V_f``, off when
    its current falls through zero)."""
    out = []
    for el in circuit.elements:
        if isinstance(el, Switch) and el.control:
            sig = f"v({el.control[1]},{el.control[2]})" if el.control[0] == "v" else f"i({el.control[1]})"
            out.append(comparator(el.name, el.name, sig, el.model.threshold, el.model.hysteresis, el.initial_on))
        elif isinstance(el, Diode) and el.model.switched:
            v, i = f"v({el.a},{el.b})", f"i({el.name})"
            off = State("off", (), (Guard("on", when=(Condition(v, True, el.model.forward_V),)),
                                    Guard("on", v, True, el.model.forward_V)))
            on = State("on", (el.name,), (Guard("off", when=(Condition(i, False, 0.0),)), Guard("off", i, False, 0.0)))
            out.append(StateMachine(el.name, (el.name,), (off, on), "off"))
    return out


@dataclass
class Ledger:
    """Energies over a run [J] (MODEL.md section 9).

    ``delivered``: by each source (negative: it absorbed energy); ``dissipated``: in each resistor, switch,
    diode, winding and the actuator stand-in's feed resistance; ``stored_initial`` / ``stored_final``: in each
    capacitor, the stand-in and each coupled inductor group. ``residual`` = delivered - change of stored -
    dissipated: zero up to the integration error."""

    delivered: dict[str, float]
    dissipated: dict[str, float]
    stored_initial: dict[str, float]
    stored_final: dict[str, float]

    @property
    def total_delivered(self) -> float:
        return float(sum(self.delivered.values()))

    @property
    def total_dissipated(self) -> float:
        return float(sum(self.dissipated.values()))

    @property
    def stored_change(self) -> float:
        return float(sum(self.stored_final.values()) - sum(self.stored_initial.values()))

    @property
    def residual(self) -> float:
        return self.total_delivered - self.stored_change - self.total_dissipated

    def to_dict(self) -> dict:
        return {"delivered_J": self.delivered, "dissipated_J": self.dissipated,
                "stored_initial_J": self.stored_initial, "stored_final_J": self.stored_final,
                "residual_J": self.residual}


@dataclass
class Transient:
    """Waveforms of a run: ``t`` [s] at IDA's steps (or the requested output times) and at both sides of each
    switching instant; ``y`` the states (``names``, ``units``); ``sw`` the switch vector of each sample."""

    t: np.ndarray
    y: np.ndarray
    sw: np.ndarray
    assembly: Assembly
    transitions: list[Transition]
    switch_log: dict
    stats: dict = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return self.assembly.layout.names

    @property
    def units(self) -> list[str]:
        return self.assembly.layout.units

    def __getitem__(self, spec: str) -> np.ndarray:
        """A signal ``"v(node)"``, ``"v(a,b)"``, ``"i(ELEMENT)"`` or a state by its layout name."""
        if spec in self.names and not spec.startswith(("v(", "i(")):
            return self.y[:, self.names.index(spec)]
        fn = self.assembly.signal_function(spec)
        return np.array([fn(t, y, sw) for t, y, sw in zip(self.t, self.y, self.sw)])

    def ledger(self, start: int = 0, stop: int = -1) -> Ledger:
        """The energy ledger between samples ``start`` and ``stop`` (default: the whole run)."""
        asm = self.assembly
        y0, y1 = self.y[start], self.y[stop]
        delivered, dissipated = {}, {}
        for el in asm.elements:
            q = asm.energy_index.get(el.name)
            if q is None:
                continue
            e = float(y1[q] - y0[q])
            (delivered if isinstance(el, (VoltageSource, CurrentSource)) else dissipated)[el.name] = e
        return Ledger(delivered, dissipated, asm.stored_energy(y0), asm.stored_energy(y1))

    def switching_times(self, switch: str) -> list[tuple[float, bool]]:
        """``[(time_s, on), ...]`` of one switch: its state at t = 0 and every change."""
        return self.switch_log.get(switch.upper(), [])


@dataclass(frozen=True)
class CycleEnergies:
    """One actuation cycle split at the load's peak stored energy (the start of the discharge) [J]:
    ``drawn`` from the source until then, ``stored`` in the load at the peak, ``returned`` to the source
    after it (a voltage source's negative delivery, or a storage capacitor's gain)."""

    drawn_J: float
    stored_J: float
    returned_J: float
    peak_time_s: float

    @property
    def charging_efficiency(self) -> float:
        return self.stored_J / self.drawn_J

    @property
    def recovery_efficiency(self) -> float:
        return self.returned_J / self.stored_J

    @property
    def round_trip_efficiency(self) -> float:
        return self.returned_J / self.drawn_J


def actuation_cycle(tr: "Transient", source: str, load: str = "XDEA") -> CycleEnergies:
    """The :class:`CycleEnergies` of a run that charges ``load`` (a capacitor or the actuator stand-in) from
    ``source`` (a source element, or a storage capacitor) and discharges it back."""
    asm = tr.assembly
    stored = np.array([asm.stored_energy(y)[load] for y in tr.y])
    k = int(np.argmax(stored))
    before, after = tr.ledger(0, k), tr.ledger(k, -1)
    if source in before.delivered:
        drawn, returned = before.delivered[source], -after.delivered[source]
    elif source in before.stored_initial:
        drawn = before.stored_initial[source] - before.stored_final[source]
        returned = after.stored_final[source] - after.stored_initial[source]
    else:
        raise SceneError("source", source, "a source or storage capacitor of the circuit: "
                         + ", ".join([*before.delivered, *before.stored_initial]))
    return CycleEnergies(float(drawn), float(stored[k]), float(returned), float(tr.t[k]))


@dataclass(frozen=True)
class Scales:
    """Magnitudes that set IDA's absolute tolerances (``atol = rtol * scale`` per unit) [V, A, J]."""

    voltage_V: float
    current_A: float
    energy_J: float

    @classmethod
    def estimate(cls, circuit: Circuit, actuator: FixedCapacitor | None, t_end: float) -> "Scales":
        """From the circuit: the largest source, initial or reference voltage; the current of that voltage across
        the smallest resistor or characteristic impedance sqrt(L/C); the energy of the capacitors at it."""
        from ..blocks.drive import Waveform

        V = 1.0
        C_sum, L_min, R_min = 0.0, math.inf, math.inf
        for el in circuit.elements:
            if isinstance(el, (VoltageSource, CurrentSource)):
                if isinstance(el, VoltageSource):
                    V = max(V, Waveform(el.drive).peak_abs_V(t_end))
            elif isinstance(el, Capacitor):
                V, C_sum = max(V, abs(el.initial_V)), C_sum + el.capacitance_F
            elif isinstance(el, Inductor):
                L_min = min(L_min, el.inductance_H)
            elif isinstance(el, Resistor):
                R_min = min(R_min, el.resistance_ohm)
        for c in circuit.controllers:  # the voltage a controller makes the circuit follow
            if getattr(c, "reference", None) is not None:
                V = max(V, Waveform(c.reference).peak_abs_V(t_end))
        if actuator is not None:
            V, C_sum = max(V, abs(actuator.initial_V)), C_sum + actuator.capacitance_F
        Z = [R_min] if math.isfinite(R_min) else []
        if math.isfinite(L_min) and C_sum > 0.0:
            Z.append(math.sqrt(L_min / C_sum))
        I = V / min(Z) if Z else 1.0
        E = 0.5 * C_sum * V * V if C_sum > 0 else 1e-9
        return cls(V, I, E)


def simulate(circuit: Circuit, t_end_s: float, actuator: FixedCapacitor | None = None, rtol: float = 1e-6,
             scales: Scales | None = None, output_times: np.ndarray | None = None, max_step_s: float = 0.0,
             max_transitions: int = 1_000_000, stop_when=None) -> Transient:
    """Integrate ``circuit`` (alone) from t = 0 to ``t_end_s``.

    Parameters
    ----------
    circuit : Circuit
        Elements and controllers; S/W switches with control nodes get their comparators.
    t_end_s : float
        End time [s].
    actuator : FixedCapacitor or None
        The actuator's stand-in; required when the circuit has an actuator port.
    rtol : float
        IDA's relative tolerance; absolute tolerances are ``rtol * scales`` per unit.
    scales : Scales or None
        Voltage, current and energy magnitudes (default :meth:`Scales.estimate`).
    output_times : array or None
        Times [s] at which IDA interpolates the solution (plus both sides of every switching instant);
        None: every internal step.
    max_step_s : float
        Largest step [s] (0: unbounded).
    max_transitions : int
        A run with more controller transitions fails (a chattering controller).
    stop_when : callable or None
        ``stop_when(transition) -> bool``: end the run after that transition (e.g. the first current zero).

    Returns
    -------
    Transient
    """
    if not (t_end_s > 0.0 and math.isfinite(t_end_s)):
        raise SceneError("circuit.t_end_s", t_end_s, "0 < value < inf [s]")
    if any(isinstance(el, ActuatorPort) for el in circuit.elements) and actuator is None:
        raise SceneError("actuator", None, "a FixedCapacitor model of the actuator for a circuit simulated alone")
    asm = Assembly(circuit, actuator)
    rt = ControllerRuntime(list(circuit.controllers) + implied_controllers(circuit), asm)
    sc = scales or Scales.estimate(circuit, actuator, t_end_s)
    per_unit = {"V": sc.voltage_V, "A": sc.current_A, "J": sc.energy_J}
    atol = np.array([rtol * per_unit[u] for u in asm.layout.units])
    mass, sw = asm.mass, rt.sw
    E, par, gmem, gam, nrows, prow, pcol = (asm.E, asm.par, asm.gmem, asm.gamma_flat, asm.node_rows,
                                            asm.pat_rows, asm.pat_cols)
    vals = np.zeros(len(prow))
    source_values = asm.source_values

    # each segment between restarts runs in local time tau = t - t0 (seg[0] = t0): IDA's first step after a
    # restart can be far below the resolution of the absolute time (a 1 ns edge at t = 0.09 s)
    seg = [0.0]

    def resfn(tau, y, yp, res):
        mna.residual(y, yp, source_values(seg[0] + tau), sw, E, par, gmem, gam, nrows, mass, res)

    def jacfn(tau, y, yp, res, cj, JJ):
        mna.newton_matrix(y, source_values(seg[0] + tau), sw, E, par, gmem, gam, prow, pcol, mass, cj, vals, JJ)

    options = dict(rtol=rtol, atol=atol, jacfn=jacfn, algebraic_idx=asm.algebraic_idx or None,
                   max_num_steps=200000, max_step=max_step_s)
    if rt.n_slots:
        def eventsfn(tau, y, yp, ev):
            rt.roots(seg[0] + tau, y, ev)

        eventsfn.terminal = [False] * rt.n_slots
        eventsfn.direction = [1] * rt.n_slots
        options.update(eventsfn=eventsfn, num_events=rt.n_slots)
    solver = IDA(resfn, **options)

    wall0 = time.perf_counter()
    rt.start(0.0)
    y = _settled(asm, rt, 0.0, asm.initial_state())
    yp = asm.derivative(0.0, y, sw)
    ts, ys, sws = [0.0], [y.copy()], [sw.copy()]
    outs = None if output_times is None else np.asarray(output_times, float)
    j_out = 0 if outs is None else int(np.searchsorted(outs, 0.0, side="right"))
    edges = NextBreakpoint(asm.iter_breakpoints(t_end_s), t_end_s)
    t, stopped = 0.0, False
    stats = {"steps": 0, "restarts": 0, "residual_evaluations": 0, "jacobian_evaluations": 0}
    while t < t_end_s and not stopped:
        t_stop = min(edges.after(t * (1.0 + 1e-12)), rt.deadline(), t_end_s)
        seg[0] = t0 = t
        tau_stop = t_stop - t0
        solver.init_step(0.0, y, yp)
        n_before, changed = len(rt.log), False
        while True:
            res = solver.step(tau_stop, method="onestep", tstop=tau_stop)
            if not res.success:
                raise _failure(asm, res, t0 + float(res.t), y)
            t_new = t_stop if float(res.t) >= tau_stop else t0 + float(res.t)
            if outs is not None:  # IDA's own interpolation inside the step just taken
                while j_out < len(outs) and outs[j_out] <= t_new:
                    o = solver.step(float(outs[j_out]) - t0, method="normal", tstop=tau_stop)
                    ts.append(float(outs[j_out])), ys.append(o.y.copy()), sws.append(sw.copy())
                    j_out += 1
            stats["steps"] += t_new > t
            t, y = t_new, res.y.copy()
            if outs is None:
                ts.append(t), ys.append(y.copy()), sws.append(sw.copy())
            if res.status == 2:
                fired = res.i_events[-1]
                for lst in (eventsfn._i, eventsfn._t, eventsfn._y, eventsfn._yp):
                    lst.clear()  # scikit-sundae keeps every root ever found: keep it O(1) per event
                if rt.on_roots(t, y, fired):
                    changed = True
                    break
                continue
            if t >= t_stop:
                break
        stats["residual_evaluations"] += res.nfev
        stats["jacobian_evaluations"] += res.njev
        if t >= rt.deadline() * (1.0 - 1e-12):
            changed = rt.on_time(t, y, 1e-12 * t) or changed
        new = rt.log[n_before:]
        if len(rt.log) > max_transitions:
            raise SolverError(f"more than {max_transitions} controller transitions", t, {},
                              "a chattering controller: widen its hysteresis band or check its guards")
        if stop_when is not None and any(stop_when(tr) for tr in new):
            stopped = True
        if t < t_end_s or changed:
            y = _settled(asm, rt, t, y)
            yp = asm.derivative(t, y, sw)
            stats["restarts"] += 1
            if changed and outs is None:
                ts.append(t), ys.append(y.copy()), sws.append(sw.copy())
    stats.update(transitions=len(rt.log), wall_time_s=time.perf_counter() - wall0)
    Y = np.array(ys)
    if not np.all(np.isfinite(Y)):
        bad = int(np.argmax(~np.all(np.isfinite(Y), axis=1)))
        raise SolverError("the circuit's solution became non-finite", float(ts[bad]), {},
                          "a switch opened an inductor without a path for its current")
    return Transient(np.array(ts), Y, np.array(sws), asm, list(rt.log), rt.switch_log(), stats)


def _settled(asm: Assembly, rt: ControllerRuntime, t: float, y: np.ndarray) -> np.ndarray:
    """Consistent algebraic unknowns for the current switches, then the immediate guards that hold on them
    (a diode that the new switch states reverse-bias turns off), until no machine moves."""
    for _ in range(4 * ControllerRuntime.MAX_CHAIN):
        y = asm.consistent(t, y, rt.sw)
        if not rt.settle(t, y):
            return y
    raise SolverError("the controllers do not settle at a switching instant", t, rt.states(),
                      "two machines undo each other's transitions: check their guards")


def _failure(asm: Assembly, res, t: float, y: np.ndarray) -> SolverError:
    big = int(np.argmax(np.abs(y)))
    return SolverError(f"IDA failed on the circuit: {res.message} (status {res.status})", float(t),
                       {asm.layout.names[big]: float(y[big])},
                       "loosen rtol or the scales, smooth a diode (smoothing_V), or check that every inductor "
                       "keeps a path for its current when a switch opens")
