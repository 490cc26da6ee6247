"""Scenes: everything a user states about one simulation, as plain (picklable) data.

A scene is a TOML file or the same data built in Python. Both go through :meth:`Scene.from_dict` or the
dataclass constructors, and both are validated by :mod:`dynsim.params` plus the cross-field checks in
:func:`_check_consistency`: the one place where scenes are validated. Units are SI and every key carries its
unit in its name. The reference state (stretch 1) is the stress-free, undeformed film; lengths, widths and
thicknesses are reference values. See ``docs/scenes.md`` for every key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import materials
from .errors import SceneError
from .params import build_section, check_section, check_value, param, unknown_key_error, Spec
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
    memory_limit_bytes: float = param(2.0 * 2**30, unit="B", lo=1e6, hi=1e15,
                                      doc="refuse a run whose estimated memory exceeds this (transient: IDA's "
                                          "n x n Jacobian buffer, the rows, the breakpoints; quasistatic: the "
                                          "curve points and curve.csv)")
    electrode_model: str = param("ladder", choices=("ladder", "lumped"),
                                 doc="ladder: N midpoint segments; lumped: one segment with R/3 (needs segments = 1)")
    ledger: bool = param(True, doc="transient: integrate the energy ledger (MODEL.md section 9)")
    linear_solver: str = param("auto", choices=("auto", "dense", "band"),
                               doc="Jacobian storage (auto: dense up to 130 states, band above)")
    max_order: int = param(5, lo=1, hi=5, doc="highest BDF order IDA may use")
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
class Outputs:
    """What to write."""

    quantities: list = param(factory=list, kind=list, doc="names of outputs to write (empty: the defaults)")
    plots: bool = param(True, doc="write PNG plots")


SECTIONS: dict[str, type] = {
    "device": Device, "elastomer": Elastomer, "electrodes": Electrodes, "drive": Drive,
    "load": Load, "membrane": Membrane, "analysis": Analysis, "events": Events, "outputs": Outputs,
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
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError("(file)", str(path), "a readable scene file", str(exc)) from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError("(file)", str(path), "valid TOML", str(exc)) from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """The resolved parameters as plain data (presets expanded), e.g. for ``summary.json``."""
        out = {"scene": {"name": self.name, "description": self.description}}
        for key in SECTIONS:
            out[key] = dataclasses.asdict(getattr(self, key))
        return out

    def replace(self, **sections: dict[str, Any]) -> "Scene":
        """A copy with some keys changed, e.g. ``scene.replace(drive={"amplitude_V": 2e3})``."""
        data = self.to_dict()
        for key, changes in sections.items():
            if key not in SECTIONS:
                raise unknown_key_error("", key, list(SECTIONS))
            data[key].update(changes)
        return Scene.from_dict(data)


def _build(key: str, data: Any) -> Any:
    cls = SECTIONS[key]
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
        if len(d.voltages_V) != len(times):
            raise SceneError("drive.voltages_V", d.voltages_V, f"a list of {len(times)} voltages, one per time")
        for i, v in enumerate(d.voltages_V):
            check_value(f"drive.voltages_V[{i}]", v, Spec(kind=float, lo=-1e6, hi=1e6))
    if d.waveform == "function" and not d.function:
        raise SceneError("drive.function", d.function, "'module:attribute' naming a function v(t) [V]")
    for q in s.outputs.quantities:
        if not isinstance(q, str):
            raise SceneError("outputs.quantities", q, "names of outputs (strings)")
