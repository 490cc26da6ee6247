"""Proof testing at device level, independent of the DAE (MODEL.md section 8; seed Sec. V F, Fig. 13).

A device is a weak-spot population over its electroded area (:mod:`dynsim.breakdown.population`). A proof
test raises the field slowly to ``E_p``: every spot weaker than ``E_p`` fails in turn at its strength, in
order. Each failure discharges its segment through the channel (:class:`~dynsim.breakdown.clearing.RCSpike`,
the isolated segment: the line and the source feed it far slower than the channel drains it) and either
clears (soft: the cleared patch leaves the segment, and the spots under it are isolated) or stays (hard:
the device is shorted and lost, whatever ``on_hard_breakdown`` says, since a shorted film cannot be driven to
a higher field). The device's breakdown field is the field of its first spike: the weakest intact spot's
strength. After the test the survivors' breakdown fields follow the Weibull law truncated at ``E_p`` over
their remaining (active) area.

The film is clamped at an equibiaxial stretch ``lam`` during the test; its true field is ``V / h`` with
``h = H / lam**2``, and a segment's capacitance is ``eps (active reference area) lam**4 / H`` (MODEL.md
section 1, all layers of the segment together).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .clearing import cleared_area_m2, clearing_energy_J, clearing_outcome, segment_spike
from .population import Population, draw_spots, reference_field_V_per_m, strength_factor
from .spec import BreakdownSpec

EPS0_F_PER_M = 8.8541878128e-12


@dataclass(frozen=True)
class ClampedDevice:
    """The device a proof test acts on: geometry, dielectric and electrode (plain data).

    Attributes
    ----------
    area_m2 : float
        Electroded reference area, all layers together [m^2].
    segments : int
        Electrode segments (equal areas).
    thickness_m : float
        Reference layer thickness ``H`` [m].
    relative_permittivity : float
        ``eps_r`` [-].
    stretch : float
        Equibiaxial stretch the film is clamped at [-].
    sheet_resistance_ohm_per_sq : float
        Electrode sheet resistance at that stretch [ohm/sq] (sets the cleared area).
    """

    area_m2: float
    segments: int = 1
    thickness_m: float = 50e-6
    relative_permittivity: float = 3.0
    stretch: float = 1.0
    sheet_resistance_ohm_per_sq: float = 1e3

    @property
    def segment_areas_m2(self) -> tuple:
        return (self.area_m2 / self.segments,) * self.segments

    @property
    def current_thickness_m(self) -> float:
        return self.thickness_m / self.stretch**2

    def segment_capacitance_F(self, active_reference_area_m2: float) -> float:
        """``eps A lam**4 / H`` [F] for the active reference area of a segment."""
        return EPS0_F_PER_M * self.relative_permittivity * active_reference_area_m2 * self.stretch**4 / self.thickness_m


@dataclass(frozen=True)
class ProofRecord:
    """What one proof test did to one device.

    Attributes
    ----------
    spike_fields_V_per_m : ndarray
        True field of each spike, in order [V/m].
    spike_charges_C, spike_energies_J : ndarray
        Charge through and energy dissipated in each channel until it opened (within the clearing time for a
        hard one) [C], [J].
    hard : bool
        A channel could not clear: the device is shorted.
    cleared_area_m2 : float
        Total cleared reference area [m^2].
    capacitance_loss_fraction : float
        Cleared area over electroded area [-] (uniform stretch).
    """

    spike_fields_V_per_m: np.ndarray
    spike_charges_C: np.ndarray
    spike_energies_J: np.ndarray
    hard: bool
    cleared_area_m2: float
    capacitance_loss_fraction: float


def proof_test(population: Population, device: ClampedDevice, proof_field_V_per_m: float) -> tuple[Population, ProofRecord]:
    """Raise the true field slowly to ``E_p``: every intact spot weaker than it fails, clearing or not.

    Returns the population after the test (carried to the next run) and the record. Stops at the first hard
    breakdown.
    """
    spec = population.spec
    factor = float(strength_factor(spec, device.thickness_m, device.stretch))
    pop = population.extend(float(reference_field_V_per_m(spec, proof_field_V_per_m, device.thickness_m, device.stretch)))
    u_c = clearing_energy_J(spec)
    patch_ref = None
    fields, charges, energies = [], [], []
    hard = False
    while True:
        i = pop.weakest_intact()
        if i is None or pop.reference_strength_V_per_m[i] * factor > proof_field_V_per_m:
            break
        e = float(pop.reference_strength_V_per_m[i] * factor)
        seg = int(pop.segment[i])
        spike = segment_spike(spec, device.segment_capacitance_F(float(pop.active_area_m2[seg])),
                              e * device.current_thickness_m)
        outcome = clearing_outcome(spike, u_c, spec.clearing_time_s)
        fields.append(e)
        charges.append(outcome.charge_C)
        energies.append(min(outcome.clearing_energy_J, outcome.energy_within_clearing_time_J))
        if not outcome.soft:
            pop = pop.with_hard(i)
            hard = True
            break
        if patch_ref is None:  # current-configuration patch to reference area
            patch_ref = cleared_area_m2(spec, device.sheet_resistance_ohm_per_sq) / device.stretch**2
        pop = pop.with_cleared(i, patch_ref)
    cleared = float(pop.cleared_area_m2.sum() - population.cleared_area_m2.sum())
    record = ProofRecord(np.asarray(fields), np.asarray(charges), np.asarray(energies), hard, cleared,
                         float(pop.cleared_area_m2.sum()) / pop.area_m2)
    return pop, record


def breakdown_field_V_per_m(population: Population, thickness_m: float, stretch: float = 1.0) -> float:
    """The device's breakdown field: the weakest intact spot's true-field strength [V/m].

    If no intact spot has been drawn yet, the population is extended (on a copy: ``population`` is unchanged)
    until one is; the value is the one a later extension reveals, since extension is exact.
    """
    pop, i = population.reveal_weakest_intact()
    return float(pop.reference_strength_V_per_m[i] * strength_factor(pop.spec, thickness_m, stretch))


@dataclass(frozen=True)
class MonteCarloResult:
    """Breakdown-field distributions of many devices before and after a proof test.

    Attributes
    ----------
    proof_field_V_per_m : float
        The proof field [V/m].
    breakdown_field_before_V_per_m : ndarray
        Every device's breakdown field before the test [V/m].
    survived : ndarray of bool
        The device came through the test without a hard breakdown.
    breakdown_field_after_V_per_m : ndarray
        The survivors' breakdown fields after the test [V/m] (all above ``E_p``).
    active_area_after_m2 : ndarray
        The survivors' electroded area left [m^2] (the area of their truncated law).
    spikes : ndarray of int
        Spikes of each device during the test.
    cleared_area_m2, capacitance_loss_fraction : ndarray
        Each device's cleared reference area [m^2] and the fraction of its capacitance lost [-].
    """

    proof_field_V_per_m: float
    breakdown_field_before_V_per_m: np.ndarray
    survived: np.ndarray
    breakdown_field_after_V_per_m: np.ndarray
    active_area_after_m2: np.ndarray
    spikes: np.ndarray
    cleared_area_m2: np.ndarray
    capacitance_loss_fraction: np.ndarray

    @property
    def yield_fraction(self) -> float:
        """Fraction of devices that survived the test [-]."""
        return float(np.mean(self.survived))


def monte_carlo(spec: BreakdownSpec, area_m2: float, n_devices: int, E_proof_V_per_m: float,
                seed: int | Sequence[int] | None = None, *, device: ClampedDevice | None = None) -> MonteCarloResult:
    """Proof-test ``n_devices`` devices of electroded area ``area_m2`` to ``E_p``, reproducibly.

    Device ``k`` draws its population from the seed ``(seed, k)`` (default ``seed = spec.seed``), so a device
    is the same whatever ``n_devices`` is.

    Parameters
    ----------
    spec : BreakdownSpec
        Weak-spot law, channel and clearing.
    area_m2 : float
        Electroded reference area of a device [m^2].
    n_devices : int
        Devices simulated.
    E_proof_V_per_m : float
        Proof field (true field) [V/m].
    seed : int or sequence of int, optional
        Base seed (default ``spec.seed``).
    device : ClampedDevice, optional
        Segments, thickness, permittivity, stretch and sheet resistance (default: one segment,
        ``H = spec.reference_thickness_m``, ``eps_r = 3``, stretch 1, 1 kOhm/sq); its area is replaced by
        ``area_m2``.
    """
    if n_devices < 1:
        raise ValueError(f"n_devices must be >= 1, got {n_devices}")
    base = spec.seed if seed is None else seed
    base = list(base) if isinstance(base, (list, tuple)) else [int(base)]
    dev = device or ClampedDevice(area_m2, thickness_m=spec.reference_thickness_m)
    if dev.area_m2 != area_m2:
        dev = ClampedDevice(area_m2, dev.segments, dev.thickness_m, dev.relative_permittivity, dev.stretch,
                            dev.sheet_resistance_ohm_per_sq)
    peak_ref = float(reference_field_V_per_m(spec, E_proof_V_per_m, dev.thickness_m, dev.stretch))
    before = np.empty(n_devices)
    survived = np.zeros(n_devices, dtype=bool)
    spikes = np.zeros(n_devices, dtype=np.int64)
    cleared = np.zeros(n_devices)
    loss = np.zeros(n_devices)
    after, active = [], []
    for k in range(n_devices):
        pop = draw_spots(spec, dev.segment_areas_m2, peak_ref, seed=base + [k])
        before[k] = breakdown_field_V_per_m(pop, dev.thickness_m, dev.stretch)
        pop, rec = proof_test(pop, dev, E_proof_V_per_m)
        spikes[k] = rec.spike_fields_V_per_m.size
        cleared[k] = rec.cleared_area_m2
        loss[k] = rec.capacitance_loss_fraction
        survived[k] = not rec.hard
        if not rec.hard:
            after.append(breakdown_field_V_per_m(pop, dev.thickness_m, dev.stretch))
            active.append(float(pop.active_area_m2.sum()))
    return MonteCarloResult(float(E_proof_V_per_m), before, survived, np.asarray(after), np.asarray(active),
                            spikes, cleared, loss)


def median_ranks(n: int) -> np.ndarray:
    """Bernard's median-rank estimate of the CDF at the sorted samples, ``(i - 0.3) / (n + 0.4)``."""
    return (np.arange(1, n + 1) - 0.3) / (n + 0.4)


def weibull_coordinates(fields_V_per_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ln E, ln(-ln(1 - F)))`` of a sample for a Weibull plot (``E`` in V/m, ``F`` by median ranks)."""
    e = np.sort(np.asarray(fields_V_per_m, dtype=float))
    f = median_ranks(e.size)
    return np.log(e), np.log(-np.log1p(-f))
