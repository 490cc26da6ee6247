"""Breakdown events in the DAE (MODEL.md section 8; docs/breakdown.md "Coupling to the DAE").

:class:`BreakdownRuntime` is a machine of the switched integration (:mod:`dynsim.switched`), beside the
drive circuit's controllers: IDA root functions, timers and transitions that change the system between
restarts.

- **Formation.** Per segment, the weakest intact spot ``k`` (reference strength ``E_k``) fails when the local
  true field reaches its strength: the root ``|v_j| / (H lambda3 f(lam)) / E_k - 1`` crosses upwards
  (``f`` the strength factor of the thickness and stretch, :func:`~dynsim.breakdown.population.strength_factor`).
  A channel of conductance ``1 / channel_resistance_ohm`` then drains the segment across the film: a
  current spike at the terminal, shaped by the electrode line and the drive.
- **Clearing.** The channel's energy quadrature (a state of the DAE) reaches the clearing energy ``U_c``
  (root ``(W - W_form) / U_c - 1``): the channel opens; the cleared area ``cleared_area_m2(R_sq)`` (current
  configuration) leaves the segment's capacitance and Maxwell stress (its active fraction ``w_j``); the
  segment's voltage is kept, so the patch takes its share of the charge, whose energy joins the ledger's
  breakdown term.
- **Hard breakdown.** Not cleared within ``clearing_time_s`` of forming: the channel stays (a permanent
  short), reported as the event ``hard_breakdown``; the run stops or goes on as ``on_hard_breakdown`` says.
- **The population** is drawn lazily (:func:`~dynsim.breakdown.population.draw_spots`) up to a cutoff field;
  a root at the cutoff extends it exactly (:meth:`~dynsim.breakdown.population.Population.extend`).

It carries the population from run to run (proof testing): a run starts with the active fractions and the
hard channels that the earlier runs left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .clearing import cleared_area_m2, clearing_energy_J
from .population import Population, draw_spots, equivalent_biaxial_stretch, strength_factor


MIN_ACTIVE_FRACTION = 1e-3  # the floor of a segment's electroded fraction (a fully cleared segment)


def breakdown_tolerances(system, tol):
    """``tol`` with the channels' quadratures scaled: energy to 1e-3 rtol of the clearing energy, charge to
    rtol of a segment's charge at the peak drive voltage."""
    from ..solve import Tolerances

    atol = np.array(tol.atol, float)
    U_c = clearing_energy_J(system.breakdown)
    n = system.N
    atol[system.sB.start:system.sB.start + n] = 1e-3 * tol.rtol * U_c
    atol[system.sB.start + n:system.sB.stop] = tol.rtol * system.C0 * max(float(np.max(tol.atol[system.sU])) / tol.rtol, 1.0)
    return Tolerances(tol.rtol, atol)


@dataclass
class Spike:
    """One breakdown: where, when, how large (SI)."""

    run: int
    time_s: float
    segment: int
    local_field_V_per_m: float
    peak_current_A: float
    charge_C: float = math.nan
    energy_J: float = math.nan
    cleared_area_m2: float = 0.0
    opening_time_s: float = math.nan
    hard: bool = False

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class BreakdownRuntime:
    """The weak spots of one device on one system: roots, timers, transitions (see the module doc)."""

    def __init__(self, system, population: Population | None = None, run: int = 0):
        self.system = sysm = system
        self.spec = spec = system.breakdown
        self.N = N = system.N
        self.H = system.mech.H
        self.mode = system.mech.mode
        self.U_c = clearing_energy_J(spec)
        self.g_ch = 1.0 / spec.channel_resistance_ohm
        self.run = run
        self.seg_area_ref = system.mech.n * system.mech.L0 * system.mech.W0 / N  # all layers [m^2]
        if population is None:
            population = draw_spots(spec, [self.seg_area_ref] * N, self._initial_cutoff(), seed=spec.seed)
        self.pop = population
        self.n_slots = N + 1  # one per segment, then the cutoff
        self.spikes: list[Spike] = []
        self.fractions: list[tuple[float, int, float]] = []
        self.events: list = []  # (name, t, segment, message) for the solver's event list
        self.stop = False
        self._open: dict[int, tuple[Spike, float, float]] = {}  # segment -> (spike, W at formation, Q at formation)
        self._weakest = np.full(N, -1, dtype=np.int64)
        self._forming_spot: dict[int, int] = {}  # segment -> the spot whose channel conducts there
        self._pending: list = []
        self._apply_population()
        # a run on a device that earlier runs cleared starts with those fractions (the result reads them here)
        self.fractions = [(0.0, j, float(w)) for j, w in enumerate(system.active_fractions()) if w < 1.0]

    # -- set-up ------------------------------------------------------------------------------------------------
    def _initial_cutoff(self) -> float:
        """A reference-state field above what the drive can reach at rest (the cutoff root extends it)."""
        sysm = self.system
        if sysm.circuit is not None:
            from ..circuit.standalone import Scales

            V = Scales.estimate(sysm.circuit.circuit, None, sysm.scene.analysis.t_end_s).voltage_V
        else:
            V = sysm.waveform.peak_abs_V(sysm.scene.analysis.t_end_s)
        lam = sysm.lam0
        h = self.H * float(self.mode.thickness_stretch(lam))
        return max(1.2 * V / (h * self._factor(lam)), 1e3)

    def _factor(self, lam: float) -> float:
        lam_eq = float(equivalent_biaxial_stretch(self.mode.thickness_stretch(lam)))
        return float(strength_factor(self.spec, self.H, lam_eq))

    def _apply_population(self) -> None:
        """The system's active fractions and standing (hard) channels from the population; the weakest
        intact spot of each segment."""
        pop, sysm = self.pop, self.system
        active = np.maximum(pop.active_area_m2 / np.asarray(pop.segment_areas_m2), MIN_ACTIVE_FRACTION)
        for j in range(self.N):
            sysm.set_active_fraction(j, float(active[j]))
            sysm.set_channel(j, 0.0)
        hard = np.flatnonzero(pop.state == 2)
        for k in hard:
            sysm.set_channel(int(pop.segment[k]), self.g_ch)
        self._hard_segments = {int(pop.segment[k]) for k in hard}
        self._update_weakest()

    def _update_weakest(self) -> None:
        pop = self.pop
        self._weakest[:] = -1
        intact = np.flatnonzero(pop.state == 0)
        for k in intact[::-1]:  # ascending strengths: the first intact one of each segment wins
            self._weakest[int(pop.segment[k])] = k

    # -- signals -----------------------------------------------------------------------------------------------
    def _fields(self, y) -> tuple[np.ndarray, float]:
        """(|v_j| / (h f), the reference-state field of each segment [V/m]; lam)."""
        sysm = self.system
        lam = float(y[sysm.iL]) + sysm.lam0
        w = sysm._P[sysm._P.size - self.N:]
        v = y[sysm.sU] * (sysm.c0 / float(self.mode.cap(lam))) / w
        h = self.H * float(self.mode.thickness_stretch(lam))
        return np.abs(v) / (h * self._factor(lam)), lam

    def roots(self, t: float, y, out: np.ndarray) -> None:
        """IDA's root functions (direction +1): formation per idle segment, clearing per conducting one, the
        cutoff last."""
        E, _ = self._fields(y)
        sB = self.system.sB
        for j in range(self.N):
            if j in self._open:
                _, W0, _ = self._open[j]
                out[j] = (y[sB.start + j] - W0) / self.U_c - 1.0
            elif self._weakest[j] >= 0 and j not in self._hard_segments:
                out[j] = E[j] / self.pop.reference_strength_V_per_m[self._weakest[j]] - 1.0
            else:
                out[j] = -1.0
        out[self.N] = float(E.max()) / self.pop.cutoff_V_per_m - 1.0

    def deadline(self) -> float:
        """The earliest clearing deadline of a conducting channel [s]."""
        return min((sp.time_s + self.spec.clearing_time_s for sp, _, _ in self._open.values()), default=math.inf)

    # -- transitions ----------------------------------------------------------------------------------------------
    def on_roots(self, t: float, y, fired) -> bool:
        sysm = self.system
        changed = False
        E, lam = self._fields(y)
        sB = sysm.sB
        for j in np.nonzero(np.asarray(fired)[:self.N])[0]:
            j = int(j)
            if j in self._open:
                self._clear(t, y, j, lam)
            else:
                k = int(self._weakest[j])
                h = self.H * float(self.mode.thickness_stretch(lam))
                w = sysm._P[sysm._P.size - self.N + j]
                v = float(y[sysm.sU.start + j]) * sysm.c0 / float(self.mode.cap(lam)) / w
                sp = Spike(self.run, t, j, abs(v) / h, self.g_ch * abs(v))
                self._open[j] = (sp, float(y[sB.start + j]), float(y[sB.start + self.N + j]))
                sysm.set_channel(j, self.g_ch)
                self._forming_spot[j] = k
            changed = True
        if np.asarray(fired)[self.N]:
            self.pop = self.pop.extend(2.0 * self.pop.cutoff_V_per_m)
            self._update_weakest()
            changed = True
        return changed

    def _clear(self, t: float, y, j: int, lam: float) -> None:
        """Channel ``j`` dissipated the clearing energy: it opens and its patch of electrode is gone."""
        sysm = self.system
        sp, W0, Q0 = self._open.pop(j)
        sB = sysm.sB
        sp.energy_J = float(y[sB.start + j]) - W0
        sp.charge_C = float(y[sB.start + self.N + j]) - Q0
        sp.opening_time_s = t - sp.time_s
        sysm.set_channel(j, 0.0)
        R_sq, _ = sysm.sheet(lam, max(sysm.lam_max, lam))
        a = cleared_area_m2(self.spec, float(R_sq))
        a_ref = a / float(self.mode.area_stretch(lam))
        k = self._forming_spot.pop(j)
        w_old = float(sysm._P[sysm._P.size - self.N + j])
        self.pop = self.pop.with_cleared(k, a_ref)
        # a fully cleared segment keeps a vestige of its electrode (MIN_ACTIVE_FRACTION): the line stays
        # connected through it and its voltage stays defined; no spot of it can fail any more
        w_new = max(float(self.pop.active_area_m2[j] / self.pop.segment_areas_m2[j]), MIN_ACTIVE_FRACTION)
        sp.cleared_area_m2 = a
        sysm.set_active_fraction(j, w_new)
        self.spikes.append(sp)
        self.fractions.append((t, j, w_new))
        self._pending.append((j, w_old, w_new))
        self._update_weakest()

    def on_time(self, t: float, y, eps: float) -> bool:
        """A conducting channel that has not cleared within the clearing time: hard breakdown."""
        changed = False
        for j, (sp, W0, Q0) in list(self._open.items()):
            if sp.time_s + self.spec.clearing_time_s <= t + eps:
                sB = self.system.sB
                sp.energy_J = float(y[sB.start + j]) - W0
                sp.charge_C = float(y[sB.start + self.N + j]) - Q0
                sp.hard = True
                del self._open[j]
                self.pop = self.pop.with_hard(self._forming_spot.pop(j))
                self._hard_segments.add(j)
                self.spikes.append(sp)
                self.events.append(("hard_breakdown", t, j))
                self.stop = self.stop or self.spec.on_hard_breakdown == "stop"
                self._update_weakest()
                changed = True
        return changed

    def settle(self, t: float, y) -> bool:
        return False

    def apply_to_state(self, y: np.ndarray) -> np.ndarray:
        """The state after the clearings just taken: a cleared patch leaves with its share of the charge (the
        segment's voltage is kept) and the energy it held joins the breakdown ledger and the channel's
        quadrature."""
        sysm = self.system
        for j, w_old, w_new in self._pending:
            u_old = float(y[sysm.sU.start + j])
            u_new = u_old * w_new / w_old
            lam = float(y[sysm.iL]) + sysm.lam0
            v = u_old * sysm.c0 / float(self.mode.cap(lam)) / w_old
            removed = 0.5 * sysm.C0 * (u_old - u_new) * v
            y[sysm.sU.start + j] = u_new
            if sysm.ledger:
                y[sysm.sQ.start + sysm.ledger_names.index("D_breakdown")] += removed
            y[sysm.sB.start + j] += removed
        self._pending.clear()
        return y

    # -- report ---------------------------------------------------------------------------------------------------
    def report(self) -> dict:
        """The solution's ``breakdown`` entry: spikes, the active fractions' history, the population."""
        return {"spikes": [s.to_dict() for s in self.spikes], "fractions": list(self.fractions),
                "population": self.pop, "open_channels": sorted(self._open)}
