"""Soft breakdown: Weibull weak spots, self-clearing and proof testing (MODEL.md section 8; docs/breakdown.md).

- :mod:`.spec`: the ``[breakdown]`` scene section (:class:`BreakdownSpec`);
- :mod:`.population`: the weak-spot Poisson population, drawn lazily and extended exactly;
- :mod:`.clearing`: clearing energy, cleared area, the hard-breakdown criterion, one RC spike in closed form;
- :mod:`.proof`: device-level proof tests and their Monte Carlo;
- :mod:`.plots`: the Weibull plot.
"""

from .clearing import (ClearingOutcome, RCSpike, cleared_area_law_m2, cleared_area_m2, clearing_energy_J,
                       clearing_energy_law_J, clearing_outcome, hard_breakdown_thickness_m, segment_spike)
from .population import (CLEARED, HARD, INTACT, ISOLATED, STATE_NAMES, Population, characteristic_field_V_per_m,
                         cumulative_hazard, draw_spots, equivalent_biaxial_stretch, field_at_hazard,
                         reference_field_V_per_m, strength_factor, strength_V_per_m, weibull_cdf)
from .proof import (ClampedDevice, MonteCarloResult, ProofRecord, breakdown_field_V_per_m, monte_carlo,
                    proof_test, weibull_coordinates)
from .spec import MATERIAL_EXPONENTS, BreakdownSpec

__all__ = [
    "BreakdownSpec", "MATERIAL_EXPONENTS", "Population", "draw_spots", "strength_factor", "strength_V_per_m",
    "reference_field_V_per_m", "equivalent_biaxial_stretch", "cumulative_hazard", "field_at_hazard",
    "characteristic_field_V_per_m", "weibull_cdf", "INTACT", "CLEARED", "HARD", "ISOLATED", "STATE_NAMES",
    "RCSpike", "segment_spike", "ClearingOutcome", "clearing_outcome", "clearing_energy_J",
    "clearing_energy_law_J", "cleared_area_m2", "cleared_area_law_m2", "hard_breakdown_thickness_m",
    "ClampedDevice", "ProofRecord", "MonteCarloResult", "proof_test", "monte_carlo", "breakdown_field_V_per_m",
    "weibull_coordinates",
]
