"""The drive circuit and the actuator as one ngspice deck, and the cross-check of a switched driver
(issue 10 item 7; docs/spice.md, "Drive circuits in ngspice").

- :func:`coupled_deck`: the scene's circuit (``[driver]`` or ``[circuit]``) written by
  :func:`dynsim.circuit.netlist.to_ngspice` with the actuator port ``XDEA tab ret`` as an instance of the
  actuator's own parameterised subckt (:func:`dynsim.spice.export.subckt_text`), the switches that dynsim's
  controllers drive replaying dynsim's logged switching instants (gates with short edges centred on them),
  SPICE S/W switches closing the loop in ngspice itself, ``.tran`` from rest with ``uic``.
- :func:`crosscheck_driver`: dynsim's coupled transient, the deck with its switching log through ngspice,
  dynsim again at ngspice's time points (IDA's interpolation, no resampling of either trace), and the largest
  deviations of the tab voltage and the inductor current relative to their swings.

Both runs are built from the same Python physics (the subckt's expressions are dynsim's functions printed
as ngspice expressions); what this checks is the coupling of the circuit and the actuator (the port row,
the circuit's MNA stamps, the restarts at the switching instants) against ngspice's own MNA and integrator.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..circuit.elements import Inductor, Switch
from ..circuit.netlist import SubcktActuator, to_ngspice
from ..errors import SceneError, SpiceError
from ..scene import Scene
from ..system import DeaSystem
from .export import subckt_name, subckt_text
from .ngspice import run_ngspice

__all__ = ["COUPLED_OPTIONS", "DriverCrossCheck", "coupled_deck", "crosscheck_driver", "default_max_step"]

# ngspice options of the coupled deck: the tolerances of the actuator decks (docs/spice.md; the default
# reltol 1e-3 also ends Newton early), and pivrel = 1e-12 (issue 12: under the default pivoting threshold the
# LU of the actuator's line fills in)
COUPLED_OPTIONS = {"reltol": 1e-7, "abstol": 1e-15, "vntol": 1e-9, "chgtol": 1e-18, "pivrel": 1e-12,
                   "method": "trap"}
GATE_EDGE_S = 1e-11  # gate edges of the replayed switches [s]: far below the shortest switching interval


def _system(scene_or_system) -> DeaSystem:
    if isinstance(scene_or_system, DeaSystem):
        system = scene_or_system
    elif isinstance(scene_or_system, Scene):
        from ..simulation import Simulation

        system = Simulation(scene_or_system).system
    else:
        raise SceneError("scene_or_system", type(scene_or_system).__name__, "a Scene or a DeaSystem")
    if system.circuit is None:
        raise SceneError("driver.topology", system.scene.driver.topology,
                         "a scene with a drive circuit ([driver] topology or [circuit] netlist)")
    return system


def default_max_step(t_end_s: float) -> float:
    """ngspice's largest step [s]: ``t_end / 10000``. Every gate corner is a breakpoint of ngspice's, so
    the on-phases are resolved anyway; between them the inductor current is nearly linear and the actuator
    slow (on the buck-boost the deviations did not change from 1e-9 s to 1e-7 s)."""
    return t_end_s / 10000.0


def coupled_deck(scene_or_system, t_end_s: float, switch_log: dict | None = None, max_step_s: float | None = None,
                 options: dict | None = None, gate_edge_s: float = GATE_EDGE_S, probes: tuple = ()) -> str:
    """The scene's drive circuit and its actuator as one runnable ngspice deck.

    Parameters
    ----------
    scene_or_system : Scene or DeaSystem
        A scene with ``[driver] topology`` or ``[circuit] netlist`` (its planned system is built), or the
        system of a :class:`~dynsim.simulation.Simulation` (its segments and blocks are written).
    t_end_s : float
        End of the ``.tran`` [s] (from rest, ``uic``: capacitors and inductors at their initial values, the
        actuator at rest).
    switch_log : dict, optional
        ``{switch: [(time_s, on), ...]}`` (``result.solution.switch_log``): each switch a dynsim controller
        drives becomes a B source whose conductance follows a gate that replays it, from ``G_off`` to
        ``1/R_on`` linearly across edges of ``gate_edge_s`` [s] centred on the logged instants (a quarter of
        the shortest interval if that is shorter; an S switch on such an edge can end ngspice's run with
        "Timestep too small" at its threshold). Without a log the gates hold
        the switches' initial states. SPICE S/W switches of a ``[circuit]`` netlist are written as they are:
        ngspice closes their loop itself.
    max_step_s : float, optional
        ngspice's largest step [s]; default :func:`default_max_step`.
    options : dict, optional
        ``.options`` over :data:`COUPLED_OPTIONS`.
    probes : tuple of str
        Vectors to ``.save`` (default: everything, the subckt's internal nodes included).
    """
    system = _system(scene_or_system)
    if not (isinstance(t_end_s, (int, float)) and math.isfinite(t_end_s) and t_end_s > 0.0):
        raise SceneError("t_end_s", t_end_s, "0 < value < inf [s]")
    circuit = system.circuit.circuit
    actuator = SubcktActuator(subckt_name(system.scene), subckt_text(system))
    h = max_step_s or default_max_step(t_end_s)
    deck = to_ngspice(circuit, t_end_s, h, actuator=actuator, switch_log=switch_log,
                      options={**COUPLED_OPTIONS, **(options or {})}, gate_edge_s=gate_edge_s, probes=probes,
                      gate_form="conductance")
    head = (f"* dynsim coupled deck of scene '{system.scene.name}': {circuit.title} and the actuator "
            f"({system.N} segment{'s' if system.N > 1 else ''}), "
            + ("switches replaying dynsim's switching log" if switch_log else "switches at their initial states")
            + " (docs/spice.md)")
    return head + "\n" + deck


# -- the cross-check -----------------------------------------------------------------------------------------
@dataclass
class DriverCrossCheck:
    """dynsim and ngspice on the same switched driver and actuator, at ngspice's time points."""

    time_s: np.ndarray
    tab_voltage_dynsim_V: np.ndarray
    tab_voltage_ngspice_V: np.ndarray
    inductor_current_dynsim_A: np.ndarray
    inductor_current_ngspice_A: np.ndarray
    inductor: str
    switching_instants: int
    gate_edge_s: float
    max_step_s: float
    dynsim_wall_time_s: float
    ngspice_wall_time_s: float
    away_from_edges_s: float
    away_mask: np.ndarray  # the points farther than away_from_edges_s from every switching instant

    @staticmethod
    def _dev(a: np.ndarray, b: np.ndarray, keep: np.ndarray) -> float:
        return float(np.max(np.abs(a[keep] - b[keep])) / max(np.ptp(a), 1e-300))

    def summary(self) -> dict:
        every = np.ones(len(self.time_s), bool)
        away = self.away_mask
        v = (self.tab_voltage_dynsim_V, self.tab_voltage_ngspice_V)
        i = (self.inductor_current_dynsim_A, self.inductor_current_ngspice_A)
        return {
            "max_rel_dev_tab_voltage": self._dev(*v, every),
            "max_rel_dev_inductor_current": self._dev(*i, every),
            "max_rel_dev_tab_voltage_away_from_edges": self._dev(*v, away),
            "max_rel_dev_inductor_current_away_from_edges": self._dev(*i, away),
            "tab_voltage_swing_V": float(np.ptp(self.tab_voltage_dynsim_V)),
            "inductor_current_swing_A": float(np.ptp(self.inductor_current_dynsim_A)),
            "inductor": self.inductor,
            "switching_instants": self.switching_instants,
            "points_compared": int(len(self.time_s)),
            "gate_edge_s": self.gate_edge_s,
            "away_from_edges_s": self.away_from_edges_s,
            "ngspice_max_step_s": self.max_step_s,
            "dynsim_wall_time_s": self.dynsim_wall_time_s,
            "ngspice_wall_time_s": self.ngspice_wall_time_s,
        }


def _inductor(circuit) -> str:
    names = [el.name for el in circuit.elements if isinstance(el, Inductor)]
    if not names:
        raise SceneError("circuit.netlist", circuit.title, "a circuit with an inductor (the cross-check compares its current)")
    return names[0]


def crosscheck_driver(scene: Scene, t_end_s: float, gate_edge_s: float = GATE_EDGE_S,
                      max_step_s: float | None = None, inductor: str | None = None, timeout_s: float = 300.0,
                      options: dict | None = None) -> DriverCrossCheck:
    """dynsim's coupled transient of ``scene`` to ``t_end_s`` [s] against ngspice on :func:`coupled_deck` with
    dynsim's switching log.

    dynsim runs once for its switching log, ngspice runs the deck, dynsim runs again returning its solution
    at ngspice's time points (IDA's interpolation; its switching log is checked to be the same). The
    deviations are ``max |dynsim - ngspice| / (max - min)`` of dynsim's trace for the tab voltage ``v(tab)``
    and the current of ``inductor`` (default: the circuit's first), over every point and over the points
    farther than ten gate edges from every switching instant (``summary()``)."""
    from ..simulation import Simulation

    if scene.analysis.kind != "transient":
        raise SceneError("analysis.kind", scene.analysis.kind, "'transient' (the cross-check compares transients)")
    sim = Simulation(scene)
    system = sim.system
    if system.circuit is None:
        raise SceneError("driver.topology", scene.driver.topology,
                         "a scene with a drive circuit ([driver] topology or [circuit] netlist)")
    circuit = system.circuit.circuit
    L = inductor or _inductor(circuit)
    tab = next(el.a for el in circuit.elements if type(el).__name__ == "ActuatorPort")
    first = sim.run(t_end=t_end_s)
    log = first.solution.switch_log
    driven = {el.name for el in circuit.elements if isinstance(el, Switch) and not el.control}
    replay = {k: v for k, v in log.items() if k in driven}
    h = max_step_s or default_max_step(t_end_s)
    deck = coupled_deck(system, t_end_s, replay, max_step_s=h, options=options, gate_edge_s=gate_edge_s,
                        probes=(f"v({tab})", f"{L.lower()}#branch"))
    ng = run_ngspice(deck, timeout_s=timeout_s)
    tran = ng.plot("Transient")
    t_ng = np.asarray(tran["time"].real, float)
    v_ng = np.asarray(tran[f"v({tab})"].real, float)
    i_ng = np.asarray(tran[f"i({L.lower()})"].real, float)
    t0 = time.perf_counter()
    res = sim.run(output_times=t_ng[(t_ng > 0.0) & (t_ng < t_end_s)], t_end=t_end_s)
    dyn_wall = time.perf_counter() - t0
    if res.solution.switch_log != log:
        raise SpiceError("dynsim's second run (at ngspice's time points) switched at other instants than the first")
    v_d = np.interp(t_ng, res.t, res.signal(f"v({tab})"))
    i_d = np.interp(t_ng, res.t, res.signal(f"i({L})"))
    instants = np.array(sorted({t for k in replay for t, _ in replay[k] if 0.0 < t < t_end_s}))
    away = 10.0 * gate_edge_s
    if len(instants):
        k = np.searchsorted(instants, t_ng)
        before = instants[np.maximum(k - 1, 0)]
        after = instants[np.minimum(k, len(instants) - 1)]
        mask = np.minimum(np.abs(t_ng - before), np.abs(t_ng - after)) > away
    else:
        mask = np.ones(len(t_ng), bool)
    return DriverCrossCheck(t_ng, v_d, v_ng, i_d, i_ng, L, int(len(instants)), gate_edge_s, h, dyn_wall,
                            ng.wall_time_s, away, mask)
