"""Driver topologies as presets (issue 10, item 3): parameters that expand to an element list with its
controller, and print as the netlist they stand for (:meth:`netlist`; :func:`parse_netlist` reads it back to
the same elements).

- :class:`DissipativeBaseline`: a kilovolt supply charges the actuator through a resistor, a second switch
  discharges it through another (a clock alternates them). Each cycle dissipates the stored energy twice:
  half of what the supply delivers is lost charging, the rest discharging (MODEL.md section 7).
- :class:`BuckBoost`: a bidirectional synchronous-bridge inductive stage between a kilovolt storage capacitor
  and the actuator. Charging: the high-side switch ramps the inductor current to the peak, the low-side diode
  freewheels it into the actuator until the current zero; discharging mirrors it through the low-side switch
  and the high-side diode back into the storage capacitor. Switches turn on at the current zero (boundary
  conduction) and the actuator voltage follows a reference (:func:`bcm_follower`).
- :class:`Flyback`: a bidirectional flyback from a 5-24 V supply through a coupled inductor with leakage, in
  peak-current mode with boundary conduction following a reference; RC snubbers across both switches take
  the leakage energy at each turn-off.

All names of elements are fixed (``XDEA`` is the actuator between ``tab`` and ground), so sweeps can address
them: ``i(L1)``, ``E_dissipated(RL1)``...
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ..errors import SceneError
from ..params import check_section
from ..scene import Drive
from .controllers import bcm_follower, clock
from .elements import (ActuatorPort, Capacitor, Circuit, Diode, DiodeModel, Inductor, Resistor, Switch, SwitchModel,
                       VoltageSource, transformer)
from .netlist import format_netlist


def trapezoid(high_V: float, frequency_Hz: float, rise_s: float, duty: float = 0.5) -> Drive:
    """A reference between 0 and ``high_V`` with linear edges of ``rise_s`` (high for ``duty`` of a period)."""
    d = Drive(waveform="square", bias_V=0.5 * high_V, amplitude_V=0.5 * high_V, frequency_Hz=frequency_Hz,
              rise_s=rise_s, duty=duty)
    check_section(d, "driver.reference")
    return d


def _check(obj, positive=(), non_negative=()) -> None:
    name = type(obj).__name__
    for k in positive:
        v = getattr(obj, k)
        if not (isinstance(v, (int, float)) and v > 0.0 and math.isfinite(v)):
            raise SceneError(f"driver.{k}", v, "0 < value < inf" + _unit(k), f"{name} preset")
    for k in non_negative:
        v = getattr(obj, k)
        if not (isinstance(v, (int, float)) and v >= 0.0 and math.isfinite(v)):
            raise SceneError(f"driver.{k}", v, "0 <= value < inf" + _unit(k), f"{name} preset")


def _unit(key: str) -> str:
    for suffix in ("V", "F", "H", "ohm", "A", "s", "Hz"):
        if key.endswith("_" + suffix):
            return f" [{suffix}]"
    return ""


class Preset:
    """Common: the circuit, its netlist and the plain-data parameters."""

    def circuit(self) -> Circuit:  # pragma: no cover - each preset defines it
        raise NotImplementedError

    def netlist(self) -> str:
        """The netlist this preset stands for (dynsim's SPICE subset)."""
        return format_netlist(self.circuit())

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class DissipativeBaseline(Preset):
    """Supply ``VSUP`` -> ``SCH`` -> ``RCH`` -> actuator; actuator -> ``SDIS`` -> ``RDIS`` -> ground.
    ``SCH`` closes for ``duty`` of each ``period_s``, ``SDIS`` for the rest."""

    supply_V: float = 2000.0
    charge_resistance_ohm: float = 100e3
    discharge_resistance_ohm: float = 100e3
    period_s: float = 20e-3
    duty: float = 0.5
    switch: SwitchModel = SwitchModel("SWHV", on_resistance_ohm=1.0, off_conductance_S=1e-12)

    def __post_init__(self) -> None:
        _check(self, positive=("supply_V", "charge_resistance_ohm", "discharge_resistance_ohm", "period_s"))

    def circuit(self) -> Circuit:
        sw = self.switch
        els = (VoltageSource("VSUP", "sup", "0", Drive(waveform="dc", amplitude_V=self.supply_V)),
               Switch("SCH", "sup", "ch", sw), Resistor("RCH", "ch", "tab", self.charge_resistance_ohm),
               ActuatorPort("XDEA", "tab", "0"),
               Switch("SDIS", "tab", "dis", sw), Resistor("RDIS", "dis", "0", self.discharge_resistance_ohm))
        ctl = clock("actuation", ("SCH",), self.period_s, self.duty, switches_low=("SDIS",))
        return Circuit(els, (ctl,), "dissipative baseline")


_HV_SWITCH = SwitchModel("SWHV", on_resistance_ohm=2.0, off_conductance_S=1e-10)
# switched diodes (smoothing 0): their knees are events, robust where inductor currents commutate
_HV_DIODE = DiodeModel("DHV", "drop", forward_V=1.0, on_resistance_ohm=2.0, off_conductance_S=1e-10, smoothing_V=0.0)


@dataclass(frozen=True)
class BuckBoost(Preset):
    """Storage ``CST`` (``st``) -> high side ``S1``/``D1`` -> switch node ``x`` -> ``L1`` -> actuator at ``tab``;
    low side ``S2``/``D2`` from ``x`` to ground. ``D1``, ``D2`` are the switches' body diodes."""

    storage_V: float = 2500.0
    storage_F: float = 100e-9
    inductance_H: float = 10e-3
    winding_resistance_ohm: float = 5.0
    peak_current_A: float = 0.05
    band_V: float = 50.0
    reference: Drive = field(default_factory=lambda: trapezoid(2000.0, 50.0, 4e-3))
    switch: SwitchModel = _HV_SWITCH
    diode: DiodeModel = _HV_DIODE

    def __post_init__(self) -> None:
        _check(self, positive=("storage_V", "storage_F", "inductance_H", "peak_current_A"),
               non_negative=("winding_resistance_ohm", "band_V"))
        check_section(self.reference, "driver.reference")

    def circuit(self) -> Circuit:
        sw, d = self.switch, self.diode
        els = (Capacitor("CST", "st", "0", self.storage_F, self.storage_V),
               Switch("S1", "st", "x", sw), Diode("D1", "x", "st", d),
               Switch("S2", "x", "0", sw), Diode("D2", "0", "x", d),
               Inductor("L1", "x", "tab", self.inductance_H, self.winding_resistance_ohm),
               ActuatorPort("XDEA", "tab", "0"))
        ctl = bcm_follower("converter", "v(tab)", self.reference, self.band_V,
                           "S1", "i(L1)", self.peak_current_A, "i(L1)",
                           "S2", "i(L1)", self.peak_current_A, "i(L1)", charge_rectifier="S2",
                           discharge_rectifier="S1")
        return Circuit(els, (ctl,), "bidirectional buck-boost")


@dataclass(frozen=True)
class Flyback(Preset):
    """Supply ``VIN`` (``in``) -> primary ``LTP`` -> ``dp`` -> ``SP``/``DP`` to ground; secondary ``LTS`` from ground
    (its dot) to ``ds`` -> ``SS``/``DS`` -> actuator at ``tab``. Snubbers ``RSNP``+``CSNP`` across ``SP`` and
    ``RSNS``+``CSNS`` across ``SS``. Charging senses the primary current up to ``peak_current_A`` and returns
    through the secondary; discharging senses the secondary down to ``-peak_current_A / turns_ratio`` and
    returns through the primary into the supply; the sense ignores the first ``blanking_s`` of each pulse
    (the secondary's snubber, reflected, charges with a spike)."""

    supply_V: float = 12.0
    turns_ratio: float = 20.0
    magnetizing_H: float = 500e-6
    leakage_fraction: float = 0.005
    primary_resistance_ohm: float = 0.05
    secondary_resistance_ohm: float = 20.0
    peak_current_A: float = 0.3
    band_V: float = 20.0
    reference: Drive = field(default_factory=lambda: trapezoid(2000.0, 50.0, 4e-3))
    primary_switch: SwitchModel = SwitchModel("SWLV", on_resistance_ohm=0.05, off_conductance_S=1e-9)
    primary_diode: DiodeModel = DiodeModel("DLV", "drop", forward_V=0.7, on_resistance_ohm=0.05,
                                           off_conductance_S=1e-9, smoothing_V=0.0)
    secondary_switch: SwitchModel = _HV_SWITCH
    secondary_diode: DiodeModel = _HV_DIODE
    primary_snubber_ohm: float = 50.0
    primary_snubber_F: float = 0.5e-9
    secondary_snubber_ohm: float = 30e3
    secondary_snubber_F: float = 1e-12
    blanking_s: float = 1e-6

    def __post_init__(self) -> None:
        _check(self, positive=("supply_V", "turns_ratio", "magnetizing_H", "leakage_fraction", "peak_current_A",
                               "primary_snubber_ohm", "primary_snubber_F", "secondary_snubber_ohm",
                               "secondary_snubber_F"),
               non_negative=("primary_resistance_ohm", "secondary_resistance_ohm", "band_V", "blanking_s"))
        if not 5.0 <= self.supply_V <= 24.0:
            raise SceneError("driver.supply_V", self.supply_V, "5 <= value <= 24 [V] (a low-voltage flyback)")
        if self.leakage_fraction >= 0.5:
            raise SceneError("driver.leakage_fraction", self.leakage_fraction, "0 < value < 0.5")
        check_section(self.reference, "driver.reference")

    def circuit(self) -> Circuit:
        n, Lm, lf = self.turns_ratio, self.magnetizing_H, self.leakage_fraction
        tp, ts, k = transformer("T", ("in", "dp"), ("0", "ds"), n, Lm, lf * Lm, lf * n * n * Lm,
                                self.primary_resistance_ohm, self.secondary_resistance_ohm)
        els = (VoltageSource("VIN", "in", "0", Drive(waveform="dc", amplitude_V=self.supply_V)),
               tp, ts, k,
               Switch("SP", "dp", "0", self.primary_switch), Diode("DP", "0", "dp", self.primary_diode),
               Resistor("RSNP", "dp", "snp", self.primary_snubber_ohm),
               Capacitor("CSNP", "snp", "0", self.primary_snubber_F, self.supply_V),  # at rest: the supply
               Switch("SS", "ds", "tab", self.secondary_switch), Diode("DS", "ds", "tab", self.secondary_diode),
               Resistor("RSNS", "ds", "sns", self.secondary_snubber_ohm),
               Capacitor("CSNS", "sns", "tab", self.secondary_snubber_F),
               ActuatorPort("XDEA", "tab", "0"))
        ctl = bcm_follower("converter", "v(tab)", self.reference, self.band_V,
                           "SP", "i(LTP)", self.peak_current_A, "i(LTS)",
                           "SS", "i(LTS)", self.peak_current_A / n, "i(LTP)", charge_rectifier="SS",
                           discharge_rectifier="SP", blanking_s=self.blanking_s)
        return Circuit(els, (ctl,), "bidirectional flyback")


TOPOLOGIES = {"dissipative": DissipativeBaseline, "buck_boost": BuckBoost, "flyback": Flyback}


def preset(topology: str, **params) -> Preset:
    """A preset by name (``[driver] topology = ...``) with its parameters as plain data: numbers, and tables
    for ``reference`` (a drive section) and the switch and diode models."""
    cls = TOPOLOGIES.get(topology)
    if cls is None:
        raise SceneError("driver.topology", topology, "one of " + ", ".join(TOPOLOGIES))
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in params.items():
        if key not in known:
            raise SceneError(f"driver.{key}", value, "a parameter of the " + topology + " preset: " + ", ".join(known))
        default = known[key].default if known[key].default is not dataclasses.MISSING else known[key].default_factory()
        if isinstance(value, dict):
            if isinstance(default, Drive):
                value = Drive(**value)
            elif isinstance(default, (SwitchModel, DiodeModel)):
                value = dataclasses.replace(default, **value)
        kwargs[key] = value
    return cls(**kwargs)
