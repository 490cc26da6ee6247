"""Circuit elements as plain data (MODEL.md section 7): what a netlist line, a preset or a PySpice object says.

Every element is a frozen dataclass of numbers, node names and (for sources) a :class:`~dynsim.scene.Drive`
section, so a circuit pickles and compares by value. Node names are lower case; ``"0"`` is ground. Branch
currents run from the first node ``a`` to the second ``b`` through the element (the SPICE convention: a
voltage source that delivers power carries a negative current).

=================  ===============================================================================
element            physics (stamped by :mod:`dynsim.circuit.mna`)
=================  ===============================================================================
Resistor           ``i = (v_a - v_b) / R``
Capacitor          ``C dv_C/dt = i``, ``v_a - v_b = v_C`` (its voltage is a state, its current a term)
Inductor           ``L di/dt = v_a - v_b - R_w i`` (winding resistance ``R_w``)
Coupling           couples inductors: ``v = L di/dt + R i`` with ``L_12 = k sqrt(L_1 L_2)``, ``|k| < 1``
VoltageSource      ``v_a - v_b = v_s(t)`` (a dynsim waveform)
CurrentSource      ``i = i_s(t)`` from ``a`` through the source to ``b``
Diode              ``drop``: forward drop ``V_f`` and on-resistance, smoothed over ``V_s``;
                   ``exp``: Shockley junction ``I_s (exp(v / (n V_T)) - 1)`` behind a series resistance
Switch             ``1/R_on`` or ``G_off``; its state is set by a controller (or by its control
                   voltage/current as in SPICE's S/W switches)
ActuatorPort       the actuator's two terminals (tab and return); its current is the electrode
                   line's feed current, its voltage a node voltage of the circuit
=================  ===============================================================================

:func:`transformer` expands turns ratio, magnetising and leakage inductances into two coupled inductors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import SceneError
from ..params import check_section
from ..scene import Drive

GROUND = "0"
BOLTZMANN_OVER_Q = 8.617333262e-5  # k_B / q [V/K]
TEMPERATURE_K = 300.15  # ngspice's default temperature (27 degC)
GMIN_S = 1e-12  # ngspice's default gmin


def _positive(key: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise SceneError(key, value, f"0 < value < inf [{unit}]")


def _non_negative(key: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
        raise SceneError(key, value, f"0 <= value < inf [{unit}]")


def _finite(key: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise SceneError(key, value, f"a finite number [{unit}]")


def _node(key: str, name: str) -> str:
    if not isinstance(name, str) or not name or any(c.isspace() for c in name) or "(" in name or ")" in name:
        raise SceneError(key, name, "a node name without spaces or parentheses ('0' is ground)")
    name = name.lower()
    return GROUND if name == "gnd" else name


def _name(kind: str, name: str) -> str:
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise SceneError(f"circuit.{kind}", name, "an element name without spaces")
    return name.upper()


class Element:
    """Common behaviour: normalised names, ``nodes`` in order, validation in ``__post_init__``."""

    name: str
    NODE_FIELDS: tuple[str, ...] = ("a", "b")

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(getattr(self, f) for f in self.NODE_FIELDS)

    def _normalise(self) -> None:
        object.__setattr__(self, "name", _name(type(self).__name__, self.name))
        for f in self.NODE_FIELDS:
            object.__setattr__(self, f, _node(f"circuit.{self.name}.{f}", getattr(self, f)))
        if len(set(self.nodes)) < len(self.nodes):
            raise SceneError(f"circuit.{self.name}", self.nodes, "distinct nodes (both terminals on one node "
                             "short the element)")

    def key(self, field_name: str) -> str:
        return f"circuit.{self.name}.{field_name}"


@dataclass(frozen=True)
class Resistor(Element):
    name: str
    a: str
    b: str
    resistance_ohm: float

    def __post_init__(self) -> None:
        self._normalise()
        _positive(self.key("resistance_ohm"), self.resistance_ohm, "ohm")


@dataclass(frozen=True)
class Capacitor(Element):
    name: str
    a: str
    b: str
    capacitance_F: float
    initial_V: float = 0.0

    def __post_init__(self) -> None:
        self._normalise()
        _positive(self.key("capacitance_F"), self.capacitance_F, "F")
        _finite(self.key("initial_V"), self.initial_V, "V")


@dataclass(frozen=True)
class Inductor(Element):
    name: str
    a: str
    b: str
    inductance_H: float
    winding_resistance_ohm: float = 0.0
    initial_A: float = 0.0

    def __post_init__(self) -> None:
        self._normalise()
        _positive(self.key("inductance_H"), self.inductance_H, "H")
        _non_negative(self.key("winding_resistance_ohm"), self.winding_resistance_ohm, "ohm")
        _finite(self.key("initial_A"), self.initial_A, "A")


@dataclass(frozen=True)
class Coupling(Element):
    """Magnetic coupling ``k`` of two inductors (SPICE ``K``): mutual inductance ``k sqrt(L_1 L_2)``.

    The dot of each inductor is its first node. ``|k| = 1`` (no leakage) makes the inductance matrix singular:
    give the leakage (see :func:`transformer`)."""

    name: str
    first: str
    second: str
    coupling: float
    NODE_FIELDS = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name("Coupling", self.name))
        object.__setattr__(self, "first", _name("Coupling", self.first))
        object.__setattr__(self, "second", _name("Coupling", self.second))
        if self.first == self.second:
            raise SceneError(self.key("second"), self.second, "an inductor other than the first")
        if not (isinstance(self.coupling, (int, float)) and -1.0 < self.coupling < 1.0 and self.coupling != 0.0):
            raise SceneError(self.key("coupling"), self.coupling,
                             "-1 < k < 1, k != 0 (|k| = 1 has no leakage and a singular inductance matrix)")


@dataclass(frozen=True)
class VoltageSource(Element):
    """``v_a - v_b = v_s(t)``; ``drive`` is a :class:`~dynsim.scene.Drive` section (its series resistance and
    current limit must be left at their defaults: put a resistor in the netlist)."""

    name: str
    a: str
    b: str
    drive: Drive = field(default_factory=Drive)

    def __post_init__(self) -> None:
        self._normalise()
        _check_drive(self)


@dataclass(frozen=True)
class CurrentSource(Element):
    """``i_s(t)`` from ``a`` through the source to ``b``; the Drive's ``*_V`` fields are read as amperes."""

    name: str
    a: str
    b: str
    drive: Drive = field(default_factory=Drive)

    def __post_init__(self) -> None:
        self._normalise()
        _check_drive(self)


def _check_drive(el) -> None:
    d = el.drive
    if not isinstance(d, Drive):
        raise SceneError(el.key("drive"), d, "a dynsim.scene.Drive section")
    check_section(d, f"circuit.{el.name}")
    if d.series_resistance_ohm != 0.0 or d.current_limit_A is not None:
        raise SceneError(el.key("drive.series_resistance_ohm"), d.series_resistance_ohm,
                         "0 and no current limit inside a circuit (add a resistor element instead)")


@dataclass(frozen=True)
class DiodeModel:
    """A diode model (SPICE ``.model NAME D(...)``).

    ``kind = 'drop'``: forward drop ``forward_V`` with ``on_resistance_ohm`` and ``off_conductance_S``, smoothed
    over ``+-smoothing_V`` around the knee so that IDA can integrate through it (MODEL.md section 7):
    ``i = G_off v + s(v - V_f) / R_on`` with ``s(u) = 0`` for ``u <= -V_s``, ``(u + V_s)**2 / (4 V_s)`` for
    ``|u| < V_s`` and ``u`` above: continuous slope, exactly linear outside the band (an exponential knee
    stalls Newton's iteration where an inductor's current turns the diode off). ``smoothing_V = 0``: the
    same characteristic with a sharp knee, ``i = G_off v + max(v - V_f, 0) / R_on``, whose knee is an event
    (on when ``v`` rises through ``V_f``, off when ``i`` falls through 0; IDA integrates linear pieces and
    restarts at each), the robust choice where inductor currents commutate.
    ``kind = 'exp'``: ``i = I_s (exp(v_j / (n V_T)) - 1) + G_min v_j`` behind ``series_resistance_ohm``
    (``V_T = k_B T / q`` at 27 degC and ``G_min = 1e-12 S`` as in ngspice; the exponential continues linearly
    beyond 40 ``n V_T`` so that a Newton iterate cannot overflow)."""

    name: str
    kind: str = "drop"
    forward_V: float = 0.7
    on_resistance_ohm: float = 0.1
    off_conductance_S: float = 1e-9
    smoothing_V: float = 0.02
    saturation_current_A: float = 1e-14
    emission_coefficient: float = 1.0
    series_resistance_ohm: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name("DiodeModel", self.name))
        key = f"circuit.model.{self.name}"
        if self.kind not in ("drop", "exp"):
            raise SceneError(f"{key}.kind", self.kind, "one of 'drop', 'exp'")
        _finite(f"{key}.forward_V", self.forward_V, "V")
        _positive(f"{key}.on_resistance_ohm", self.on_resistance_ohm, "ohm")
        _non_negative(f"{key}.off_conductance_S", self.off_conductance_S, "S")
        _non_negative(f"{key}.smoothing_V", self.smoothing_V, "V")
        _positive(f"{key}.saturation_current_A", self.saturation_current_A, "A")
        _positive(f"{key}.emission_coefficient", self.emission_coefficient, "")
        _non_negative(f"{key}.series_resistance_ohm", self.series_resistance_ohm, "ohm")

    @property
    def switched(self) -> bool:
        """A forward-drop diode whose knee is an event (``smoothing_V = 0``)."""
        return self.kind == "drop" and self.smoothing_V == 0.0

    @property
    def thermal_V(self) -> float:
        """``n V_T`` [V] of the exponential model at ngspice's default 27 degC."""
        return self.emission_coefficient * BOLTZMANN_OVER_Q * TEMPERATURE_K

    @property
    def min_conductance_S(self) -> float:
        """ngspice's default ``gmin`` across the junction [S]."""
        return GMIN_S


@dataclass(frozen=True)
class Diode(Element):
    name: str
    a: str  # anode
    b: str  # cathode
    model: DiodeModel = field(default_factory=lambda: DiodeModel("DDEFAULT"))

    def __post_init__(self) -> None:
        self._normalise()
        if not isinstance(self.model, DiodeModel):
            raise SceneError(self.key("model"), self.model, "a DiodeModel")


@dataclass(frozen=True)
class SwitchModel:
    """A switch model (SPICE ``.model NAME SW(...)`` or ``CSW(...)``): ``on_resistance_ohm`` when on,
    ``off_conductance_S`` (SPICE ``1/ROFF``) when off; ``threshold`` and ``hysteresis`` (V or A: SPICE's
    ``VT``/``VH`` or ``IT``/``IH``) only matter for a switch that its own control voltage or current drives:
    it turns on above ``threshold + hysteresis`` and off below ``threshold - hysteresis``."""

    name: str
    on_resistance_ohm: float = 0.1
    off_conductance_S: float = 1e-9
    threshold: float = 0.0
    hysteresis: float = 0.0
    current_controlled: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name("SwitchModel", self.name))
        key = f"circuit.model.{self.name}"
        _positive(f"{key}.on_resistance_ohm", self.on_resistance_ohm, "ohm")
        _positive(f"{key}.off_conductance_S", self.off_conductance_S, "S")
        _finite(f"{key}.threshold", self.threshold, "V or A")
        _non_negative(f"{key}.hysteresis", self.hysteresis, "V or A")


@dataclass(frozen=True)
class Switch(Element):
    """A two-state conductance. ``control`` is ``()`` for a switch that a dynsim controller drives (by name),
    ``('v', nc+, nc-)`` for SPICE's voltage-controlled S switch or ``('i', VNAME)`` for the current-controlled W
    switch (the current through voltage source VNAME); the latter two get a comparator controller with the
    model's threshold and hysteresis (:func:`dynsim.circuit.controllers.comparator`)."""

    name: str
    a: str
    b: str
    model: SwitchModel = field(default_factory=lambda: SwitchModel("SWDEFAULT"))
    initial_on: bool = False
    control: tuple = ()

    def __post_init__(self) -> None:
        self._normalise()
        if not isinstance(self.model, SwitchModel):
            raise SceneError(self.key("model"), self.model, "a SwitchModel")
        c = tuple(self.control)
        if c:
            if c[0] == "v" and len(c) == 3:
                c = ("v", _node(self.key("control"), c[1]), _node(self.key("control"), c[2]))
            elif c[0] == "i" and len(c) == 2:
                c = ("i", _name("Switch", c[1]))
            else:
                raise SceneError(self.key("control"), self.control, "(), ('v', nc+, nc-) or ('i', VNAME)")
            if (c[0] == "i") != self.model.current_controlled:
                raise SceneError(self.key("model"), self.model.name, "a CSW model for a W switch, an SW model "
                                 "for an S switch")
        object.__setattr__(self, "control", c)

    @property
    def control_nodes(self) -> tuple[str, ...]:
        return self.control[1:] if self.control and self.control[0] == "v" else ()


@dataclass(frozen=True)
class ActuatorPort(Element):
    """The actuator's two terminals: ``a`` its contact tab, ``b`` its return electrode (netlist
    ``XDEA tab ret dea``). Its current is an unknown of the circuit; what relates it to the terminal voltage is
    the actuator's (the electrode line's feed), or, for a circuit alone, a fixed capacitor model
    (:class:`dynsim.circuit.mna.FixedCapacitor`)."""

    name: str
    a: str
    b: str


def transformer(name: str, primary: tuple[str, str], secondary: tuple[str, str], turns_ratio: float,
                magnetizing_H: float, leakage_primary_H: float, leakage_secondary_H: float = 0.0,
                primary_resistance_ohm: float = 0.0, secondary_resistance_ohm: float = 0.0):
    """Two coupled inductors ``L{name}P``, ``L{name}S`` and their coupling ``K{name}`` from a transformer's data
    (names that SPICE reads as inductors and a coupling).

    Parameters
    ----------
    primary, secondary : (dot node, other node)
        Winding terminals; the dots are the first nodes.
    turns_ratio : float
        ``n = N_s / N_p``.
    magnetizing_H : float
        Magnetising inductance ``L_m`` referred to the primary [H].
    leakage_primary_H, leakage_secondary_H : float
        Leakage inductances of each winding (on its own side) [H]; at least one must be positive.
    primary_resistance_ohm, secondary_resistance_ohm : float
        Winding resistances [ohm].

    Returns
    -------
    (Inductor, Inductor, Coupling)
        ``L_p = L_lp + L_m``, ``L_s = L_ls + n**2 L_m``, ``k = n L_m / sqrt(L_p L_s)``.
    """
    _positive(f"circuit.{name}.turns_ratio", turns_ratio, "")
    _positive(f"circuit.{name}.magnetizing_H", magnetizing_H, "H")
    _non_negative(f"circuit.{name}.leakage_primary_H", leakage_primary_H, "H")
    _non_negative(f"circuit.{name}.leakage_secondary_H", leakage_secondary_H, "H")
    if leakage_primary_H + leakage_secondary_H <= 0.0:
        raise SceneError(f"circuit.{name}.leakage_primary_H", leakage_primary_H,
                         "> 0 (or a positive secondary leakage): an ideal transformer has a singular inductance matrix")
    Lp = leakage_primary_H + magnetizing_H
    Ls = leakage_secondary_H + turns_ratio**2 * magnetizing_H
    k = turns_ratio * magnetizing_H / math.sqrt(Lp * Ls)
    return (Inductor(f"L{name}P", *primary, Lp, primary_resistance_ohm),
            Inductor(f"L{name}S", *secondary, Ls, secondary_resistance_ohm),
            Coupling(f"K{name}", f"L{name}P", f"L{name}S", k))


ELEMENT_TYPES = (Resistor, Capacitor, Inductor, Coupling, VoltageSource, CurrentSource, Diode, Switch, ActuatorPort)


@dataclass(frozen=True)
class Circuit:
    """An element list with the controllers that drive its switches (plain data; see
    :mod:`dynsim.circuit.controllers`). Element names are unique (case-insensitive, stored upper case)."""

    elements: tuple
    controllers: tuple = ()
    title: str = "dynsim circuit"

    def __post_init__(self) -> None:
        object.__setattr__(self, "elements", tuple(self.elements))
        object.__setattr__(self, "controllers", tuple(self.controllers))
        seen: dict[str, object] = {}
        for el in self.elements:
            if not isinstance(el, ELEMENT_TYPES):
                raise SceneError("circuit.elements", el, "circuit elements (dynsim.circuit.elements)")
            if el.name in seen:
                raise SceneError(f"circuit.{el.name}", el.name, "a unique element name")
            seen[el.name] = el
        for el in self.elements:
            if isinstance(el, Coupling):
                for ref in (el.first, el.second):
                    if not isinstance(seen.get(ref), Inductor):
                        raise SceneError(el.key("first" if ref == el.first else "second"), ref,
                                         "the name of an inductor of this circuit")
            if isinstance(el, Switch) and el.control and el.control[0] == "i":
                if not isinstance(seen.get(el.control[1]), VoltageSource):
                    raise SceneError(el.key("control"), el.control[1], "the name of a voltage source of this circuit "
                                     "(a W switch senses the current through it)")
        if sum(isinstance(el, ActuatorPort) for el in self.elements) > 1:
            raise SceneError("circuit.elements", [e.name for e in self.elements if isinstance(e, ActuatorPort)],
                             "at most one actuator port")

    def element(self, name: str):
        name = name.upper()
        for el in self.elements:
            if el.name == name:
                return el
        raise SceneError("circuit.element", name, "one of " + ", ".join(e.name for e in self.elements))

    @property
    def nodes(self) -> list[str]:
        """Non-ground node names in order of first appearance (switch control nodes included)."""
        out: list[str] = []
        for el in self.elements:
            for n in (*el.nodes, *(el.control_nodes if isinstance(el, Switch) else ())):
                if n != GROUND and n not in out:
                    out.append(n)
        return out
