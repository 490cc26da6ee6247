"""Charge-recovery efficiency of a drive circuit on its actuator, per actuation cycle (MODEL.md sections 7, 9).

Everything comes from the energy quadratures that the DAE integrates (the circuit's per-element ledger and
the actuator's), read at the rows that bound each cycle and at the discharge start, so no quantity depends on
how densely the rows sample the switching:

- the *supply* is the element the energy comes from: a voltage source (its delivered energy ``E_delivered``)
  or a storage capacitor (the decrease of its stored energy); ``S(t)`` is the energy it has given so far;
- an *actuation cycle* is one period of the controller's reference (or of a clock), ``[k T, (k + 1) T]``;
  its *discharge start* ``t_d`` is the row of largest electrostatic energy in the actuator within it;
- drawn ``S(t_d) - S(a)``; returned ``S(t_d) - S(b)``; stored ``W_es(t_d)`` (the energy in the actuator at the
  discharge start); charging efficiency = (stored - W_es(a)) / drawn; recovery = returned / stored;
  round trip = returned / drawn (equal to charging x recovery when the cycle starts uncharged);
- the loss table: each circuit element's dissipation over the cycle, the electrode line's, the viscous
  branches', damping; the mechanical work out (work on the load); the cycle's closure residual;
- the V-Q loop area ``oint v dQ`` (the electrical energy the actuator's terminals took over the cycle, the
  port power's quadrature) and the F-x loop area of the load, from the rows (trapezoids).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .circuit.elements import Capacitor, CurrentSource, VoltageSource
from .errors import SceneError


@dataclass
class CycleEfficiency:
    """One actuation cycle's energies [J] and efficiencies."""

    start_s: float
    stop_s: float
    discharge_start_s: float
    drawn_J: float
    returned_J: float
    stored_J: float
    charging_efficiency: float
    recovery_efficiency: float
    round_trip_efficiency: float
    losses_J: dict = field(default_factory=dict)
    mechanical_work_J: float = 0.0
    vq_loop_area_J: float = 0.0
    fx_loop_area_J: float = 0.0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def supply_element(circuit) -> str:
    """The element the energy comes from: the circuit's only independent source, else its capacitor with the
    largest initial energy (a storage capacitor). Raises SceneError if neither exists."""
    sources = [el.name for el in circuit.elements if isinstance(el, (VoltageSource, CurrentSource))]
    if len(sources) == 1:
        return sources[0]
    caps = [el for el in circuit.elements if isinstance(el, Capacitor) and el.initial_V != 0.0]
    if not sources and caps:
        return max(caps, key=lambda c: c.capacitance_F * c.initial_V**2).name
    raise SceneError("efficiency.supply", sources or None,
                     "a circuit with one independent source or a charged storage capacitor (name the supply)")


def actuation_period(circuit) -> float | None:
    """The period of the controllers' reference (or of a clock) [s], or None (the run is one cycle)."""
    for m in circuit.controllers:
        ref = m.reference
        if ref is not None and ref.waveform in ("sine", "square") and ref.frequency_Hz > 0.0:
            return 1.0 / ref.frequency_Hz
    for m in circuit.controllers:
        timers = [g.after_s for st in m.states for g in st.guards if g.after_s is not None]
        if len(m.states) == 2 and len(timers) == 2 and all(st.guards and st.guards[0].after_s for st in m.states):
            return float(sum(timers))  # a clock: high for duty T, low for the rest
    return None


def supplied_energy(result, supply: str) -> np.ndarray:
    """``S(t)``: the energy the supply has given up to each row [J]."""
    c = result.system.circuit
    el = c.circuit.element(supply)
    Y = result.solution.y
    if isinstance(el, (VoltageSource, CurrentSource)):
        i = c.energy_index.get(el.name)
        if i is None:
            raise SceneError("analysis.ledger", False, "true for efficiencies (the sources' energy quadratures)")
        return Y[:, i] - Y[0, i]
    if isinstance(el, Capacitor):
        v = Y[:, c.state_index[el.name]]
        return 0.5 * el.capacitance_F * (v[0] ** 2 - v**2)
    raise SceneError("efficiency.supply", supply, "a voltage or current source or a capacitor of the circuit")


def _row(t: np.ndarray, time: float) -> int:
    """The row at ``time`` (the last row at or before it)."""
    return int(np.clip(np.searchsorted(t, time * (1 + 1e-12), side="right") - 1, 0, len(t) - 1))


def cycle_bounds(t: np.ndarray, period_s: float | None) -> list[tuple[float, float]]:
    """The complete actuation cycles ``[k T, (k + 1) T]`` within the rows' times (the whole run if there is no
    period or the run is shorter than one)."""
    t_end = float(t[-1])
    if period_s is None or period_s >= t_end * (1 + 1e-9):
        return [(0.0, t_end)]
    return [(k * period_s, (k + 1) * period_s) for k in range(int(math.floor(t_end / period_s * (1 + 1e-9))))]


def cycles_from_books(result, supplied_J: np.ndarray, losses_J: dict, port_J: np.ndarray,
                      period_s: float | None) -> list[CycleEfficiency]:
    """Per actuation cycle, from cumulative series at the result's rows [J]: the supply's given energy
    ``supplied_J``, each loss (``{name_J: series}``, the actuator's electrode, viscous and damping terms
    included by the caller) and the energy into the actuator's terminals ``port_J``. Shared by the switched
    run (the ledger's quadratures) and the cycle-averaged one (its per-pulse loss model)."""
    sysm, t = result.system, result.t
    W_es = result["electrostatic_energy_J"]
    lam = result["stretch"]
    mech = sysm.mech
    # the load's force and displacement, F = s_load x face area, x = m L0 lam: the power m V s dlam/dt is F dx/dt
    F_load = result["load_stress_Pa"] * mech.face_area
    x = mech.mode.multiplicity * mech.L0 * lam
    Y, q0 = result.solution.y, sysm.sQ.start
    W_p = Y[:, q0 + sysm.ledger_names.index("W_prescribed")]
    out = []
    for a, b in cycle_bounds(t, period_s):
        ia, ib = _row(t, a), _row(t, b)
        idx = slice(ia, ib + 1)
        idd = ia + int(np.argmax(W_es[idx]))
        drawn = float(supplied_J[idd] - supplied_J[ia])
        returned = float(supplied_J[idd] - supplied_J[ib])
        stored = float(W_es[idd])
        losses = {k: float(v[ib] - v[ia]) for k, v in losses_J.items()}
        work = float(W_p[ib] - W_p[ia]) if sysm.prescribed else \
            float(mech.load_potential(lam[ib]) - mech.load_potential(lam[ia]))
        charged = stored - float(W_es[ia])
        out.append(CycleEfficiency(
            float(t[ia]), float(t[ib]), float(t[idd]), drawn, returned, stored,
            charged / drawn if drawn > 0 else float("nan"),
            returned / stored if stored > 0 else float("nan"),
            returned / drawn if drawn > 0 else float("nan"),
            losses, work, float(port_J[ib] - port_J[ia]),
            float(np.trapezoid(F_load[idx], x[idx])) if ib > ia else 0.0))
    return out


def actuator_losses(result) -> dict:
    """The actuator's cumulative loss series [J]: electrode line, viscous branches, damping (the ledger)."""
    sysm = result.system
    Y, q0 = result.solution.y, sysm.sQ.start
    term = {name: Y[:, q0 + k] for k, name in enumerate(sysm.ledger_names)}
    return {"electrode_J": term["D_electrode"], "viscous_J": term["D_viscous"], "damping_J": term["D_damping"]}


def cycle_efficiencies(result, supply: str | None = None, period_s: float | None = None) -> list[CycleEfficiency]:
    """Per actuation cycle (complete cycles only; the whole run if there is no period), see the module doc."""
    sysm = result.system
    c = sysm.circuit
    if c is None:
        raise SceneError("driver", None, "a drive circuit ([circuit] or [driver]) for efficiencies")
    if not sysm.ledger:
        raise SceneError("analysis.ledger", False, "true for efficiencies (they are read from the energy ledger)")
    supply = supply or supply_element(c.circuit)
    T = period_s if period_s is not None else actuation_period(c.circuit)
    Y = result.solution.y
    losses = {f"{k}_J": Y[:, i] for k, i in c.energy_index.items()
              if not c.layout.names[i - c.offset].startswith("E_delivered")}
    losses.update(actuator_losses(result))
    port = Y[:, sysm.sQ.start + sysm.ledger_names.index("E_source")]
    return cycles_from_books(result, supplied_energy(result, supply), losses, port, T)


def mean_of_cycles(cycles: list[CycleEfficiency]) -> dict:
    """The means over complete cycles, the loss table's means, and the run's average round trip (energy
    returned over energy drawn, summed over the cycles)."""
    keys = ("drawn_J", "returned_J", "stored_J", "charging_efficiency", "recovery_efficiency",
            "round_trip_efficiency", "mechanical_work_J", "vq_loop_area_J", "fx_loop_area_J")
    mean = {k: float(np.mean([getattr(cy, k) for cy in cycles])) for k in keys}
    loss_keys = cycles[0].losses_J.keys() if cycles else []
    mean["losses_J"] = {k: float(np.mean([cy.losses_J[k] for cy in cycles])) for k in loss_keys}
    drawn = sum(cy.drawn_J for cy in cycles)
    mean["average_round_trip_efficiency"] = sum(cy.returned_J for cy in cycles) / drawn if drawn > 0 else float("nan")
    return mean


def efficiency_summary(result, supply: str | None = None, period_s: float | None = None) -> dict:
    """``summary.json`` key ``efficiency``: the supply, the cycles, and the means over complete cycles."""
    cycles = cycle_efficiencies(result, supply, period_s)
    return {"supply": supply or supply_element(result.system.circuit.circuit),
            "period_s": period_s if period_s is not None else actuation_period(result.system.circuit.circuit),
            "cycles": [cy.to_dict() for cy in cycles], "mean": mean_of_cycles(cycles)}
