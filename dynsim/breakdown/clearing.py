"""Self-clearing in closed form: clearing energy, cleared area, the hard-breakdown criterion, one RC spike
(MODEL.md section 8; seed Sec. V F).

Laws (reference points in :mod:`dynsim.breakdown.spec`):

- clearing energy ``U_c = 10 uJ (t_e / 20 nm)**2``: the energy evaporates the electrode over the cleared
  area, ``U ~ S_c t_e``, and ``S_c ~ t_e`` (seed Sec. V F), so ``U ~ t_e**2``; 10 uJ is the middle of the
  5-15 uJ per event of metallized film capacitors;
- cleared area ``S_c = 1 mm**2 (1 kOhm/sq / R_sq)``, current configuration: proportional to the sheet
  conductivity (seed Sec. V F: ``S_c ~ sigma``), anchored at the seed's millimetre-scale patches on CNT
  electrodes;
- hard breakdown: clearing is a thermal event that must be over before the heat spreads; film capacitors
  clear within ~10 us. The channel clears if the energy it dissipates within ``clearing_time_s`` of forming
  reaches ``U_c``; otherwise the local discharge is exhausted first, the channel survives as a permanent
  short, and that is hard breakdown. For a segment of capacitance ``C`` at voltage ``V`` that discharges
  faster than the clearing time, the criterion is ``C V**2 / 2 >= U_c``: an electrode thicker than
  ``t_e* = 20 nm sqrt(C V**2 / 2 / 10 uJ)`` (:func:`hard_breakdown_thickness_m`), or a film at a field
  too low to hold that energy, fails hard (the "minimum clearing voltage" of self-healing capacitors).

:class:`RCSpike` is one spike in closed form: the segment capacitance, charged to ``V0``, discharges through
the channel ``R_ch`` while a source ``V_s`` feeds it through ``R_f`` (``R_f = inf``: the isolated segment).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..roots import bracketed_root
from .spec import (CLEARED_AREA_REF_M2, CLEARED_AREA_SHEET_RESISTANCE_REF_OHM_PER_SQ, CLEARING_ENERGY_REF_J,
                   CLEARING_THICKNESS_REF_M, BreakdownSpec)


def clearing_energy_law_J(electrode_thickness_m: float) -> float:
    """``U_c = 10 uJ (t_e / 20 nm)**2`` [J] (seed Sec. V F: ``U ~ t_e**2``)."""
    return CLEARING_ENERGY_REF_J * (electrode_thickness_m / CLEARING_THICKNESS_REF_M) ** 2


def clearing_energy_J(spec: BreakdownSpec) -> float:
    """The scene's clearing energy [J]: ``breakdown.clearing_energy_J`` or the thickness law."""
    if spec.clearing_energy_J is not None:
        return float(spec.clearing_energy_J)
    return clearing_energy_law_J(spec.electrode_thickness_m)


def cleared_area_law_m2(sheet_resistance_ohm_per_sq: float) -> float:
    """``S_c = 1 mm**2 (1 kOhm/sq / R_sq)`` [m^2], current configuration (seed Sec. V F: ``S_c ~ sigma``)."""
    return CLEARED_AREA_REF_M2 * CLEARED_AREA_SHEET_RESISTANCE_REF_OHM_PER_SQ / sheet_resistance_ohm_per_sq


def cleared_area_m2(spec: BreakdownSpec, sheet_resistance_ohm_per_sq: float) -> float:
    """Electrode area one clearing removes, current configuration [m^2].

    ``breakdown.cleared_area_m2`` if stated, else :func:`cleared_area_law_m2` at the electrode's sheet
    resistance at the time of the event. Divide by the area stretch ``lambda1 lambda2`` for the reference
    area; callers clip it to the segment's remaining area.

    Raises
    ------
    SceneError
        An ideal electrode (``R_sq = 0``) with the default law: its cleared area would be unbounded.
    """
    if spec.cleared_area_m2 is not None:
        return float(spec.cleared_area_m2)
    if not sheet_resistance_ohm_per_sq > 0.0:
        raise SceneError("electrodes.sheet_resistance_ohm_per_sq", sheet_resistance_ohm_per_sq,
                         "> 0 ohm/sq with [breakdown] unless breakdown.cleared_area_m2 is set",
                         "the cleared area scales with the sheet conductivity 1/R_sq")
    return cleared_area_law_m2(sheet_resistance_ohm_per_sq)


def hard_breakdown_thickness_m(available_energy_J: float) -> float:
    """Electrode thickness above which the default law's clearing energy exceeds the available energy [m]:
    ``t_e* = 20 nm sqrt(W / 10 uJ)``."""
    return CLEARING_THICKNESS_REF_M * math.sqrt(available_energy_J / CLEARING_ENERGY_REF_J)


@dataclass(frozen=True)
class RCSpike:
    """One soft-breakdown spike in closed form: a capacitor through a channel, optionally fed by a source.

    ``C dv/dt = (V_s - v) / R_f - v / R_ch``, ``v(0) = V0``, so
    ``v(t) = V_inf + (V0 - V_inf) exp(-t/tau)`` with ``tau = C R_f R_ch / (R_f + R_ch)`` and
    ``V_inf = V_s R_ch / (R_f + R_ch)`` (``R_f = inf``: ``tau = R_ch C``, ``V_inf = 0``).

    Parameters
    ----------
    capacitance_F : float
        Capacitance that discharges (a segment's, all layers) [F].
    initial_voltage_V : float
        Its voltage when the channel forms [V].
    channel_resistance_ohm : float
        Channel resistance ``R_ch`` [ohm].
    source_voltage_V : float
        Source feeding the capacitor [V] (ignored for ``R_f = inf``).
    feed_resistance_ohm : float
        Resistance between source and capacitor ``R_f`` [ohm] (``inf``: isolated).
    """

    capacitance_F: float
    initial_voltage_V: float
    channel_resistance_ohm: float
    source_voltage_V: float = 0.0
    feed_resistance_ohm: float = math.inf

    @property
    def isolated(self) -> bool:
        """No feed: the spike is the capacitor's own discharge."""
        return math.isinf(self.feed_resistance_ohm)

    @property
    def time_constant_s(self) -> float:
        """``tau = C (R_f || R_ch)`` [s]."""
        r, rf = self.channel_resistance_ohm, self.feed_resistance_ohm
        parallel = r if self.isolated else r * rf / (r + rf)
        return self.capacitance_F * parallel

    @property
    def final_voltage_V(self) -> float:
        """``V_inf = V_s R_ch / (R_f + R_ch)`` [V] (0 isolated)."""
        if self.isolated:
            return 0.0
        return self.source_voltage_V * self.channel_resistance_ohm / (self.feed_resistance_ohm + self.channel_resistance_ohm)

    @property
    def peak_current_A(self) -> float:
        """Channel current at formation, ``V0 / R_ch`` [A] (the largest: ``v`` decays monotonically)."""
        return self.initial_voltage_V / self.channel_resistance_ohm

    @property
    def total_charge_C(self) -> float:
        """Charge through the channel of the whole isolated spike, ``C V0`` [C] (``inf`` with a feed)."""
        return self.capacitance_F * self.initial_voltage_V if self.isolated else math.inf

    @property
    def total_energy_J(self) -> float:
        """Energy the whole isolated spike dissipates in the channel, ``C V0**2 / 2`` [J] (``inf`` with a feed
        that keeps a current flowing)."""
        if self.isolated or self.final_voltage_V == 0.0:
            d = self.initial_voltage_V - self.final_voltage_V
            return 0.5 * self.capacitance_F * d * d * (self.time_constant_s / (self.channel_resistance_ohm * self.capacitance_F))
        return math.inf

    def voltage_V(self, t_s) -> np.ndarray:
        """Capacitor voltage ``v(t)`` [V]."""
        t = np.asarray(t_s, dtype=float)
        return self.final_voltage_V + (self.initial_voltage_V - self.final_voltage_V) * np.exp(-t / self.time_constant_s)

    def current_A(self, t_s) -> np.ndarray:
        """Channel current ``v(t) / R_ch`` [A]."""
        return self.voltage_V(t_s) / self.channel_resistance_ohm

    def charge_C(self, t_s) -> np.ndarray:
        """Charge through the channel from 0 to ``t`` [C]:
        ``(V_inf t + (V0 - V_inf) tau (1 - exp(-t/tau))) / R_ch``."""
        t = np.asarray(t_s, dtype=float)
        tau, vi, d = self.time_constant_s, self.final_voltage_V, self.initial_voltage_V - self.final_voltage_V
        return (vi * t - d * tau * np.expm1(-t / tau)) / self.channel_resistance_ohm

    def energy_J(self, t_s) -> np.ndarray:
        """Energy dissipated in the channel from 0 to ``t`` [J]:
        ``(V_inf**2 t + 2 V_inf D tau (1 - e^(-t/tau)) + D**2 tau/2 (1 - e^(-2t/tau))) / R_ch``, ``D = V0 - V_inf``."""
        t = np.asarray(t_s, dtype=float)
        tau, vi, d = self.time_constant_s, self.final_voltage_V, self.initial_voltage_V - self.final_voltage_V
        return (vi * vi * t - 2.0 * vi * d * tau * np.expm1(-t / tau)
                - 0.5 * d * d * tau * np.expm1(-2.0 * t / tau)) / self.channel_resistance_ohm

    def source_charge_C(self, t_s) -> np.ndarray:
        """Charge delivered by the source through ``R_f`` from 0 to ``t`` [C] (0 isolated)."""
        t = np.asarray(t_s, dtype=float)
        if self.isolated:
            return np.zeros_like(t)
        tau, vi, d = self.time_constant_s, self.final_voltage_V, self.initial_voltage_V - self.final_voltage_V
        return ((self.source_voltage_V - vi) * t + d * tau * np.expm1(-t / tau)) / self.feed_resistance_ohm

    def time_to_energy_s(self, energy_J: float) -> float:
        """When the channel has dissipated ``energy_J`` [s]; ``inf`` if it never does.

        Isolated: ``t = -(tau/2) ln(1 - U / (C V0**2/2))``; the charge then passed is
        ``C V0 (1 - sqrt(1 - U / (C V0**2/2)))``.
        """
        if energy_J <= 0.0:
            return 0.0
        total = self.total_energy_J
        if energy_J >= total:
            return math.inf
        tau = self.time_constant_s
        if self.isolated:
            return -0.5 * tau * math.log1p(-energy_J / total)
        hi = tau
        while float(self.energy_J(hi)) < energy_J:
            hi *= 2.0
        return bracketed_root(lambda t: float(self.energy_J(t)) - energy_J, 0.0, hi, xtol=1e-15 * hi, rtol=1e-14)


def segment_spike(spec: BreakdownSpec, capacitance_F: float, voltage_V: float, source_voltage_V: float = 0.0,
                  feed_resistance_ohm: float = math.inf) -> RCSpike:
    """The spike of a segment of capacitance ``C`` at voltage ``V`` through the scene's channel resistance."""
    return RCSpike(capacitance_F, voltage_V, spec.channel_resistance_ohm, source_voltage_V, feed_resistance_ohm)


@dataclass(frozen=True)
class ClearingOutcome:
    """What a channel does: clear (soft breakdown) or stay (hard breakdown).

    Attributes
    ----------
    soft : bool
        The channel dissipated the clearing energy within the clearing time and opened.
    energy_within_clearing_time_J : float
        Energy the channel dissipates within ``clearing_time_s`` of forming [J].
    clearing_energy_J : float
        The energy needed [J].
    opening_time_s : float
        When the channel opens after forming [s] (``inf`` for a hard breakdown).
    charge_C : float
        Charge through the channel until it opens (within the clearing time for a hard one) [C].
    """

    soft: bool
    energy_within_clearing_time_J: float
    clearing_energy_J: float
    opening_time_s: float
    charge_C: float


def clearing_outcome(spike: RCSpike, clearing_energy_J: float, clearing_time_s: float) -> ClearingOutcome:
    """The hard-breakdown criterion: soft iff the channel dissipates ``U_c`` within the clearing time."""
    within = float(spike.energy_J(clearing_time_s))
    soft = within >= clearing_energy_J
    t_open = spike.time_to_energy_s(clearing_energy_J) if soft else math.inf
    charge = float(spike.charge_C(t_open if soft else clearing_time_s))
    return ClearingOutcome(soft, within, clearing_energy_J, t_open, charge)
