"""The ``[breakdown]`` scene section: weak spots, channels, self-clearing and proof tests (MODEL.md section 8).

:class:`BreakdownSpec` is plain, frozen data (it pickles); :meth:`BreakdownSpec.from_table` builds it from a
TOML table and validates every key through :mod:`dynsim.params`, so a bad value raises
``SceneError("breakdown.<key>", value, valid range)`` and an unknown key suggests the closest name.

Strength law (MODEL.md section 8; seed Sec. IV C): a spot of reference strength ``E_ref`` (drawn from the
Weibull law at the reference thickness ``H_ref`` and stretch 1) has the strength

    E_B = E_ref (H / H_ref)**(-a) lam**g

on a layer of reference thickness ``H`` at equibiaxial stretch ``lam``. The material presets give the
seed's exponents: VHB ``a = 0.25, g = 0.63``; silicone ``a = 0.25, g = 0.77``. Without a material both
exponents are 0 (no dependence) unless stated.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..errors import SceneError
from ..params import build_section, check_section, param

#: Exponents of the strength law per material: thickness exponent ``a`` (``E_B ~ H**-a``) and stretch
#: exponent ``g`` (``E_B ~ lam**g``). Seed Sec. IV C: VHB ``E_B ~ t**-0.25`` and ``lam**0.63``; silicone
#: ``t**-0.25`` (the seed prints -0.25 for both) and ``lam**0.77``.
MATERIAL_EXPONENTS: dict[str, dict[str, float]] = {
    "vhb": {"thickness_exponent": 0.25, "stretch_exponent": 0.63},
    "silicone": {"thickness_exponent": 0.25, "stretch_exponent": 0.77},
}

#: Clearing-energy reference point: 10 uJ (the middle of the 5-15 uJ per event of metallized
#: film capacitors, MODEL.md section 8) for an electrode 20 nm thick (the aluminium metallization of such
#: films is 10-30 nm; the 20 nm pairing is our choice). U_c scales with the electrode thickness squared
#: (seed Sec. V F: U ~ S_c t_e with S_c ~ t_e).
CLEARING_ENERGY_REF_J = 10e-6
CLEARING_THICKNESS_REF_M = 20e-9

#: Cleared-area reference point: 1 mm**2 (the seed's "several mm**2 ... millimetres" for CNT electrodes,
#: Fig. 14b, Sec. V F) at a sheet resistance of 1 kOhm/sq (dynsim's default electrode). The area scales with
#: the sheet conductivity 1/R_sq (seed Sec. V F: S_c ~ sigma). The pairing of the two numbers is our choice.
CLEARED_AREA_REF_M2 = 1e-6
CLEARED_AREA_SHEET_RESISTANCE_REF_OHM_PER_SQ = 1e3


@dataclass(frozen=True)
class BreakdownSpec:
    """The ``[breakdown]`` section: weak-spot statistics, the channel, self-clearing and proof tests.

    Every field is SI with its unit in its name. Construct with :meth:`from_table` (TOML data) or directly;
    both validate. ``thickness_exponent`` and ``stretch_exponent`` left unset (``None``) take the
    ``material`` preset's value, or 0 without a material: read them resolved as :attr:`a` and :attr:`g`.
    """

    enabled: bool = param(False, doc="watch the weak spots in a transient: breakdown events, channels, "
                                     "self-clearing (the other keys are read only when true)")
    material: str | None = param(None, choices=tuple(MATERIAL_EXPONENTS), kind=str,
                                 doc="preset of the strength exponents (vhb: a 0.25, g 0.63; silicone: a 0.25, "
                                     "g 0.77; seed Sec. IV C)")
    E0_V_per_m: float = param(100e6, unit="V/m", lo=0.0, lo_open=True, hi=1e10,
                              doc="Weibull characteristic field at the reference area, thickness and stretch 1")
    beta: float = param(10.0, lo=0.0, lo_open=True, hi=1000.0, doc="Weibull modulus (seed Fig. 8: 8-34)")
    reference_area_m2: float = param(1e-4, unit="m^2", lo=0.0, lo_open=True, hi=1e4,
                                     doc="area A_ref at which E0 is the 63 % failure field")
    reference_thickness_m: float = param(50e-6, unit="m", lo=0.0, lo_open=True, hi=0.1,
                                         doc="layer thickness H_ref at which E0 holds")
    thickness_exponent: float | None = param(None, lo=0.0, hi=2.0, kind=float,
                                             doc="a in E_B ~ H**-a (default: the material's, else 0)")
    stretch_exponent: float | None = param(None, lo=0.0, hi=5.0, kind=float,
                                           doc="g in E_B ~ lam**g, lam the equibiaxial stretch "
                                               "(default: the material's, else 0)")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="seed of the weak-spot population (reproducible draws)")
    max_spots: int = param(100000, lo=1, hi=10**8,
                           doc="refuse a population expected to hold more spots than this below the peak field")
    channel_resistance_ohm: float = param(100.0, unit="ohm", lo=0.0, lo_open=True, hi=1e12,
                                          doc="resistance of a conducting breakdown channel")
    electrode_thickness_m: float = param(20e-9, unit="m", lo=0.0, lo_open=True, hi=1e-3,
                                         doc="thickness t_e of the electrode that clears (sets the clearing energy)")
    clearing_energy_J: float | None = param(None, unit="J", lo=0.0, lo_open=True, hi=1.0, kind=float,
                                            doc="energy a channel dissipates before it opens (default: 10 uJ "
                                                "(t_e / 20 nm)**2)")
    clearing_time_s: float = param(10e-6, unit="s", lo=0.0, lo_open=True, hi=1.0,
                                   doc="time within which the clearing energy must be dissipated, else the "
                                       "channel stays (hard breakdown; film capacitors clear within ~10 us)")
    cleared_area_m2: float | None = param(None, unit="m^2", lo=0.0, lo_open=True, hi=1.0, kind=float,
                                          doc="electrode area one clearing removes, current configuration "
                                              "(default: 1 mm^2 (1 kOhm/sq / R_sq))")
    on_hard_breakdown: str = param("stop", choices=("stop", "continue"),
                                   doc="a channel that cannot clear: end the run, or go on with it shorted")
    runs: int = param(1, lo=1, hi=10000,
                      doc="proof testing: times the scene's drive is run on the same device, the population "
                          "and cleared area carried from run to run")
    proof_field_V_per_m: float | None = param(None, unit="V/m", lo=0.0, lo_open=True, hi=1e11, kind=float,
                                              doc="Monte Carlo proof test: the proof field (default: the run's "
                                                  "peak true field)")
    monte_carlo_devices: int = param(0, lo=0, hi=10**7,
                                     doc="Monte Carlo of the proof test over this many devices (0: none)")

    def __post_init__(self) -> None:
        check_section(self, "breakdown")

    @classmethod
    def from_table(cls, table: dict[str, Any]) -> "BreakdownSpec":
        """Build and validate the section from a TOML table.

        Raises
        ------
        SceneError
            ``breakdown.<key>`` for an unknown key (with the closest names), a wrong type or a value out of
            range.
        """
        if isinstance(table, cls):
            return table
        return build_section(cls, table, "breakdown")

    def to_table(self) -> dict[str, Any]:
        """The keys as plain data (``None`` left out), the inverse of :meth:`from_table`."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    # -- resolved values ---------------------------------------------------------------------------------
    def _exponent(self, name: str) -> float:
        value = getattr(self, name)
        if value is not None:
            return float(value)
        return MATERIAL_EXPONENTS[self.material][name] if self.material else 0.0

    @property
    def a(self) -> float:
        """Thickness exponent ``a`` of ``E_B ~ H**-a`` (the stated value, the material's, else 0)."""
        return self._exponent("thickness_exponent")

    @property
    def g(self) -> float:
        """Stretch exponent ``g`` of ``E_B ~ lam**g`` (the stated value, the material's, else 0)."""
        return self._exponent("stretch_exponent")


def spec_error(key: str, value: object, valid: str, detail: str = "") -> SceneError:
    """A :class:`SceneError` for ``breakdown.<key>`` (for checks that need more than one key)."""
    return SceneError(f"breakdown.{key}", value, valid, detail)
