"""Controllers: event-driven state machines that set the switches (MODEL.md section 7; DESIGN.md "Circuits,
controllers, breakdown").

A controller is plain data, a :class:`StateMachine`: named states, each with the switches it turns on (the
machine's other switches are off) and guards that leave it. A guard has one trigger:

- a **crossing**: ``signal`` passes ``level + reference_gain * reference(t)`` upwards (``rising``) or
  downwards. It is an IDA root function ``g = +-(signal - level(t))`` with direction +1: edge-triggered,
  so a guard does not fire for a value it already had when its state was entered;
- a **timer**: ``after_s`` of dwell in the state, or an absolute time ``at_s``; the integration stops at that
  time exactly (IDA's ``tstop``);
- **immediate** (neither): checked once when the state is entered, for decisions ("already past the
  reference?").

and optional ``when`` conditions (level checks at the firing instant); the first guard of a state whose
trigger fired and whose conditions hold is taken. Signals are ``"v(node)"``, ``"v(node1,node2)"`` and
``"i(ELEMENT)"`` (the element's current from its first node to its second). Every transition restarts the
integration with consistent initial values (:mod:`dynsim.circuit.standalone`).

The constructors below build the machines the drivers need: :func:`clock`, :func:`schedule` (replays logged
switching times), :func:`threshold` (one switching at a crossing: off at a peak current, on at a current
zero), :func:`comparator` (SPICE's S/W switch), :func:`hysteresis_follower` and :func:`bcm_follower` (a
reference that the actuator voltage follows, in peak-current mode with boundary conduction).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..blocks.drive import Waveform
from ..errors import SceneError
from ..params import check_section
from ..scene import Drive

_SIGNAL = re.compile(r"^\s*([vi])\s*\(\s*([^,()\s]+)\s*(?:,\s*([^,()\s]+)\s*)?\)\s*$", re.IGNORECASE)


def parse_signal(spec: str) -> tuple:
    """``"v(a)"`` -> ``('v', 'a', '0')``, ``"v(a,b)"`` -> ``('v', 'a', 'b')``, ``"i(L1)"`` -> ``('i', 'L1')``."""
    m = _SIGNAL.match(spec) if isinstance(spec, str) else None
    if not m or (m.group(1).lower() == "i" and m.group(3)):
        raise SceneError("circuit.controller.signal", spec, "'v(node)', 'v(node1,node2)' or 'i(ELEMENT)'")
    if m.group(1).lower() == "v":
        a = m.group(2).lower()
        b = (m.group(3) or "0").lower()
        return ("v", "0" if a == "gnd" else a, "0" if b == "gnd" else b)
    return ("i", m.group(2).upper())


@dataclass(frozen=True)
class Condition:
    """``signal >= level(t)`` (``above``) or ``signal <= level(t)``, with ``level(t) = level +
    reference_gain * reference(t)`` [V or A]."""

    signal: str
    above: bool
    level: float = 0.0
    reference_gain: float = 0.0


@dataclass(frozen=True)
class Guard:
    """A way out of a state to ``target`` (see the module docstring for the three triggers)."""

    target: str
    signal: str | None = None
    rising: bool = True
    level: float = 0.0
    reference_gain: float = 0.0
    after_s: float | None = None
    at_s: float | None = None
    when: tuple = ()

    @property
    def trigger(self) -> str:
        if self.signal is not None:
            return "crossing"
        return "timer" if (self.after_s is not None or self.at_s is not None) else "immediate"


@dataclass(frozen=True)
class State:
    """A state: the switches it turns ``on`` (the machine's others are off) and its guards, in priority order."""

    name: str
    on: tuple = ()
    guards: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "on", tuple(x.upper() for x in self.on))
        object.__setattr__(self, "guards", tuple(self.guards))


@dataclass(frozen=True)
class StateMachine:
    """A controller: it owns ``switches`` (each switch belongs to at most one machine) and is in one of its
    ``states``; ``reference`` is the waveform (a :class:`~dynsim.scene.Drive` section) that levels follow."""

    name: str
    switches: tuple
    states: tuple
    initial: str
    reference: Drive | None = None

    def __post_init__(self) -> None:
        key = f"circuit.controller.{self.name}"
        object.__setattr__(self, "switches", tuple(s.upper() for s in self.switches))
        names = [s.name for s in self.states]
        if len(set(names)) != len(names):
            raise SceneError(f"{key}.states", names, "unique state names")
        if self.initial not in names:
            raise SceneError(f"{key}.initial", self.initial, "one of " + ", ".join(names))
        for s in self.states:
            for x in s.on:
                if x not in self.switches:
                    raise SceneError(f"{key}.{s.name}.on", x, "one of the machine's switches " + ", ".join(self.switches))
            for g in s.guards:
                if g.target not in names:
                    raise SceneError(f"{key}.{s.name}.guard.target", g.target, "one of " + ", ".join(names))
                if g.signal is not None and (g.after_s is not None or g.at_s is not None):
                    raise SceneError(f"{key}.{s.name}.guard", g, "one trigger: a signal crossing or a timer")
                if g.after_s is not None and not (g.after_s > 0.0 and math.isfinite(g.after_s)):
                    raise SceneError(f"{key}.{s.name}.guard.after_s", g.after_s, "0 < value < inf [s]")
                for spec in [g.signal] * (g.signal is not None) + [c.signal for c in g.when]:
                    parse_signal(spec)
                if (g.reference_gain or any(c.reference_gain for c in g.when)) and self.reference is None:
                    raise SceneError(f"{key}.reference", None, "a reference waveform (a drive section) for the "
                                     "levels that follow it")
        if self.reference is not None:
            check_section(self.reference, f"{key}.reference")

    def state(self, name: str) -> State:
        return next(s for s in self.states if s.name == name)


# -- constructors ------------------------------------------------------------------------------------------
def clock(name: str, switches_high: tuple, period_s: float, duty: float = 0.5, delay_s: float = 0.0,
          switches_low: tuple = ()) -> StateMachine:
    """``switches_high`` on for ``duty * period_s`` from ``delay_s`` on, then ``switches_low`` on for the rest of
    each period (all off before ``delay_s``)."""
    if not (period_s > 0.0 and 0.0 < duty < 1.0 and delay_s >= 0.0):
        raise SceneError(f"circuit.controller.{name}", (period_s, duty, delay_s),
                         "period_s > 0, 0 < duty < 1, delay_s >= 0")
    high = State("high", tuple(switches_high), (Guard("low", after_s=duty * period_s),))
    low = State("low", tuple(switches_low), (Guard("high", after_s=(1.0 - duty) * period_s),))
    states = [high, low]
    if delay_s > 0.0:
        states.append(State("wait", (), (Guard("high", at_s=delay_s),)))
    return StateMachine(name, tuple(switches_high) + tuple(switches_low), tuple(states),
                        "wait" if delay_s > 0.0 else "high")


def schedule(name: str, switch: str, times_s, initial_on: bool = False) -> StateMachine:
    """Toggle ``switch`` at each of ``times_s`` (increasing): the replay of a logged switching sequence."""
    times = [float(t) for t in times_s]
    if any(b <= a for a, b in zip(times, times[1:])) or any(t <= 0.0 for t in times[:1]):
        raise SceneError(f"circuit.controller.{name}.times_s", times_s, "increasing times > 0 [s]")
    states = []
    for k in range(len(times) + 1):
        on = (initial_on + k) % 2 == 1
        guards = (Guard(f"s{k + 1}", at_s=times[k]),) if k < len(times) else ()
        states.append(State(f"s{k}", (switch,) if on else (), guards))
    return StateMachine(name, (switch,), tuple(states), "s0")


def threshold(name: str, switch: str, signal: str, level: float, rising: bool, turn_on: bool,
              initial_on: bool | None = None) -> StateMachine:
    """Switch ``switch`` on (``turn_on``) or off once, when ``signal`` crosses ``level`` (rising or falling):
    off at a peak current, on at a current zero."""
    start = (not turn_on) if initial_on is None else initial_on
    before = State("before", (switch,) if start else (), (Guard("after", signal, rising, level),))
    after = State("after", (switch,) if turn_on else ())
    return StateMachine(name, (switch,), (before, after), "before")


def comparator(name: str, switch: str, signal: str, threshold: float, hysteresis: float,
               initial_on: bool = False) -> StateMachine:
    """SPICE's S/W switch: on when ``signal`` rises above ``threshold + hysteresis``, off when it falls below
    ``threshold - hysteresis``; the initial state is corrected at t = 0 if the signal is outside the band."""
    up, down = threshold + hysteresis, threshold - hysteresis
    off = State("off", (), (Guard("on", when=(Condition(signal, True, up),)),
                            Guard("on", signal, True, up)))
    on = State("on", (switch,), (Guard("off", when=(Condition(signal, False, down),)),
                                 Guard("off", signal, False, down)))
    return StateMachine(name, (switch,), (off, on), "on" if initial_on else "off")


def hysteresis_follower(name: str, voltage: str, reference: Drive, band_V: float, charge: tuple,
                        discharge: tuple = ()) -> StateMachine:
    """Follow ``reference`` with the voltage ``voltage`` by bang-bang control: ``charge`` switches on below
    ``ref - band_V`` until the voltage reaches ``ref``; ``discharge`` switches on above ``ref + band_V`` until it
    falls to ``ref``."""
    _band(name, band_V)
    idle_guards = [Guard("charge", when=(Condition(voltage, False, -band_V, 1.0),)),
                   Guard("charge", voltage, False, -band_V, 1.0)]
    states = [State("charge", tuple(charge), (Guard("idle", voltage, True, 0.0, 1.0),))]
    if discharge:
        idle_guards += [Guard("discharge", when=(Condition(voltage, True, band_V, 1.0),)),
                        Guard("discharge", voltage, True, band_V, 1.0)]
        states.append(State("discharge", tuple(discharge), (Guard("idle", voltage, False, 0.0, 1.0),)))
    states.append(State("idle", (), tuple(idle_guards)))
    return StateMachine(name, tuple(charge) + tuple(discharge), tuple(states), "idle", reference)


def bcm_follower(name: str, voltage: str, reference: Drive, band_V: float, charge_switch: str,
                 charge_sense: str, charge_peak_A: float, charge_return: str, discharge_switch: str,
                 discharge_sense: str, discharge_peak_A: float, discharge_return: str,
                 charge_rectifier: str | None = None, discharge_rectifier: str | None = None,
                 blanking_s: float = 0.0) -> StateMachine:
    """Follow ``reference`` in peak-current mode with boundary conduction (a bidirectional converter).

    Charging pulse (states ``charge_on``, ``charge_off``): ``charge_switch`` on until ``charge_sense`` reaches
    ``charge_peak_A`` (or the voltage the reference), then off with ``charge_rectifier`` on (synchronous
    rectification; None: a diode rectifies) until ``charge_return`` falls to zero: the energy has left the
    inductor. At that current zero the next pulse starts if the voltage is below ``ref - band_V / 2``, else the
    machine idles. Discharging mirrors it (``discharge_*``; the sense falls to ``-discharge_peak_A``, the
    return rises to zero, the next pulse needs a voltage above ``ref + band_V / 2``). Idle: a pulse starts when
    the voltage leaves ``ref +- band_V``. For a buck-boost all four senses are the inductor current; for a
    flyback the pulses sense one winding and return through the other.

    ``blanking_s`` > 0 ignores the sensed current and the voltage for that long after each turn-on and the
    return current for that long after each turn-off (states ``*_blank``): leading-edge blanking, as real peak-current
    controllers do, because the circuit's capacitances (a flyback's snubbers, reflected) charge with a spike and
    the leakage inductance makes the return current ring through zero before it carries the energy. A
    threshold already passed when a state is entered is taken at once.

    The margin of ``band_V / 2`` for the next pulse prevents a Zeno cascade (an on-phase stops where the
    voltage, with the feed drop of the pulse's own current, reaches the reference). The rectifier switches make
    each current zero a root of a linear trajectory; with a diode alone its turn-off at that zero snaps the
    switch node by the full voltage within ``L G_off`` (picoseconds)."""
    _band(name, band_V)
    for key, val in (("charge_peak_A", charge_peak_A), ("discharge_peak_A", discharge_peak_A)):
        if not (val > 0.0 and math.isfinite(val)):
            raise SceneError(f"circuit.controller.{name}.{key}", val, "0 < value < inf [A]")
    if not (blanking_s >= 0.0 and math.isfinite(blanking_s)):
        raise SceneError(f"circuit.controller.{name}.blanking_s", blanking_s, "0 <= value < inf [s]")
    blank = blanking_s > 0.0

    def phase(p: str, switch: str, sense: str, peak: float, rising: bool, ret: str, rect: tuple, margin: float):
        """The states of one direction ``p`` ('charge' or 'discharge')."""
        on_entry = f"{p}_on_blank" if blank else f"{p}_on"
        off_entry = f"{p}_off_blank" if blank else f"{p}_off"
        stop_v = Guard(off_entry, voltage, rising, 0.0, 1.0)  # the voltage reached the reference
        cont = Condition(voltage, not rising, margin, 1.0)
        zero = Condition(ret, not rising, 0.0)
        out = [State(f"{p}_on", (switch,), (Guard(off_entry, when=(Condition(sense, rising, peak),)),
                                            Guard(off_entry, sense, rising, peak), stop_v)),
               State(f"{p}_off", rect, (Guard(on_entry, when=(zero, cont)), Guard("idle", when=(zero,)),
                                        Guard(on_entry, ret, not rising, 0.0, when=(cont,)),
                                        Guard("idle", ret, not rising, 0.0)))]
        if blank:
            out += [State(f"{p}_on_blank", (switch,), (Guard(f"{p}_on", after_s=blanking_s),)),
                    State(f"{p}_off_blank", rect, (Guard(f"{p}_off", after_s=blanking_s),))]
        return out, on_entry

    charge, c_on = phase("charge", charge_switch, charge_sense, charge_peak_A, True, charge_return,
                         (charge_rectifier,) if charge_rectifier else (), -0.5 * band_V)
    discharge, d_on = phase("discharge", discharge_switch, discharge_sense, -discharge_peak_A, False,
                            discharge_return, (discharge_rectifier,) if discharge_rectifier else (), 0.5 * band_V)
    idle = State("idle", (), (Guard(c_on, when=(Condition(voltage, False, -band_V, 1.0),)),
                              Guard(d_on, when=(Condition(voltage, True, band_V, 1.0),)),
                              Guard(c_on, voltage, False, -band_V, 1.0),
                              Guard(d_on, voltage, True, band_V, 1.0)))
    switches = tuple(dict.fromkeys(x for x in (charge_switch, discharge_switch, charge_rectifier,
                                               discharge_rectifier) if x))
    return StateMachine(name, switches, (idle, *charge, *discharge), "idle", reference)


def _band(name: str, band_V: float) -> None:
    if not (band_V >= 0.0 and math.isfinite(band_V)):
        raise SceneError(f"circuit.controller.{name}.band_V", band_V, "0 <= value < inf [V]")


# -- runtime -----------------------------------------------------------------------------------------------
@dataclass
class Transition:
    """One switching instant: machine ``machine`` went from ``source`` to ``target`` at ``time_s``."""

    time_s: float
    machine: str
    source: str
    target: str


@dataclass
class _Compiled:
    machine: StateMachine
    reference: Waveform | None
    base: int  # first root slot
    slots: dict = field(default_factory=dict)  # state name -> [(slot, guard index, g function)]
    state: str = ""
    entered_s: float = 0.0


class ControllerRuntime:
    """The machines of a circuit at run time: their states, the switch vector, IDA's root functions, the
    deadlines of timers and the transitions.

    Parameters
    ----------
    machines : list of StateMachine
    assembly : dynsim.circuit.mna.Assembly
        Supplies ``signal_function(spec)`` -> ``s(t, y, sw)`` and the switch element indices.
    """

    MAX_CHAIN = 16  # immediate transitions in a row before the machine is declared to loop

    def __init__(self, machines, assembly):
        self.asm = assembly
        self.sw = assembly.initial_switches()
        owner: dict[str, str] = {}
        self._m: list[_Compiled] = []
        base = 0
        for mach in machines:
            for s in mach.switches:
                if s not in assembly.switch_index:
                    raise SceneError(f"circuit.controller.{mach.name}.switches", s,
                                     "a switch of the circuit: " + (", ".join(assembly.switch_index) or "(none)"))
                if s in owner:
                    raise SceneError(f"circuit.controller.{mach.name}.switches", s,
                                     f"a switch no other controller drives (controller {owner[s]} does)")
                owner[s] = mach.name
            ref = Waveform(mach.reference) if mach.reference is not None else None
            c = _Compiled(mach, ref, base)
            width = 0
            for st in mach.states:
                lst = []
                for gi, g in enumerate(st.guards):
                    if g.trigger == "crossing":
                        lst.append((base + len(lst), gi, self._g_function(g, ref)))
                c.slots[st.name] = lst
                width = max(width, len(lst))
            base += width
            self._m.append(c)
        self.n_slots = base
        self.log: list[Transition] = []

    # -- signals ---------------------------------------------------------------------------------------------
    def _level(self, level: float, gain: float, ref):
        if gain == 0.0:
            return lambda t: level
        return lambda t: level + gain * ref(t)

    def _g_function(self, g: Guard, ref):
        s = self.asm.signal_function(g.signal)
        lev = self._level(g.level, g.reference_gain, ref)
        sign = 1.0 if g.rising else -1.0
        return lambda t, y, sw: sign * (s(t, y, sw) - lev(t))

    def _holds(self, conds, ref, t, y) -> bool:
        for c in conds:
            val = self.asm.signal_function(c.signal)(t, y, self.sw)
            lev = c.level + (c.reference_gain * ref(t) if c.reference_gain else 0.0)
            if (val < lev) if c.above else (val > lev):
                return False
        return True

    # -- state -------------------------------------------------------------------------------------------------
    def states(self) -> dict[str, str]:
        return {c.machine.name: c.state for c in self._m}

    def _enter(self, c: _Compiled, target: str, t: float) -> None:
        self.log.append(Transition(t, c.machine.name, c.state, target))
        c.state, c.entered_s = target, t
        on = set(c.machine.state(target).on)
        for s in c.machine.switches:
            self.sw[self.asm.switch_index[s]] = 1.0 if s in on else 0.0

    def _settle(self, c: _Compiled, t: float, y) -> None:
        """Take immediate guards of the current state until none holds."""
        for _ in range(self.MAX_CHAIN):
            st = c.machine.state(c.state)
            nxt = next((g.target for g in st.guards if g.trigger == "immediate"
                        and self._holds(g.when, c.reference, t, y)), None)
            if nxt is None:
                return
            self._enter(c, nxt, t)
        raise SceneError(f"circuit.controller.{c.machine.name}", c.state,
                         f"a machine that settles: more than {self.MAX_CHAIN} immediate transitions at t = {t:g} s")

    def start(self, t: float) -> None:
        """Enter every machine's initial state at ``t`` (then :meth:`settle` them on a consistent state)."""
        for c in self._m:
            c.state = ""
            self._enter(c, c.machine.initial, t)

    def settle(self, t: float, y) -> bool:
        """Take the immediate guards that hold on ``y`` (a state consistent with the current switches);
        True if any machine moved. The caller makes ``y`` consistent again and repeats until nothing moves."""
        moved = False
        for c in self._m:
            before = len(self.log)
            self._settle(c, t, y)
            moved = moved or len(self.log) > before
        return moved

    # -- IDA interface -----------------------------------------------------------------------------------------
    def roots(self, t: float, y, out: np.ndarray) -> None:
        """IDA's root functions (direction +1 each); unused slots stay at 1."""
        out[:] = 1.0
        sw = self.sw
        for c in self._m:
            for slot, _, g in c.slots[c.state]:
                out[slot] = g(t, y, sw)

    def deadline(self) -> float:
        """The earliest timer of the current states [s] (inf if none)."""
        best = math.inf
        for c in self._m:
            for g in c.machine.state(c.state).guards:
                if g.after_s is not None:
                    best = min(best, c.entered_s + g.after_s)
                elif g.at_s is not None:
                    best = min(best, g.at_s)
        return best

    def on_roots(self, t: float, y, fired) -> bool:
        """Apply the guards whose root slots fired at ``t``; True if any machine changed state."""
        changed = False
        fired = np.asarray(fired)
        for c in self._m:
            hits = {gi for slot, gi, _ in c.slots[c.state] if fired[slot] != 0}
            if not hits:
                continue
            st = c.machine.state(c.state)
            g = next((st.guards[gi] for gi in sorted(hits) if self._holds(st.guards[gi].when, c.reference, t, y)), None)
            if g is not None:
                self._enter(c, g.target, t)
                changed = True
        return changed

    def on_time(self, t: float, y, eps: float) -> bool:
        """Apply the timer guards due at ``t`` (within ``eps``); True if any machine changed state."""
        changed = False
        for c in self._m:
            st = c.machine.state(c.state)
            for g in st.guards:
                due = (c.entered_s + g.after_s) if g.after_s is not None else g.at_s
                if due is not None and due <= t + eps and self._holds(g.when, c.reference, t, y):
                    self._enter(c, g.target, t)
                    changed = True
                    break
        return changed

    def switch_log(self) -> dict[str, list[tuple[float, bool]]]:
        """``{switch: [(time_s, on), ...]}``: the initial state at t = 0 and every change."""
        out: dict[str, list[tuple[float, bool]]] = {}
        for tr in self.log:
            mach = next(c.machine for c in self._m if c.machine.name == tr.machine)
            on = set(mach.state(tr.target).on)
            for s in mach.switches:
                val = s in on
                log = out.setdefault(s, [])
                if log and log[-1][0] == tr.time_s:  # off and on again at one instant: the last state holds
                    log.pop()
                if not log or log[-1][1] != val:
                    log.append((tr.time_s, val))
        return out


# -- controllers as scene data ([[circuit.controllers]]) ------------------------------------------------------
CONSTRUCTORS = {"clock": clock, "schedule": schedule, "threshold": threshold, "comparator": comparator,
                "hysteresis_follower": hysteresis_follower, "bcm_follower": bcm_follower}


def from_table(table: dict, key: str) -> StateMachine:
    """A controller from a scene table: ``kind`` names a constructor of this module, the other keys are its
    parameters (``reference`` a drive table, tuples as lists). Errors name ``key`` and the parameter."""
    import inspect

    if not isinstance(table, dict):
        raise SceneError(key, table, "a table with kind = " + " | ".join(CONSTRUCTORS))
    table = dict(table)
    kind = table.pop("kind", None)
    if kind not in CONSTRUCTORS:
        raise SceneError(f"{key}.kind", kind, "one of " + ", ".join(CONSTRUCTORS))
    fn = CONSTRUCTORS[kind]
    sig = inspect.signature(fn)
    for name in table:
        if name not in sig.parameters:
            raise SceneError(f"{key}.{name}", table[name], f"a parameter of {kind}: " + ", ".join(sig.parameters))
    missing = [n for n, p in sig.parameters.items() if p.default is inspect.Parameter.empty and n not in table]
    if missing:
        raise SceneError(f"{key}.{missing[0]}", None, f"a value: {kind} needs " + ", ".join(missing))
    args = {}
    for name, value in table.items():
        if name == "reference":
            from ..params import build_section, check_section

            value = build_section(Drive, value, f"{key}.reference")
            check_section(value, f"{key}.reference")
        elif isinstance(value, list):
            value = tuple(value)
        args[name] = value
    try:
        return fn(**args)
    except SceneError:
        raise
    except (TypeError, ValueError) as exc:
        raise SceneError(key, table, f"valid {kind} parameters", str(exc)) from None
