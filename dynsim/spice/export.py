"""Write a scene as an ngspice netlist of the same model (MODEL.md sections 4-7).

The actuator becomes a ``.subckt`` with pins ``tab ret lam force``:

- ``tab``/``ret``: the electrical terminals (contact tab and return electrode).
- ``lam``: output, its voltage is the stretch.
- ``force``: input, its voltage (to ground) is an extra force [N] on the face ``W0 n H``, like a dead load.
- parameters ``rsq`` (rest sheet resistance [ohm/sq]) and ``epsr`` (relative permittivity); the mechanical
  constants are fixed because the rest state that the netlist starts from depends on them.

Inside, every expression comes from the same Python functions that build dynsim's residual, evaluated on
symbols (:mod:`dynsim.spice.expr`): nothing about the physics is written twice.

- Electrode segments: behavioural capacitors in charge form, ``Q = C_seg(lam) v`` (``C=`` would drop the
  motional current ``v dC/dt``; checked against ngspice). Links: B current sources ``v / r_k(lam)``.
- Mechanics (analog computer, MODEL.md section 4), node voltages offset from the rest stretch so that
  ngspice's charge-relative truncation error works (STACK-NOTES 9): node ``x = lam - lam0`` with
  ``dx/dt = w``, node ``w`` with capacitance ``inertia/mu_a`` and the force ``F/mu_a`` as a current; without
  inertia ``x`` carries ``c_d/mu_a`` (or nothing: the force balance is then algebraic). A 1e12 ohm leak on
  ``x`` gives ``.op`` a unique solution; its time constant is 1e12 s.
- Viscous branches: node ``xi_k - lam0`` on 1 F, fed by the flow rule.
- Remembered maximum stretch: a peak follower ``dm/dt = G max(x - m, 0)`` with ``G = 1e8 /s`` (dynsim updates
  it after each step; both tend to the exact running maximum).
- Prescribed stretch: a PWL voltage source on ``x``.

A block SPICE cannot express raises :class:`~dynsim.errors.SpiceError` naming it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from PySpice.Spice.Netlist import Circuit, SubCircuit

from ..blocks.drive import Waveform
from ..errors import SpiceError
from ..mechanics import EPS0
from ..scene import Scene
from ..system import DeaSystem
from .expr import Sym, num



@dataclass
class SpiceSettings:
    """ngspice transient settings used by the deck (recorded in crosscheck summaries)."""

    reltol: float = 1e-7
    abstol: float = 1e-15
    vntol: float = 1e-9
    chgtol: float = 1e-18
    method: str = "trap"
    max_step_s: float | None = None  # default: t_end / 10000, and 1/(200 f) for a sine or square
    output_points: int | None = None  # default: the scene's

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _check_expressible(scene: Scene) -> None:
    if scene.drive.waveform == "function":
        raise SpiceError("block 'drive' (waveform = 'function'): a Python function of time has no SPICE form; "
                         "use 'pwl' with its samples")
    if scene.drive.current_limit_A is not None:
        raise SpiceError("block 'drive' (current_limit_A): the smooth limiter acts on the current through the source "
                         "resistance and the first electrode link together, which no SPICE element reproduces")


def subckt_name(scene: Scene) -> str:
    return "dea_" + "".join(c if c.isalnum() else "_" for c in scene.name)


def actuator_subckt(system: DeaSystem) -> SubCircuit:
    """The actuator of ``system`` as a PySpice SubCircuit (pins ``tab ret lam force``)."""
    scene = system.scene
    _check_expressible(scene)
    sub = SubCircuit(subckt_name(scene), "tab", "ret", "lam", "force", rsq=float(system.sheet.R_sq0),
                     epsr=float(scene.elastomer.relative_permittivity))
    mech = dataclasses.replace(system.mech, eps=EPS0 * Sym("epsr"))
    sheet = dataclasses.replace(system.sheet, R_sq0=Sym("rsq"))
    lam0 = system.lam0
    # the stretch in expressions is lam0 + v(x), never v(lam): with 'uic' every node starts at 0 V, and
    # a stretch of 0 in the first Newton iterate would divide by zero
    lam = Sym(f"({num(lam0)}+v(x))")
    sub.BehavioralSource("lam", "lam", sub.gnd, voltage_expression=f"{num(lam0)}+v(x)")
    # each block writes itself (the same physics as the residual, evaluated on symbols)
    raw, mean_v2 = system.electrode.spice(sub, lam, mech, sheet, lam0)
    system.membrane.spice(sub, lam, mean_v2, mech,
                          *((system._lam_t, system._lam_s) if system.prescribed else (None, None)))
    sub.raw_spice = "\n".join(raw)
    return sub


def _source_spec(scene: Scene, t_end: float) -> str:
    w = Waveform(scene.drive)
    d = scene.drive
    if d.waveform == "dc":
        return f"DC {num(w(0.0))}"
    if d.waveform == "sine":
        return f"DC {num(d.bias_V)} SIN({num(d.bias_V)} {num(d.amplitude_V)} {num(d.frequency_Hz)} 0 0 0)"
    # every other waveform is piecewise linear between its breakpoints
    times = [0.0, *w.breakpoints(t_end), t_end]
    pts = " ".join(f"{num(t)} {num(w(t))}" for t in times)
    return f"DC {num(w(0.0))} PWL({pts})"


def transient_deck(system: DeaSystem, t_end: float | None = None, settings: SpiceSettings | None = None) -> str:
    """A complete ngspice deck: the actuator subckt, the scene's drive behind its series resistance, and a
    ``.tran`` from rest (``uic``)."""
    scene = system.scene
    st = settings or SpiceSettings()
    t_end = t_end or scene.analysis.t_end_s
    n_out = st.output_points or scene.analysis.output_points
    max_step = st.max_step_s or _default_max_step(scene, t_end)
    c = _driven_circuit(system, t_end)
    c.raw_spice = (f".options reltol={num(st.reltol)} abstol={num(st.abstol)} vntol={num(st.vntol)} "
                   f"chgtol={num(st.chgtol)} method={st.method}\n"
                   f".tran {num(t_end / (n_out - 1))} {num(t_end)} 0 {num(max_step)} uic")
    return str(c)


def _default_max_step(scene: Scene, t_end: float) -> float:
    # trapezoidal phase error at the membrane resonance sets the floor (STACK-NOTES 11): keep steps small
    h = t_end / 10000.0
    if scene.drive.waveform in ("sine", "square"):
        h = min(h, 1.0 / (200.0 * scene.drive.frequency_Hz))
    return h


def _driven_circuit(system: DeaSystem, t_end: float, ac: bool = False) -> Circuit:
    scene = system.scene
    c = Circuit(f"dynsim export of scene '{scene.name}'")
    sub = actuator_subckt(system)
    c.subcircuit(sub)
    R_s = scene.drive.series_resistance_ohm
    drive_node = "src" if R_s > 0 else "tab"
    c.V("src", drive_node, c.gnd, _source_spec(scene, t_end) + (" AC 1" if ac else ""))
    if R_s > 0:
        c.R("s", "src", "tab", R_s)
    c.V("force", "force", c.gnd, "DC 0")
    c.X("dea", sub.name, "tab", c.gnd, "lam", "force")
    return c


def subckt_text(system: DeaSystem) -> str:
    """Only the ``.subckt ... .ends`` block, to include in a user's own circuit."""
    return str(actuator_subckt(system))


def small_signal_deck(system: DeaSystem, f_start: float, f_stop: float, points_per_decade: int = 20) -> str:
    """The deck's ``.ac`` about its operating point (the source at its DC value, the film relaxed there)."""
    c = _driven_circuit(system, system.scene.analysis.t_end_s, ac=True)
    c.raw_spice = f".ac dec {points_per_decade} {num(f_start)} {num(f_stop)}"
    return str(c)


def export_netlist(scene: Scene, settings: SpiceSettings | None = None) -> str:
    """The complete deck of ``scene`` (its plan decides N and the blocks, as for a dynsim run)."""
    from ..plan import planned_system

    system = planned_system(scene)
    header = ("* Exported by dynsim from scene '{}': {} segments, inertia {}, {} viscous branches.\n"
              "* Pins of the subckt: tab ret lam force (see docs/spice.md).\n").format(
        scene.name, system.N, "on" if system.inertia else "off", system.K)
    return header + transient_deck(system, settings=settings)


