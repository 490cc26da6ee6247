"""The weak-spot population of a device: a Poisson process in strength, revealed lazily (MODEL.md section 8).

Weibull statistics (seed Eq. 30-32) say that the spots weaker than ``E`` on an area ``A`` form a Poisson
population of mean ``Lambda(E) = (A / A_ref) (E / E0)**beta`` (the cumulative hazard). In the coordinate
``Lambda`` the spots are a *unit-rate* Poisson process, so they are drawn as the running sum of independent
``Exp(1)`` gaps and mapped back by ``E = E0 (Lambda A_ref / A)**(1/beta)``. Consequences:

- only the spots weaker than the run's peak field are drawn (the lazy draw): their count is
  ``Poisson(Lambda(E_peak))`` and, given the count, their strengths are i.i.d. with the truncated law
  ``(E / E_peak)**beta``; nothing above the peak is computed;
- :meth:`Population.extend` continues the same sums from the same random streams, so a population revealed
  up to ``E1`` and then extended to ``E2`` holds exactly the spots of one draw up to ``E2`` (sample by
  sample, not only in law): the population is one Poisson process however it was revealed;
- the weakest spot has ``Lambda_1 ~ Exp(1)``: the two-parameter Weibull law of the device's breakdown field,
  with the characteristic field ``E0 (A_ref / A)**(1/beta)`` (seed Eq. 32).

Strengths are stored at the reference state (layer thickness ``H_ref``, stretch 1); :func:`strength_factor`
gives ``(H / H_ref)**-a lam**g`` for a layer of reference thickness ``H`` at equibiaxial stretch ``lam``.
Spots are material points: their number is set by the reference (undeformed) area, and the stretch law
``lam**g`` is the measured total effect of stretching. Every spot is placed in an electrode segment with
probability proportional to the segment's reference area.

Self-clearing removes electrode area around a failed spot; the other spots of that segment that lie under
the cleared patch see no field any more ("isolated"). For a Poisson population a patch of area ``a`` placed
at one of its points covers each other point independently with probability ``a / (active area)``, so the
isolation is an independent thinning: the surviving population stays Poisson with the active area.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .spec import BreakdownSpec

INTACT, CLEARED, HARD, ISOLATED = 0, 1, 2, 3
#: Names of the spot states, indexed by the state code.
STATE_NAMES = ("intact", "cleared", "hard", "isolated")

_STREAMS = 3  # hazard gaps, segment choice, isolation under cleared patches


# -- the strength law -----------------------------------------------------------------------------------------
def strength_factor(spec: BreakdownSpec, thickness_m: float, stretch: float | np.ndarray = 1.0) -> float | np.ndarray:
    """``(H / H_ref)**(-a) * lam**g``: a spot's strength relative to its reference strength (MODEL.md section 8).

    Parameters
    ----------
    spec : BreakdownSpec
        Gives ``H_ref`` and the exponents ``a``, ``g``.
    thickness_m : float
        Reference (unstretched) thickness ``H`` of the layer [m]. The stretch's thinning is part of
        ``lam**g`` (the seed's stretch law was measured on stretched films), so ``H`` is not the current
        thickness.
    stretch : float or ndarray
        Equibiaxial in-plane stretch ``lam`` [-]; for another mode pass :func:`equivalent_biaxial_stretch`.
    """
    return (thickness_m / spec.reference_thickness_m) ** (-spec.a) * np.asarray(stretch, dtype=float) ** spec.g


def equivalent_biaxial_stretch(thickness_stretch: float | np.ndarray) -> float | np.ndarray:
    """The equibiaxial stretch with the same thinning, ``lambda3**(-1/2)``, for the stretch law of other modes.

    The seed's ``lam**g`` is stated for equibiaxially stretched films; in pure shear (``lambda3 = 1/lam``)
    this maps the film to the equibiaxial one of equal thickness (our choice, documented in docs/breakdown.md).
    """
    return np.asarray(thickness_stretch, dtype=float) ** -0.5


def strength_V_per_m(spec: BreakdownSpec, reference_strength_V_per_m, thickness_m: float,
                     stretch: float | np.ndarray = 1.0):
    """True-field strength [V/m] of spots of the given reference strengths, on a layer of reference thickness
    ``thickness_m`` at equibiaxial stretch ``stretch``: ``E_B = E_ref (H/H_ref)**-a lam**g``."""
    return np.asarray(reference_strength_V_per_m, dtype=float) * strength_factor(spec, thickness_m, stretch)


def reference_field_V_per_m(spec: BreakdownSpec, true_field_V_per_m, thickness_m: float,
                            stretch: float | np.ndarray = 1.0):
    """A true field mapped to the reference state [V/m]: a spot fails when this reaches its reference strength.

    The peak of this over a run is the ``peak_field_V_per_m`` that :func:`draw_spots` needs.
    """
    return np.asarray(true_field_V_per_m, dtype=float) / strength_factor(spec, thickness_m, stretch)


# -- the Weibull law ------------------------------------------------------------------------------------------
def cumulative_hazard(spec: BreakdownSpec, area_m2, field_V_per_m) -> np.ndarray:
    """``Lambda(E) = (A / A_ref) (E / E0)**beta``: the mean number of spots weaker than ``E`` (reference state).

    Computed through logarithms, so ``beta`` in the hundreds does not overflow.
    """
    e = np.asarray(field_V_per_m, dtype=float)
    with np.errstate(divide="ignore"):
        log_h = np.log(np.asarray(area_m2, dtype=float) / spec.reference_area_m2) + spec.beta * np.log(e / spec.E0_V_per_m)
    return np.exp(log_h)


def field_at_hazard(spec: BreakdownSpec, area_m2: float, hazard) -> np.ndarray:
    """The inverse of :func:`cumulative_hazard`: ``E = E0 (Lambda A_ref / A)**(1/beta)`` [V/m]."""
    return spec.E0_V_per_m * (np.asarray(hazard, dtype=float) * spec.reference_area_m2 / area_m2) ** (1.0 / spec.beta)


def characteristic_field_V_per_m(spec: BreakdownSpec, area_m2: float, thickness_m: float | None = None,
                                 stretch: float = 1.0) -> float:
    """The 63 % failure field of an area ``A``: ``E0 (A_ref / A)**(1/beta)`` times the strength factor [V/m]
    (seed Eq. 32)."""
    h = spec.reference_thickness_m if thickness_m is None else thickness_m
    return float(field_at_hazard(spec, area_m2, 1.0) * strength_factor(spec, h, stretch))


def weibull_cdf(spec: BreakdownSpec, area_m2, field_V_per_m, thickness_m: float | None = None,
                stretch: float = 1.0, proof_field_V_per_m: float = 0.0):
    """Probability that the weakest spot of an area fails at or below ``E`` (true field) [-].

    ``P = 1 - exp(-(A/A_ref) ((E/eta)**beta - (E_p/eta)**beta))`` for ``E >= E_p``, ``eta = E0 x factor``:
    the two-parameter Weibull law (``E_p = 0``, seed Eq. 30) or, after a proof test to ``E_p`` that consumed
    every spot below it, the truncated law of the survivors (0 below ``E_p``).
    """
    h = spec.reference_thickness_m if thickness_m is None else thickness_m
    factor = float(strength_factor(spec, h, stretch))
    e = np.maximum(np.asarray(field_V_per_m, dtype=float), proof_field_V_per_m) / factor
    excess = cumulative_hazard(spec, area_m2, e) - cumulative_hazard(spec, area_m2, proof_field_V_per_m / factor)
    return -np.expm1(-excess)


# -- the population -------------------------------------------------------------------------------------------
def _seed_sequence(seed: int | Sequence[int]) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed)


@dataclass(frozen=True, eq=False)  # arrays: compare populations field by field, not with ==
class Population:
    """The weak spots of one device revealed up to ``cutoff_V_per_m``: plain data, carried from run to run.

    Every spot with a reference strength below the cutoff is present, sorted by strength. Methods never
    change a population; they return a new one.

    Attributes
    ----------
    spec : BreakdownSpec
        The Weibull parameters and exponents.
    segment_areas_m2 : tuple of float
        Reference area of each electrode segment [m^2] (all layers of a segment together).
    cutoff_V_per_m : float
        Reference strength below which every spot has been drawn [V/m].
    reference_strength_V_per_m : ndarray
        Strength of each spot at the reference state, ascending [V/m].
    segment : ndarray of int
        Segment of each spot.
    state : ndarray of int8
        ``INTACT``, ``CLEARED`` (failed softly, electrode cleared), ``HARD`` (a permanent channel) or
        ``ISOLATED`` (under another spot's cleared patch: no field).
    cleared_area_m2 : ndarray
        Cleared electrode area of each segment, reference configuration [m^2].
    """

    spec: BreakdownSpec
    segment_areas_m2: tuple
    cutoff_V_per_m: float
    reference_strength_V_per_m: np.ndarray
    segment: np.ndarray
    state: np.ndarray
    cleared_area_m2: np.ndarray
    # Random streams (bit-generator states, plain dicts) and the spots drawn past the cutoff, so that
    # extension continues the same process exactly.
    _streams: tuple = field(repr=False, default=())
    _last_hazard: float = field(repr=False, default=0.0)
    _pending_hazard: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    _pending_u: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    # -- derived --------------------------------------------------------------------------------------------
    @property
    def area_m2(self) -> float:
        """Total reference area [m^2]."""
        return float(sum(self.segment_areas_m2))

    @property
    def active_area_m2(self) -> np.ndarray:
        """Electroded area left in each segment, reference configuration [m^2]."""
        return np.asarray(self.segment_areas_m2, dtype=float) - self.cleared_area_m2

    @property
    def intact(self) -> np.ndarray:
        """Mask of the spots that can still fail."""
        return self.state == INTACT

    def counts(self) -> dict[str, int]:
        """Number of spots in each state."""
        return {name: int(np.count_nonzero(self.state == code)) for code, name in enumerate(STATE_NAMES)}

    def strengths_V_per_m(self, thickness_m: float, stretch: float = 1.0) -> np.ndarray:
        """True-field strength of every spot on a layer of reference thickness ``H`` at stretch ``lam`` [V/m]."""
        return strength_V_per_m(self.spec, self.reference_strength_V_per_m, thickness_m, stretch)

    # -- revealing more spots ---------------------------------------------------------------------------------
    def extend(self, peak_field_V_per_m: float) -> "Population":
        """The same population revealed up to a higher reference-state field [V/m] (no change if lower).

        The new spots are the next points of the same Poisson process (the same random streams), so the
        result equals a single draw up to ``peak_field_V_per_m``. A new spot in a segment with cleared area
        is isolated with probability (cleared area) / (segment area).
        """
        if not peak_field_V_per_m > self.cutoff_V_per_m:
            return self
        spec = self.spec
        area = self.area_m2
        hazard_cut = float(cumulative_hazard(spec, area, peak_field_V_per_m))
        _check_count(spec, area, peak_field_V_per_m, hazard_cut - float(cumulative_hazard(spec, area, self.cutoff_V_per_m)))
        gens = [_generator(s) for s in self._streams]
        hz, us, last = self._pending_hazard, self._pending_u, self._last_hazard
        while last <= hazard_cut:
            # Chunks only bound the work; the values do not depend on them (sequential streams and sums).
            n = int(max(16, 1.2 * (hazard_cut - last) + 4.0 * math.sqrt(hazard_cut - last + 1.0)))
            gaps = -np.log1p(-gens[0].random(n))
            new = np.cumsum(np.concatenate(([last], gaps)))[1:]
            hz = np.concatenate((hz, new))
            us = np.concatenate((us, gens[1].random(n)))
            last = float(new[-1])
        take = int(np.searchsorted(hz, hazard_cut, side="right"))
        new_strength = field_at_hazard(spec, area, hz[:take])
        bounds = np.cumsum(self.segment_areas_m2) / area
        new_segment = np.minimum(np.searchsorted(bounds, us[:take], side="right"), len(bounds) - 1)
        new_state = np.full(take, INTACT, dtype=np.int8)
        if take and np.any(self.cleared_area_m2 > 0.0):
            covered = (self.cleared_area_m2 / np.asarray(self.segment_areas_m2))[new_segment]
            new_state[gens[2].random(take) < covered] = ISOLATED
        return dataclasses.replace(
            self,
            cutoff_V_per_m=float(peak_field_V_per_m),
            reference_strength_V_per_m=np.concatenate((self.reference_strength_V_per_m, new_strength)),
            segment=np.concatenate((self.segment, new_segment)).astype(np.int64),
            state=np.concatenate((self.state, new_state)),
            cleared_area_m2=self.cleared_area_m2.copy(),
            _streams=tuple(g.bit_generator.state for g in gens),
            _last_hazard=last, _pending_hazard=hz[take:], _pending_u=us[take:])

    def weakest_intact(self) -> int | None:
        """Index of the weakest intact spot among those drawn, or ``None``."""
        idx = np.flatnonzero(self.state == INTACT)
        return int(idx[0]) if idx.size else None

    def reveal_weakest_intact(self) -> tuple["Population", int]:
        """The population extended until it holds an intact spot, and that spot's index.

        Each extension doubles the cumulative hazard revealed (at least one more spot expected), so this ends
        unless the whole electrode is cleared.
        """
        pop = self
        while True:
            i = pop.weakest_intact()
            if i is not None:
                return pop, i
            if not np.any(pop.active_area_m2 > 0.0):
                raise ValueError("no electroded area left: no spot can fail")
            hazard = float(cumulative_hazard(pop.spec, pop.area_m2, pop.cutoff_V_per_m))
            pop = pop.extend(float(field_at_hazard(pop.spec, pop.area_m2, 2.0 * hazard + 1.0)))

    # -- failures ---------------------------------------------------------------------------------------------
    def with_cleared(self, index: int, cleared_area_m2: float) -> "Population":
        """Spot ``index`` failed softly and cleared ``cleared_area_m2`` of its segment (reference configuration,
        clipped to the segment's active area); the segment's other intact spots under the patch are isolated
        (independently, with probability patch / active area)."""
        self._check_intact(index)
        seg = int(self.segment[index])
        active = float(self.active_area_m2[seg])
        patch = min(max(float(cleared_area_m2), 0.0), active)
        state = self.state.copy()
        state[index] = CLEARED
        gen = _generator(self._streams[2])
        others = np.flatnonzero((state == INTACT) & (self.segment == seg))
        if others.size and patch > 0.0:
            state[others[gen.random(others.size) < patch / active]] = ISOLATED
        cleared = self.cleared_area_m2.copy()
        cleared[seg] += patch
        return dataclasses.replace(self, state=state, cleared_area_m2=cleared,
                                   _streams=self._streams[:2] + (gen.bit_generator.state,))

    def with_hard(self, index: int) -> "Population":
        """Spot ``index`` failed and could not clear: a permanent channel (hard breakdown)."""
        self._check_intact(index)
        state = self.state.copy()
        state[index] = HARD
        return dataclasses.replace(self, state=state)

    def _check_intact(self, index: int) -> None:
        if not 0 <= index < self.state.size or self.state[index] != INTACT:
            raise ValueError(f"spot {index} is not an intact spot of this population")


def _generator(state: dict) -> np.random.Generator:
    bit = np.random.PCG64()
    bit.state = state
    return np.random.Generator(bit)


def _check_count(spec: BreakdownSpec, area_m2: float, peak: float, expected: float) -> None:
    if expected > spec.max_spots:
        from .spec import spec_error

        raise spec_error("max_spots", spec.max_spots,
                         f"at least the {expected:.3g} weak spots expected below {peak:.4g} V/m (reference state) "
                         f"on {area_m2:.4g} m^2 with E0 = {spec.E0_V_per_m:.4g} V/m, beta = {spec.beta:g}",
                         "raise max_spots, or the peak field is far beyond the film's strength")


def draw_spots(spec: BreakdownSpec, segment_areas_m2: Sequence[float], peak_field_V_per_m: float,
               seed: int | Sequence[int] | None = None) -> Population:
    """Draw the weak spots weaker than a peak field, reproducibly (MODEL.md section 8).

    Parameters
    ----------
    spec : BreakdownSpec
        Weibull parameters (``E0``, ``beta``, ``A_ref``) and exponents.
    segment_areas_m2 : sequence of float
        Reference electroded area of each segment [m^2] (for ``n`` layers, ``n`` times one layer's).
    peak_field_V_per_m : float
        Highest field of the run mapped to the reference state (:func:`reference_field_V_per_m`) [V/m]: only
        the spots weaker than this are drawn; :meth:`Population.extend` reveals more later.
    seed : int or sequence of int, optional
        Seed of the random streams (default ``spec.seed``); the same seed gives the same spots.

    Returns
    -------
    Population
        The spots, all intact, sorted by strength.
    """
    areas = tuple(float(a) for a in segment_areas_m2)
    if not areas or any(not (a > 0.0 and math.isfinite(a)) for a in areas):
        raise ValueError(f"segment areas must be positive and finite, got {segment_areas_m2!r}")
    if not (peak_field_V_per_m >= 0.0 and math.isfinite(peak_field_V_per_m)):
        raise ValueError(f"peak field must be finite and >= 0 V/m, got {peak_field_V_per_m!r}")
    streams = _seed_sequence(spec.seed if seed is None else seed).spawn(_STREAMS)
    empty = Population(spec=spec, segment_areas_m2=areas, cutoff_V_per_m=0.0,
                       reference_strength_V_per_m=np.zeros(0), segment=np.zeros(0, dtype=np.int64),
                       state=np.zeros(0, dtype=np.int8), cleared_area_m2=np.zeros(len(areas)),
                       _streams=tuple(np.random.PCG64(s).state for s in streams))
    return empty.extend(float(peak_field_V_per_m))
