"""Scenes: everything a user states about one simulation, as plain (picklable) data.

A scene is a TOML file or the same data built in Python. Both go through :meth:`Scene.from_dict` or the
dataclass constructors, and both are validated by :mod:`dynsim.params` plus the cross-field checks in
:func:`_check_consistency`: the one place where scenes are validated. Units are SI and every key carries its
unit in its name. The reference state (stretch 1) is the stress-free, undeformed film; lengths, widths and
thicknesses are reference values. See ``docs/scenes.md`` for every key.

Keys that nothing reads are contradictions: a key set away from its default while the selection it belongs
to is not made (``drive.function`` without ``drive.waveform = "function"``, a stretch history on a clamp)
is an error naming the selection that reads it (:data:`_READ_ONLY_WHEN`). :meth:`Scene.replace` that
changes a selection (the analyses clamp a film or turn a drive into a sine) resets the keys the new selection
does not read to their defaults, unless the same call sets them (then it is the same contradiction).
Keys the scene's analysis does not read (any drive key in a quasistatic scene, which sweeps the voltage
itself) are refused by :func:`check_analysis_reads` when that analysis is run.

Files: a scene file is UTF-8 TOML with at least one key (an empty file is an error, not the all-default
scene); :meth:`Scene.to_toml` writes the resolved scene back (``inf`` included), and JSON's ``"inf"`` strings
are read as infinity (:mod:`dynsim.params`), so ``summary.json`` parameters rebuild the scene exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import math
import numbers
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import materials
from .errors import SceneError
from .params import build_section, check_section, check_value, close_match_hint, param, unknown_key_error, Spec
from .breakdown.spec import BreakdownSpec
from .kinematics import MODES, gent_lock_stretch

INF = math.inf


@dataclass
class Device:
    """Geometry of the actuator (MODEL.md section 1)."""

    mode: str = param("equibiaxial", choices=("equibiaxial", "pure_shear"),
                      doc="deformation mode of the film")
    layers: int = param(1, lo=1, hi=100000, doc="number n of active elastomer layers (electrically in parallel)")
    layer_thickness_m: float = param(50e-6, unit="m", lo=0.0, hi=0.1, lo_open=True,
                                     doc="reference thickness H of one layer")
    length_m: float = param(0.02, unit="m", lo=0.0, hi=10.0, lo_open=True,
                            doc="electroded reference length L0 (current flows along it from the tab)")
    width_m: float = param(0.02, unit="m", lo=0.0, hi=10.0, lo_open=True,
                           doc="electroded reference width W0")


@dataclass
class Branch:
    """One Maxwell branch: a Gent spring in series with a dashpot (MODEL.md section 3)."""

    shear_modulus_Pa: float = param(10e3, unit="Pa", lo=0.0, lo_open=True, doc="branch modulus mu_k")
    relaxation_time_s: float = param(1.0, unit="s", lo=0.0, lo_open=True, doc="tau_k = eta_k / mu_k")
    lock_Jm: float = param(INF, lo=0.0, lo_open=True, hi=INF, doc="branch Gent lock J_k (inf: neo-Hookean)")


@dataclass
class Elastomer:
    """The dielectric elastomer (MODEL.md sections 2-3)."""

    preset: str | None = param(None, kind=str, doc="name of a material preset (dynsim.materials)")
    shear_modulus_Pa: float = param(100e3, unit="Pa", lo=0.0, lo_open=True, doc="equilibrium modulus mu_a")
    lock_Jm: float = param(INF, lo=0.0, lo_open=True, hi=INF, doc="Gent lock Jm of the equilibrium spring (inf: neo-Hookean)")
    relative_permittivity: float = param(3.0, lo=1.0, hi=1e5,
                                         doc="eps_r (>= 1: no material is below vacuum)")
    density_kg_per_m3: float = param(1000.0, unit="kg/m^3", lo=0.0, lo_open=True, hi=30000.0, doc="rho")
    branches: list = param(factory=list, kind=list, doc="viscous Maxwell branches")


@dataclass
class Electrodes:
    """The compliant electrodes (MODEL.md sections 4-6)."""

    preset: str | None = param(None, kind=str, doc="name of an electrode preset (dynsim.materials)")
    law: str = param("constant", choices=("constant", "percolation"), doc="sheet-resistance law")
    sheet_resistance_ohm_per_sq: float = param(1e3, unit="ohm/sq", lo=0.0, hi=1e15,
                                               doc="sheet resistance of one electrode at rest (0: ideal)")
    density_ratio: float = param(3.0, lo=1.0, lo_open=True, hi=1e6,
                                 doc="percolation: areal density over critical density at rest, rho0/rho_c")
    exponent: float = param(1.8, lo=0.0, lo_open=True, hi=10.0, doc="percolation exponent t (seed: 1.8)")
    memory: bool = param(True, doc="percolation: remember the maximum stretch (unloading hysteresis)")
    thickness_m: float = param(0.0, unit="m", lo=0.0, hi=0.01, doc="thickness t_p of one electrode layer")
    shear_modulus_Pa: float = param(0.0, unit="Pa", lo=0.0, hi=1e12, doc="neo-Hookean modulus mu_p of the electrode")
    capacitance_factor: float = param(1.0, lo=0.0, hi=1.0, lo_open=True,
                                      doc="partial-coverage factor kappa_c multiplying the capacitance")


@dataclass
class Drive:
    """The voltage source and its series resistance (MODEL.md section 7)."""

    waveform: str = param("dc", choices=("dc", "step", "ramp", "sine", "square", "pwl", "staircase", "function"))
    amplitude_V: float = param(1000.0, unit="V", lo=-1e6, hi=1e6, doc="step height, sine/square amplitude, ramp end")
    bias_V: float = param(0.0, unit="V", lo=-1e6, hi=1e6, doc="constant offset added to the waveform")
    frequency_Hz: float = param(100.0, unit="Hz", lo=0.0, lo_open=True, hi=1e9, doc="sine/square frequency")
    start_s: float = param(0.0, unit="s", lo=0.0, doc="time at which the step, ramp or staircase starts")
    rise_s: float = param(1e-4, unit="s", lo=0.0, lo_open=True, doc="edge time of step/square, duration of ramp")
    duty: float = param(0.5, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="square-wave duty cycle")
    times_s: list = param(factory=list, kind=list, doc="pwl: breakpoint times")
    voltages_V: list = param(factory=list, kind=list, doc="pwl: breakpoint voltages")
    step_V: float = param(100.0, unit="V", lo=-1e6, hi=1e6, doc="staircase: voltage of each stair")
    step_duration_s: float = param(0.1, unit="s", lo=0.0, lo_open=True, doc="staircase: duration of each stair")
    steps: int = param(10, lo=1, hi=100000, doc="staircase: number of stairs")
    function: str | None = param(None, kind=str, doc="'module:attribute' of a user function v(t) [V]")
    series_resistance_ohm: float = param(0.0, unit="ohm", lo=0.0, hi=1e15, doc="source series resistance")
    current_limit_A: float | None = param(None, unit="A", lo=0.0, lo_open=True, kind=float,
                                          doc="optional source current limit")


@dataclass
class Load:
    """The mechanical load (MODEL.md section 4). Forces act on the face of reference area W0 n H; in
    equibiaxial mode the other pair of faces carries the same nominal stress."""

    kind: str = param("force", choices=("force", "clamp", "prescribed"),
                      doc="force: stretch free under the loads below; clamp: stretch held; prescribed: stretch history")
    dead_load_N: float = param(0.0, unit="N", lo=-1e6, hi=1e6, doc="constant force F")
    true_stress_Pa: float = param(0.0, unit="Pa", lo=-1e9, hi=1e9,
                                  doc="constant true (Cauchy) lateral stress (the seed's f times mu)")
    prestretch: float | None = param(None, lo=0.0, lo_open=True, kind=float,
                                     doc="set the dead load so that the relaxed zero-voltage stretch is this")
    spring_N_per_m: float = param(0.0, unit="N/m", lo=0.0, hi=1e12, doc="linear spring on the edge")
    spring_rest_stretch: float | None = param(None, lo=0.0, lo_open=True, kind=float,
                                              doc="stretch at which the spring is relaxed (default: initial)")
    mass_kg: float = param(0.0, unit="kg", lo=0.0, hi=1e6, doc="mass attached to the moving edge")
    stretch: float = param(1.0, lo=0.0, lo_open=True, doc="clamp: the held stretch")
    times_s: list = param(factory=list, kind=list, doc="prescribed: breakpoint times")
    stretches: list = param(factory=list, kind=list, doc="prescribed: breakpoint stretches")


@dataclass
class Membrane:
    """Dynamic options of the force balance (MODEL.md section 4)."""

    inertia: bool = param(True, doc="include rho L0**2 / kappa d2lam/dt2 (off: quasi-static, algebraic)")
    kappa: float = param(12.0, lo=0.0, lo_open=True, hi=1e6, doc="inertia shape factor (12: centre fixed, 3: edge)")
    damping_Pa_s: float = param(0.0, unit="Pa s", lo=0.0, hi=1e12, doc="linear damping c_d")


@dataclass
class Analysis:
    """What to compute."""

    kind: str = param("quasistatic", choices=("quasistatic", "transient", "small_signal", "large_signal", "blocking"))
    voltage_max_V: float | None = param(None, unit="V", lo=0.0, lo_open=True, kind=float,
                                        doc="quasistatic: highest voltage plotted (default: to the lock or 10 x EMI)")
    points: int = param(2000, lo=20, hi=10**7, doc="quasistatic: curve points")
    t_end_s: float = param(0.01, unit="s", lo=0.0, lo_open=True, doc="transient: end time")
    segments: int = param(16, lo=1, hi=100000, doc="transient: electrode segments N")
    rtol: float = param(1e-6, lo=1e-14, hi=1e-2, doc="transient: relative tolerance")
    output_points: int = param(1000, lo=2, hi=10**7, doc="transient: most rows written (IDA's steps thinned to "
                                                          "this, or the uniform samples)")
    output_grid: str = param("steps", choices=("steps", "uniform"),
                             doc="transient rows: IDA's accepted steps, thinned uniformly in step index (they "
                                 "resolve edges and ringing), or output_points uniform samples over t_end_s "
                                 "interpolated by IDA; the start, edges, events and the stop are rows in both")
    driver_model: str = param("switched", choices=("switched", "averaged", "auto"),
                              doc="a BCM converter preset ([driver] buck_boost, flyback): switched (every pulse), "
                                  "cycle-averaged (docs/circuits.md section 8), or auto: averaged when the "
                                  "switching is far above the actuator's bandwidths and the run spans at least "
                                  "3 actuation cycles")
    fidelity: str = param("scene", choices=("scene", "auto"),
                          doc="scene: the scene's segments, inertia and ledger, with a warning where they miss "
                              "fidelity_target; auto: the plan chooses them from it (docs/plan.md)")
    fidelity_target: float = param(1e-3, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                                   doc="relative model error the plan's choices allow (current; the stretch a "
                                       "tenth of it, of its swing)")
    memory_limit_bytes: float = param(2.0 * 2**30, unit="B", lo=1e6, hi=1e15,
                                      doc="refuse a run whose estimated memory exceeds this (transient: the "
                                          "stored rows, every restart edge one, and the Newton matrix: O(n band) "
                                          "on the compiled band path, n x n dense and on scikit-sundae's band "
                                          "path; quasistatic: the curve points and curve.csv)")
    electrode_model: str = param("ladder", choices=("ladder", "lumped"),
                                 doc="ladder: N midpoint segments; lumped: one segment with R/3 (needs segments = 1)")
    ledger: bool = param(True, doc="transient: integrate the energy ledger (MODEL.md section 9)")
    linear_solver: str = param("auto", choices=("auto", "dense", "band"),
                               doc="Jacobian storage (auto: dense up to 16 states; band above, except up to 130 states with the "
                                   "ledger or for a large-signal analysis: docs/architecture.md)")
    max_order: int = param(5, lo=1, hi=5, doc="highest BDF order IDA may use (1, backward Euler: warned, its states "
                                                       "and ledger miss rtol: docs/ledger.md)")
    max_step_s: float = param(0.0, unit="s", lo=0.0, doc="largest step IDA may take (0: unbounded)")
    atol_stretch: float | None = param(None, lo=0.0, lo_open=True, kind=float,
                                       doc="accuracy target on the stretch (default: rtol x 0.1 x estimated swing)")
    atol_voltage_V: float | None = param(None, unit="V", lo=0.0, lo_open=True, kind=float,
                                         doc="accuracy target on segment voltages (default: rtol x peak drive)")
    atol_current_A: float | None = param(None, unit="A", lo=0.0, lo_open=True, kind=float,
                                         doc="accuracy target on the terminal current (default: rtol x current scale)")
    f_start_Hz: float = param(1.0, unit="Hz", lo=0.0, lo_open=True, hi=1e9, doc="frequency analyses: lowest frequency")
    f_stop_Hz: float = param(1e4, unit="Hz", lo=0.0, lo_open=True, hi=1e10, doc="frequency analyses: highest frequency")
    frequency_points: int = param(200, lo=2, hi=100000, doc="small-signal grid points (log-spaced)")
    large_signal_points: int = param(12, lo=1, hi=10000, doc="large-signal / blocking: frequencies integrated")
    transfer_functions: list = param(factory=list, kind=list,
                                     doc="small_signal: outputs (stretch, displacement_m, thickness_strain, "
                                         "current_A, admittance_S, impedance_ohm, blocked_force_N)")
    exact_line: bool = param(False, doc="small-signal, fixed stretch: the exact distributed-line admittance")
    periodic_tol: float = param(1e-6, lo=1e-12, hi=1e-1, doc="periodic steady state: largest change per period "
                                                               "relative to the swing")
    max_periods: int = param(200, lo=2, hi=10**6, doc="periodic steady state: most periods integrated")
    samples_per_period: int = param(128, lo=16, hi=10**6, doc="periodic steady state: samples per period")
    harmonics: int = param(5, lo=1, hi=100, doc="large-signal: harmonics reported")
    pss_extrapolation: bool = param(True, doc="periodic steady state: extrapolate the period map every 6 periods")


@dataclass
class Events:
    """What a physical event does to a transient run: stop it, flag it and go on, or not watch it."""

    pull_in: str = param("stop", choices=("stop", "flag", "off"),
                         doc="past the quasi-static EMI stretch with more voltage than equilibrium allows")
    gent_lock: str = param("stop", choices=("stop", "flag", "off"), doc="I1 - 3 reaches 99 % of Jm")
    percolation_loss: str = param("stop", choices=("stop", "flag", "off"),
                                  doc="electrode sheet resistance reaches 1e4 x its rest value")


@dataclass
class Initial:
    """The state of a transient at t = 0 (MODEL.md sections 1-6), by name; :mod:`dynsim.initial` maps it onto
    the solver's layout. ``rest``: relaxed at the rest stretch, uncharged (an ideal source charges the film to
    v_s(0)). ``biased_equilibrium``: the relaxed equilibrium held at ``voltage_V`` (branches relaxed, no current,
    at rest). ``state``: the values given, the others at their defaults."""

    kind: str = param("rest", choices=("rest", "biased_equilibrium", "state"),
                      doc="rest, the relaxed equilibrium at a bias voltage, or the state given below")
    stretch: float | None = param(None, lo=0.0, lo_open=True, kind=float,
                                  doc="state: the stretch lambda1 (default: the rest stretch)")
    stretch_rate_per_s: float | None = param(None, unit="1/s", lo=-1e9, hi=1e9, kind=float,
                                             doc="state: dlambda1/dt, with inertia only (default 0)")
    voltage_V: float | None = param(None, unit="V", lo=-1e6, hi=1e6, kind=float,
                                    doc="biased_equilibrium: the bias (default: the source at t = 0); state: the "
                                        "voltage across the film, every electrode segment at it (default 0)")
    charge_C: float | None = param(None, unit="C", lo=-1.0, hi=1.0, kind=float,
                                   doc="state: the total charge, spread for uniform segment voltages "
                                       "(instead of voltage_V)")
    viscous_stretches: list = param(factory=list, kind=list,
                                    doc="state: xi_k of each Maxwell branch (default: the rest stretch)")


@dataclass
class Outputs:
    """What to write."""

    quantities: list = param(factory=list, kind=list, doc="names of outputs to write (empty: the defaults)")
    plots: bool = param(True, doc="write PNG plots")


@dataclass
class CircuitSection:
    """A drive circuit in dynsim's SPICE subset, solved in the same DAE as the actuator (MODEL.md section 7,
    docs/circuits.md). The actuator is the element ``X<name> <tab> <return> dea``."""

    netlist: str = param("", kind=str, doc="the circuit's netlist (docs/circuits.md section 3); empty: no circuit")
    controllers: list = param(factory=list, kind=list,
                              doc="one table per controller: kind = clock | schedule | threshold | comparator | "
                                  "hysteresis_follower | bcm_follower and that constructor's parameters "
                                  "(docs/circuits.md section 4)")


@dataclass
class Driver:
    """A drive-circuit preset (docs/circuits.md section 5): ``topology`` and its parameters, which expand to the
    same element list a netlist gives."""

    topology: str = param("", choices=("", "dissipative", "buck_boost", "flyback"),
                          doc="the preset; empty: no preset")
    parameters: dict = param(factory=dict, kind=dict,
                             doc="the preset's parameters (also accepted as keys of [driver] itself); tables "
                                 "for reference (a drive section) and the switch and diode models")


SECTIONS: dict[str, type] = {
    "device": Device, "elastomer": Elastomer, "electrodes": Electrodes, "drive": Drive,
    "load": Load, "membrane": Membrane, "analysis": Analysis, "events": Events, "outputs": Outputs,
    "initial": Initial, "circuit": CircuitSection, "driver": Driver, "breakdown": BreakdownSpec,
}
_NESTED = {"elastomer": {"branches": Branch}}
_PRESETS = {"elastomer": materials.ELASTOMERS, "electrodes": materials.ELECTRODES}


@dataclass
class Scene:
    """A complete, validated scene. Construct from sections, from a dict or from a TOML file."""

    name: str = "scene"
    description: str = ""
    device: Device = field(default_factory=Device)
    elastomer: Elastomer = field(default_factory=Elastomer)
    electrodes: Electrodes = field(default_factory=Electrodes)
    drive: Drive = field(default_factory=Drive)
    load: Load = field(default_factory=Load)
    membrane: Membrane = field(default_factory=Membrane)
    analysis: Analysis = field(default_factory=Analysis)
    events: Events = field(default_factory=Events)
    outputs: Outputs = field(default_factory=Outputs)
    initial: Initial = field(default_factory=Initial)
    circuit: CircuitSection = field(default_factory=CircuitSection)
    driver: Driver = field(default_factory=Driver)
    breakdown: BreakdownSpec = field(default_factory=BreakdownSpec)

    def __post_init__(self) -> None:
        for key, cls in SECTIONS.items():
            section = getattr(self, key)
            if isinstance(section, dict):
                section = _build(key, section)
                setattr(self, key, section)
            if not isinstance(section, cls):
                raise SceneError(key, section, f"a table of {cls.__name__} keys")
            check_section(section, key)
        branches = []
        for i, b in enumerate(self.elastomer.branches):
            b = build_section(Branch, b, f"elastomer.branches[{i}]")
            check_section(b, f"elastomer.branches[{i}]")
            branches.append(b)
        self.elastomer.branches = branches
        _check_consistency(self)
        _check_initial(self)
        _check_circuit(self)
        if (self.breakdown.enabled and self.breakdown.cleared_area_m2 is None
                and self.electrodes.sheet_resistance_ohm_per_sq == 0.0):
            raise SceneError("breakdown.cleared_area_m2", None, "a value [m^2] for ideal electrodes (sheet "
                             "resistance 0): the default scales with the sheet conductivity 1/R_sq")

    def drive_circuit(self):
        """The drive circuit (:class:`dynsim.circuit.elements.Circuit`) of ``[circuit]`` or ``[driver]``, or None
        when the actuator is driven by the Thevenin source of ``[drive]``."""
        if self.driver.topology:
            from .circuit.presets import preset

            return preset(self.driver.topology, **self.driver.parameters).circuit()
        if self.circuit.netlist.strip():
            from .circuit.controllers import from_table
            from .circuit.elements import Circuit
            from .circuit.netlist import parse_netlist

            parsed = parse_netlist(self.circuit.netlist)
            machines = tuple(from_table(t, f"circuit.controllers[{i}]")
                             for i, t in enumerate(self.circuit.controllers))
            return Circuit(parsed.elements, tuple(parsed.controllers) + machines, parsed.title)
        if self.circuit.controllers:
            raise SceneError("circuit.controllers", self.circuit.controllers, "[] without circuit.netlist")
        return None

    # -- construction ---------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scene":
        """Build and validate a scene from plain data (the structure of a scene TOML file)."""
        if not isinstance(data, dict):
            raise SceneError("(scene)", data, "a table of sections")
        data = dict(data)
        meta = data.pop("scene", {})
        if not isinstance(meta, dict):
            raise SceneError("scene", meta, "a table with keys name, description")
        for k in meta:
            if k not in ("name", "description"):
                raise unknown_key_error("scene", k, ["name", "description"])
        for k in data:
            if k not in SECTIONS:
                raise unknown_key_error("", k, ["scene", *SECTIONS])
        sections = {k: _build(k, v) for k, v in data.items()}
        return cls(name=str(meta.get("name", "scene")), description=str(meta.get("description", "")), **sections)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Scene":
        """Read and validate a scene TOML file."""
        path = Path(path)
        text = read_scene_text(path)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError("(file)", str(path), "valid TOML", str(exc)) from None
        if not data:
            raise SceneError("(file)", str(path), "a scene with at least one key",
                             "the file is empty or only comments; to run the all-default scene say so, "
                             "e.g. [analysis] kind = \"quasistatic\"")
        return cls.from_dict(data)

    def to_toml(self) -> str:
        """The resolved scene as TOML text: ``Scene.from_dict(tomllib.loads(s.to_toml()))`` equals ``s``.

        Every key is written (presets expanded; the preset name is kept and overridden by the values), keys
        that are None (omitted, i.e. their default) are left out, infinities are TOML's ``inf``."""
        data = self.to_dict()
        lines = ["# resolved dynsim scene (Scene.to_toml): every key, presets expanded", ""]
        lines += _toml_table("scene", data.pop("scene"))
        for key, table in data.items():
            lines += ["", *_toml_table(key, table)]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """The resolved parameters as plain data (presets expanded), e.g. for ``summary.json``."""
        out = {"scene": {"name": self.name, "description": self.description}}
        for key in SECTIONS:
            out[key] = dataclasses.asdict(getattr(self, key))
        return out

    def replace(self, **sections: dict[str, Any]) -> "Scene":
        """A copy with some keys changed, e.g. ``scene.replace(drive={"amplitude_V": 2e3})``.

        A change of selection (``drive.waveform``, ``load.kind``) resets the keys that the new selection does
        not read to their defaults, unless this call sets them: ``replace(drive={"waveform": "pwl", ...})``
        drops the old amplitude, ``replace(drive={"waveform": "pwl", "amplitude_V": 1.0})`` is refused."""
        data = self.to_dict()
        for key, changes in sections.items():
            if key not in SECTIONS:
                raise unknown_key_error("", key, list(SECTIONS))
            if not isinstance(changes, dict):
                raise SceneError(key, changes, f"a table of {SECTIONS[key].__name__} keys")
        for target, selector, readers in _READ_ONLY_WHEN:
            sel_section, sel_key = selector.split(".")
            new = sections.get(sel_section, {}).get(sel_key, data[sel_section][sel_key])
            if selector == "analysis.kind" or new == data[sel_section][sel_key] or new in readers:
                continue
            section, _, key = target.partition(".")
            for f in dataclasses.fields(SECTIONS[section]):
                if (not key or f.name == key) and f.name not in sections.get(section, {}):
                    data[section][f.name] = _field_default(f)
        for key, changes in sections.items():
            data[key].update(changes)
        return Scene.from_dict(data)


def read_scene_text(path: Path) -> str:
    """The text of a scene file: UTF-8 (a byte-order mark is allowed), else a SceneError naming the byte."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError("(file)", str(path), "a readable scene file", exc.strerror or str(exc)) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise SceneError("(file)", str(path), "a UTF-8 text file",
                         f"byte 0x{raw[exc.start]:02x} on line {line} is not UTF-8") from None


# -- TOML writing (tomllib reads only; the scene is plain data: tables of numbers, strings, booleans, lists)
def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(key: str, v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return repr(float(v))  # shortest repr round-trips exactly; inf, -inf and nan are TOML's own words
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, x) for x in v) + "]"
    if isinstance(v, dict):  # an inline table
        return "{" + ", ".join(f"{k} = {_toml_value(f'{key}.{k}', x)}" for k, x in v.items() if x is not None) + "}"
    raise TypeError(f"scene key {key!r}: {type(v).__name__} has no TOML form")


def _toml_table(name: str, table: dict[str, Any]) -> list[str]:
    """``[name]`` with its keys, then its arrays of tables (``[[name.key]]``); None values are omitted."""
    lines = [f"[{name}]"]
    arrays = {k: v for k, v in table.items() if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
    for k, v in table.items():
        if v is not None and k not in arrays:
            lines.append(f"{k} = {_toml_value(f'{name}.{k}', v)}")
    for k, items in arrays.items():
        for item in items:
            lines += ["", f"[[{name}.{k}]]"]
            lines += [f"{kk} = {_toml_value(f'{name}.{k}.{kk}', vv)}" for kk, vv in item.items() if vv is not None]
    return lines


def _build(key: str, data: Any) -> Any:
    cls = SECTIONS[key]
    if key == "driver" and isinstance(data, dict):  # preset parameters may sit in [driver] itself
        data = dict(data)
        flat = {k: data.pop(k) for k in list(data) if k not in ("topology", "parameters")}
        if flat:
            data["parameters"] = {**data.get("parameters", {}), **flat}
    if isinstance(data, dict) and key in _PRESETS and data.get("preset") is not None:
        name = data["preset"]
        table = _PRESETS[key]
        if name not in table:
            check_value(f"{key}.preset", name, Spec(choices=tuple(table)))
        merged = materials.preset_values(table, name)
        merged.update(data)
        data = merged
    return build_section(cls, data, key, _NESTED.get(key))


def _increasing(key: str, values: list, allow_empty: bool = False) -> list[float]:
    if not values and not allow_empty:
        raise SceneError(key, values, "a non-empty list of numbers")
    out = []
    for i, v in enumerate(values):
        out.append(check_value(f"{key}[{i}]", v, Spec(kind=float)))
    if any(b <= a for a, b in zip(out, out[1:])):
        raise SceneError(key, values, "strictly increasing values")
    return out


#: Corners of a history closer than this fraction of the run's time scale are one instant at double precision
#: (IDA cannot stop at both; their slopes overflow).
TIME_RESOLUTION = 1e-12


def _resolvable(key: str, times: list[float], t_end: float) -> None:
    """Refuse corners (and a first positive corner after t = 0) closer than the time resolution."""
    res = TIME_RESOLUTION * max(t_end, max(abs(t) for t in times))
    pts = ([0.0] if times[0] > 0.0 else []) + list(times)
    if any(b - a < res for a, b in zip(pts, pts[1:])):
        raise SceneError(key, times, f"times at least {res:.3g} s apart, t = 0 included "
                                     f"({TIME_RESOLUTION:g} of the larger of analysis.t_end_s and the last time)")


def _check_consistency(s: Scene) -> None:
    """Cross-field checks: the ranges that depend on other keys."""
    mode = MODES[s.device.mode]
    lock = gent_lock_stretch(s.elastomer.lock_Jm, mode)

    def within_lock(key: str, lam: float) -> None:
        if not lam < lock:
            raise SceneError(key, lam, f"0 < stretch < {lock:.6g} (the Gent lock of lock_Jm = "
                                       f"{s.elastomer.lock_Jm:g} in {s.device.mode} mode)")

    if s.load.prestretch is not None:
        within_lock("load.prestretch", s.load.prestretch)
        if s.load.dead_load_N != 0.0:
            raise SceneError("load.dead_load_N", s.load.dead_load_N,
                             "0 when load.prestretch is given (the prestretch sets the dead load)")
    if s.load.kind == "clamp":
        within_lock("load.stretch", s.load.stretch)
    if s.load.kind == "prescribed":
        times = _increasing("load.times_s", s.load.times_s)
        _resolvable("load.times_s", times, s.analysis.t_end_s)
        if len(s.load.stretches) != len(times):
            raise SceneError("load.stretches", s.load.stretches, f"a list of {len(times)} stretches, one per time")
        for i, lam in enumerate(s.load.stretches):
            lam = check_value(f"load.stretches[{i}]", lam, Spec(kind=float, lo=0.0, lo_open=True))
            within_lock(f"load.stretches[{i}]", lam)
    if s.load.spring_rest_stretch is not None:
        within_lock("load.spring_rest_stretch", s.load.spring_rest_stretch)
    if s.analysis.electrode_model == "lumped" and s.analysis.segments != 1:
        raise SceneError("analysis.segments", s.analysis.segments, "1 when analysis.electrode_model = 'lumped'")
    if s.electrodes.shear_modulus_Pa > 0 and s.electrodes.thickness_m == 0:
        raise SceneError("electrodes.thickness_m", s.electrodes.thickness_m,
                         "> 0 when electrodes.shear_modulus_Pa > 0 (a stiff electrode needs a thickness)")
    d = s.drive
    if d.waveform == "pwl":
        times = _increasing("drive.times_s", d.times_s)
        _resolvable("drive.times_s", times, s.analysis.t_end_s)
        if len(d.voltages_V) != len(times):
            raise SceneError("drive.voltages_V", d.voltages_V, f"a list of {len(times)} voltages, one per time")
        for i, v in enumerate(d.voltages_V):
            check_value(f"drive.voltages_V[{i}]", v, Spec(kind=float, lo=-1e6, hi=1e6))
    if d.waveform == "function":
        _check_drive_function(d.function)
    _check_quantities(s)
    _check_read_keys(s)


def _check_drive_function(spec: str | None) -> None:
    """``drive.function`` names an importable callable whose value at t = 0 is a finite number of volts."""
    valid = "'module:attribute' naming a function v(t) [V] of the time t [s]"
    if not spec:
        raise SceneError("drive.function", spec, valid)
    module, _, attr = spec.partition(":")
    if not module or not attr:
        raise SceneError("drive.function", spec, valid, "write the module and the attribute, e.g. 'math:sin'")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except Exception as exc:  # the user's module may fail in any way while it is imported
        raise SceneError("drive.function", spec, valid, f"cannot import it: {type(exc).__name__}: {exc}") from None
    if not callable(fn):
        raise SceneError("drive.function", spec, valid, f"{attr} is a {type(fn).__name__}, not a function")
    try:
        with warnings.catch_warnings():  # a numpy function warns on log(0) and the like: the check below says so
            warnings.simplefilter("ignore")
            v0 = fn(0.0)
    except Exception as exc:  # user code
        raise SceneError("drive.function", spec, valid, f"calling it at t = 0 raised {type(exc).__name__}: {exc}") from None
    if isinstance(v0, bool) or not isinstance(v0, numbers.Real) or not math.isfinite(float(v0)):
        raise SceneError("drive.function", spec, valid + " returning finite numbers",
                         f"it returned {v0!r} at t = 0")


def _check_quantities(s: Scene) -> None:
    """``outputs.quantities`` names transient outputs (:data:`dynsim.result.OUTPUTS`, ``viscous_stretch_k``)."""
    names = s.outputs.quantities
    if not names:
        return
    from .result import OUTPUTS  # lazily: result imports the system, which imports this module

    known = [*OUTPUTS, *(f"viscous_stretch_{k}" for k in range(len(s.elastomer.branches)))]
    for q in names:
        if not isinstance(q, str):
            raise SceneError("outputs.quantities", q, "names of transient outputs (strings): " + ", ".join(known))
        if q not in known:
            raise SceneError("outputs.quantities", q, "names of transient outputs: " + ", ".join(known),
                             close_match_hint(q, known))


# Keys that only some selections read (module docstring): (key or whole section, selector, the selector's
# values that read it). A key away from its default under another value is a contradiction. Scene
# validation checks the selections within the scene; the analysis kind is checked by the job that runs it
# (check_analysis_reads).
_READ_ONLY_WHEN: list[tuple[str, str, tuple[str, ...]]] = [
    ("drive", "analysis.kind", ("transient", "small_signal", "large_signal", "blocking")),
    ("drive.function", "drive.waveform", ("function",)),
    ("drive.times_s", "drive.waveform", ("pwl",)),
    ("drive.voltages_V", "drive.waveform", ("pwl",)),
    ("drive.step_V", "drive.waveform", ("staircase",)),
    ("drive.step_duration_s", "drive.waveform", ("staircase",)),
    ("drive.steps", "drive.waveform", ("staircase",)),
    ("drive.amplitude_V", "drive.waveform", ("dc", "step", "ramp", "sine", "square")),
    ("drive.frequency_Hz", "drive.waveform", ("sine", "square")),
    ("drive.duty", "drive.waveform", ("square",)),
    ("drive.start_s", "drive.waveform", ("step", "ramp", "square", "staircase")),
    ("drive.rise_s", "drive.waveform", ("step", "ramp", "square", "staircase")),
    ("load.stretch", "load.kind", ("clamp",)),
    ("load.times_s", "load.kind", ("prescribed",)),
    ("load.stretches", "load.kind", ("prescribed",)),
    ("outputs.quantities", "analysis.kind", ("transient",)),
    # a switched drive circuit has no small-signal model yet: transients only
    ("circuit", "analysis.kind", ("transient",)),
    ("driver", "analysis.kind", ("transient",)),
    # soft breakdown (MODEL.md section 8): transients, and only when enabled
    ("analysis.driver_model", "driver.topology", ("buck_boost", "flyback")),
    ("breakdown", "breakdown.enabled", (True,)),
    ("breakdown", "analysis.kind", ("transient",)),
]


def _field_default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def _check_read_keys(s: Scene, analysis: bool = False) -> None:
    """No key is set that the scene's selections make irrelevant (:data:`_READ_ONLY_WHEN`): those selected
    by another key of the scene, or with ``analysis`` those that ``analysis.kind`` does not read."""
    for target, selector, readers in _READ_ONLY_WHEN:
        if (selector == "analysis.kind") != analysis:
            continue
        sel_section, sel_key = selector.split(".")
        current = getattr(getattr(s, sel_section), sel_key)
        if current in readers:
            continue
        section, _, key = target.partition(".")
        for f in dataclasses.fields(getattr(s, section)):
            if key and f.name != key:
                continue
            value, default = getattr(getattr(s, section), f.name), _field_default(f)
            if value != default:
                raise SceneError(f"{section}.{f.name}", value,
                                 f"its default {default!r} when {selector} = {current!r}, which does not read it",
                                 f"{selector} = " + " or ".join(repr(r) for r in readers) + " reads it; "
                                 "remove the key or change the selection")


def check_analysis_reads(s: Scene) -> None:
    """Raise SceneError for a key that the scene's own analysis (``analysis.kind``) does not read, e.g. any
    drive key in a quasistatic scene, which sweeps the voltage itself.

    The jobs that run the analysis a scene asks for call it before solving (:func:`dynsim.jobs.run_scene`);
    scene validation does not, since a scene may serve several analyses (a drive-only scene for a
    waveform, a transient's quasi-static estimate)."""
    _check_read_keys(s, analysis=True)



# -- the drive circuit ------------------------------------------------------------------------------------
def _check_circuit(s: Scene) -> None:
    """One way of driving the actuator: ``[circuit]`` or ``[driver]`` (then no ``[drive]`` keys), built now so
    that a bad netlist line or preset parameter is a SceneError at load time."""
    if s.driver.topology and (s.circuit.netlist.strip() or s.circuit.controllers):
        raise SceneError("driver.topology", s.driver.topology, "'' when [circuit] gives the circuit (one of the two)")
    if not s.driver.topology and s.driver.parameters:
        raise SceneError("driver.parameters", s.driver.parameters, "{} without driver.topology")
    if s.drive_circuit() is None:
        return
    for f in dataclasses.fields(Drive):
        value, default = getattr(s.drive, f.name), _field_default(f)
        if value != default:
            raise SceneError(f"drive.{f.name}", value, f"its default {default!r} when a drive circuit drives the "
                             "actuator ([circuit] or [driver]): the circuit's sources and controllers set the voltage")


# -- the [initial] section --------------------------------------------------------------------------------
_INITIAL_KEYS = ("stretch", "stretch_rate_per_s", "voltage_V", "charge_C", "viscous_stretches")
_INITIAL_ALLOWED = {"rest": (), "biased_equilibrium": ("voltage_V",), "state": _INITIAL_KEYS}
_INITIAL_WHY = {"rest": "the film starts relaxed at its rest stretch, uncharged",
                "biased_equilibrium": "the relaxed equilibrium at initial.voltage_V fixes it"}


def gent_domain(Jm: float, mode) -> tuple[float, float]:
    """(lo, hi): the stretches with ``I1 - 3 < Jm`` (0 and inf for neo-Hookean), both sides of 1."""
    if math.isinf(Jm):
        return 0.0, INF
    lo, hi = 1e-3, 1.0
    while mode.I1(lo) - 3.0 < Jm:
        lo *= 0.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if mode.I1(mid) - 3.0 < Jm else (mid, hi)
    return hi, gent_lock_stretch(Jm, mode)


def _check_initial(s: Scene) -> None:
    """The checks of ``[initial]`` that need no solution: which keys each kind takes, the domain of the
    stretch and of the viscous stretches, a rate only with inertia, no stretch where the scene fixes it.
    :mod:`dynsim.initial` checks the rest with the state resolved (elastic stretches of the branches inside
    their locks, consistency with an ideal source)."""
    ini, mode = s.initial, MODES[s.device.mode]
    for key in _INITIAL_KEYS:
        value = getattr(ini, key)
        if value not in (None, []) and key not in _INITIAL_ALLOWED[ini.kind]:
            raise SceneError(f"initial.{key}", value, f"omitted when initial.kind = '{ini.kind}' "
                                                      f"({_INITIAL_WHY[ini.kind]})")
    if ini.voltage_V is not None and ini.charge_C is not None:
        raise SceneError("initial.charge_C", ini.charge_C, "omitted when initial.voltage_V is given (one of them)")
    held = s.load.kind in ("clamp", "prescribed")
    if ini.stretch is not None:
        lo, hi = gent_domain(s.elastomer.lock_Jm, mode)
        if not lo < ini.stretch < hi:
            raise SceneError("initial.stretch", ini.stretch, f"{lo:.6g} < stretch < {hi:.6g} (the Gent lock of "
                                                             f"lock_Jm = {s.elastomer.lock_Jm:g} in {s.device.mode} mode)")
        if held:
            lam_p = s.load.stretch if s.load.kind == "clamp" else float(s.load.stretches[0])
            if ini.stretch != lam_p:
                raise SceneError("initial.stretch", ini.stretch, f"{lam_p:g} or omitted: the {s.load.kind} load "
                                                                 "holds the stretch at t = 0")
        elif not s.membrane.inertia and s.membrane.damping_Pa_s == 0.0:
            raise SceneError("initial.stretch", ini.stretch, "omitted for a quasi-static film (membrane.inertia = "
                                                             "false, damping_Pa_s = 0): the force balance fixes it")
    if ini.stretch_rate_per_s is not None and (held or not s.membrane.inertia):
        raise SceneError("initial.stretch_rate_per_s", ini.stretch_rate_per_s,
                         "omitted without inertia (membrane.inertia = false, or a clamp or prescribed load): "
                         "the stretch rate is not a state")
    K = len(s.elastomer.branches)
    if ini.viscous_stretches:
        if len(ini.viscous_stretches) != K:
            raise SceneError("initial.viscous_stretches", ini.viscous_stretches,
                             f"a list of {K} stretches, one per Maxwell branch (elastomer.branches)")
        ini.viscous_stretches = [check_value(f"initial.viscous_stretches[{k}]", x, Spec(kind=float, lo=0.0,
                                                                                       lo_open=True))
                                 for k, x in enumerate(ini.viscous_stretches)]
