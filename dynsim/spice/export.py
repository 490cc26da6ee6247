"""Write a scene as an ngspice netlist of the same model (MODEL.md sections 4-7; docs/spice.md).

The actuator becomes a parameterised ``.subckt`` with pins ``tab ret lam force`` (:func:`subckt_text`):

- ``tab``/``ret``: the electrical terminals (contact tab and return electrode).
- ``lam``: output, its voltage is the stretch.
- ``force``: input, its voltage (to ground) is an extra force [N] on the face ``W0 n H``, like a dead load;
  tied to ground inside through 1e12 ohm, so it may be left open (0 N).
- parameters: the scene's physical constants (:func:`subckt_parameters`: geometry, elastomer, branches,
  electrodes, loads), with the scene's values as defaults; a header comment lists them with units.

Inside, every expression comes from the same Python functions that build dynsim's residual, evaluated on
symbols (:mod:`dynsim.spice.expr`) whose names are the parameters: the mode's kinematics and the stresses,
capacitance and resistance laws print once each as ``.func`` s of the stretch, derived constants as
``.param`` s (:mod:`dynsim.spice.netlist`); nothing about the physics is written twice.

- Electrode segments: behavioural capacitors in charge form, ``Q = C_seg(lam) v`` (``C=`` would drop the
  motional current ``v dC/dt``; checked against ngspice). Links: B current sources ``v / r_k(lam)``.
- Mechanics (analog computer, MODEL.md section 4), node voltages offset from the rest stretch ``lam0`` so that
  ngspice's charge-relative truncation error works (STACK-NOTES 9): node ``x = lam - lam0`` with
  ``dx/dt = w``, node ``w`` with capacitance ``inertia/mu_a`` and the force ``F/mu_a`` as a current; without
  inertia ``x`` carries ``c_d/mu_a`` (or nothing: the force balance is then algebraic). A 1e12 ohm leak on
  ``x`` gives ``.op`` a unique solution; its time constant is 1e12 s.
- Viscous branches: node ``xi_k - lam0`` on 1 F, fed by the flow rule.
- Remembered maximum stretch: a peak follower ``dm/dt = G max(x - m, 0)`` with ``G = 1e8 /s`` (dynsim updates
  it after each step; both tend to the exact running maximum).
- Prescribed stretch: a PWL voltage source on ``x``.

Which terms exist is decided at the scene's values (a spring of 0 N/m, ideal electrodes, a neo-Hookean
spring, inertia off: no element, no parameter); every parameter present can be changed on the ``X`` line
or with ``alterparam``. The complete decks (:func:`export_netlist`) run the scene's analysis: ``.tran`` from
rest for a transient, ``.ac`` about the DC bias for small-signal and blocking scenes, ``.dc`` over the
stable branch for a quasi-static scene. A block SPICE cannot express raises :class:`~dynsim.errors.SpiceError`
naming it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..blocks.drive import Waveform
from ..errors import SceneError, SpiceError
from ..mechanics import Mechanics
from ..scene import Scene
from ..solve import MAX_BREAKPOINTS, breakpoint_count
from ..system import DeaSystem
from .expr import Sym, num
from .netlist import LINE_MAX, Functions, Netlist, wrap

__all__ = ["LINE_MAX", "SpiceSettings", "SubcktParameter", "export_netlist", "small_signal_deck", "subckt_name",
           "subckt_parameters", "subckt_text", "transient_deck", "ac_deck", "dc_deck"]


@dataclass
class SpiceSettings:
    """ngspice transient settings used by the deck (recorded in crosscheck summaries)."""

    reltol: float = 1e-7
    abstol: float = 1e-15
    vntol: float = 1e-9
    chgtol: float = 1e-18
    method: str = "trap"
    # ngspice's pivot threshold relative to the column's largest entry (default 1e-3): under the default the
    # sparse LU of these decks fills in (271,347 of 276,999 entries at N = 512, 95 % of ngspice's time);
    # 1e-12 keeps it at the matrix's own ~2N entries with the same answer (benchmarks/RESULTS.md)
    pivrel: float = 1e-12
    max_step_s: float | None = None  # default: t_end / 10000, and 1/(200 f) for a sine or square
    output_points: int | None = None  # default: the scene's

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _check_expressible(scene: Scene) -> None:
    if scene.drive.waveform == "function":
        raise SpiceError("block 'drive' (waveform = 'function'): a Python function of time has no SPICE form; "
                         "use 'pwl' with its samples")
    if scene.drive.current_limit_A is not None:
        raise SpiceError("block 'drive' (current_limit_A): the smooth limiter acts on the current through the source "
                         "resistance and the first electrode link together, which no SPICE element reproduces")


def subckt_name(scene: Scene) -> str:
    return "dea_" + "".join(c if c.isalnum() else "_" for c in scene.name)


# -- the parameters -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SubcktParameter:
    """One ``.subckt`` parameter: its name in the netlist, default (the scene's value), unit, scene key."""

    name: str
    value: float
    unit: str
    key: str
    meaning: str


def subckt_parameters(system: DeaSystem) -> list[SubcktParameter]:
    """The physical constants of ``system`` that its subckt takes as parameters, in the order of the header.

    Every constant that enters the model is one, except where the scene switches a term off (a zero spring,
    load, electrode modulus or sheet resistance, an infinite Gent lock, inertia off): that term has no
    element and no parameter. ``lam0`` is a parameter only where the rest stretch has no closed form (force
    loads without a prestretch)."""
    sc, mech = system.scene, system.mech
    d, el, ed, ld, mb = sc.device, sc.elastomer, sc.electrodes, sc.load, sc.membrane
    P = SubcktParameter
    out = [P("L0", d.length_m, "m", "device.length_m", "electroded reference length, along the current"),
           P("W0", d.width_m, "m", "device.width_m", "electroded reference width"),
           P("H", d.layer_thickness_m, "m", "device.layer_thickness_m", "reference thickness of one layer"),
           P("layers", d.layers, "-", "device.layers", "active layers (electrically in parallel)"),
           P("epsr", el.relative_permittivity, "-", "elastomer.relative_permittivity", "relative permittivity"),
           P("mu", el.shear_modulus_Pa, "Pa", "elastomer.shear_modulus_Pa", "equilibrium shear modulus mu_a")]
    if math.isfinite(el.lock_Jm):
        out.append(P("Jm", el.lock_Jm, "-", "elastomer.lock_Jm", "Gent lock of the equilibrium spring"))
    if system.inertia:
        out += [P("rho", el.density_kg_per_m3, "kg/m^3", "elastomer.density_kg_per_m3", "density"),
                P("kappa", mb.kappa, "-", "membrane.kappa", "inertia shape factor (12: centre fixed)")]
    if (system.inertia or system.damped) and not system.prescribed:
        out.append(P("cd", mb.damping_Pa_s, "Pa s", "membrane.damping_Pa_s", "linear damping c_d"))
    for k, b in enumerate(el.branches, 1):
        out += [P(f"mu{k}", b.shear_modulus_Pa, "Pa", f"elastomer.branches[{k - 1}].shear_modulus_Pa",
                  f"modulus of Maxwell branch {k}"),
                P(f"tau{k}", b.relaxation_time_s, "s", f"elastomer.branches[{k - 1}].relaxation_time_s",
                  f"relaxation time of branch {k}")]
        if math.isfinite(b.lock_Jm):
            out.append(P(f"Jm{k}", b.lock_Jm, "-", f"elastomer.branches[{k - 1}].lock_Jm", f"Gent lock of branch {k}"))
    if ed.sheet_resistance_ohm_per_sq > 0:
        out.append(P("rsq", ed.sheet_resistance_ohm_per_sq, "ohm/sq", "electrodes.sheet_resistance_ohm_per_sq",
                     "sheet resistance of one electrode at rest"))
        if ed.law == "percolation":
            out += [P("dratio", ed.density_ratio, "-", "electrodes.density_ratio",
                      "percolation: areal density over critical density at rest"),
                    P("pexp", ed.exponent, "-", "electrodes.exponent", "percolation exponent t")]
    if ed.capacitance_factor != 1.0:
        out.append(P("kc", ed.capacitance_factor, "-", "electrodes.capacitance_factor", "partial-coverage factor"))
    if ed.thickness_m > 0 and (ed.shear_modulus_Pa > 0 or (ld.kind == "force" and ld.true_stress_Pa != 0)):
        out.append(P("tp", ed.thickness_m, "m", "electrodes.thickness_m", "thickness of one electrode layer"))
    if ed.shear_modulus_Pa > 0:
        out.append(P("mup", ed.shear_modulus_Pa, "Pa", "electrodes.shear_modulus_Pa", "electrode modulus"))
    if ld.kind == "clamp":
        out.append(P("lamc", ld.stretch, "-", "load.stretch", "the clamped stretch"))
    elif ld.kind == "force":
        if ld.prestretch is not None:
            out.append(P("lamp", ld.prestretch, "-", "load.prestretch", "prestretch held by a dead load"))
        elif ld.dead_load_N != 0:
            out.append(P("Fdead", ld.dead_load_N, "N", "load.dead_load_N", "dead load"))
        if ld.true_stress_Pa != 0:
            out.append(P("strue", ld.true_stress_Pa, "Pa", "load.true_stress_Pa", "constant true lateral stress"))
        if ld.spring_N_per_m > 0:
            out.append(P("kspr", ld.spring_N_per_m, "N/m", "load.spring_N_per_m", "linear spring on the edge"))
            if ld.spring_rest_stretch is not None:
                out.append(P("lamspr", ld.spring_rest_stretch, "-", "load.spring_rest_stretch",
                             "stretch at which the spring is relaxed"))
        if ld.mass_kg > 0 and system.inertia:
            out.append(P("mass", ld.mass_kg, "kg", "load.mass_kg", "mass on the moving edge"))
        if _rest_stretch_form(system) == "parameter":
            out.append(P("lam0", system.lam0, "-", "(derived)", "rest stretch under the loads (recompute if you "
                                                                 "change loads or moduli: Mechanics.rest_stretch)"))
    return out


def _rest_stretch_form(system: DeaSystem) -> str:
    """How the subckt knows its rest stretch: 'clamp', 'prescribed', 'prestretch' (lam0 = lamp), 'unloaded'
    (lam0 = 1) or 'parameter' (no closed form: a parameter with dynsim's value)."""
    ld = system.scene.load
    if ld.kind != "force":
        return "clamp" if ld.kind == "clamp" else "prescribed"
    if ld.prestretch is not None and abs(system.lam0 - ld.prestretch) <= 1e-12 * ld.prestretch:
        return "prestretch"
    if system.lam0 == 1.0 and ld.dead_load_N == 0 and ld.true_stress_Pa == 0 and ld.spring_N_per_m == 0:
        return "unloaded"
    return "parameter"


def _symbolic_scene(scene: Scene, p: dict[str, Sym]) -> SimpleNamespace:
    """The scene's sections with the parameters as symbols (what ``Mechanics.from_scene`` reads)."""
    d, el, ed, ld, mb = scene.device, scene.elastomer, scene.electrodes, scene.load, scene.membrane

    def s(name, value):
        return p.get(name, value)

    return SimpleNamespace(
        device=dataclasses.replace(d, length_m=p["L0"], width_m=p["W0"], layer_thickness_m=p["H"],
                                   layers=p["layers"]),
        elastomer=dataclasses.replace(el, relative_permittivity=p["epsr"], shear_modulus_Pa=p["mu"],
                                      lock_Jm=s("Jm", el.lock_Jm), density_kg_per_m3=s("rho", el.density_kg_per_m3)),
        electrodes=dataclasses.replace(ed, thickness_m=s("tp", ed.thickness_m),
                                       shear_modulus_Pa=s("mup", ed.shear_modulus_Pa),
                                       capacitance_factor=s("kc", ed.capacitance_factor)),
        load=dataclasses.replace(ld, prestretch=s("lamp", ld.prestretch), dead_load_N=s("Fdead", ld.dead_load_N),
                                 true_stress_Pa=s("strue", ld.true_stress_Pa),
                                 spring_N_per_m=s("kspr", ld.spring_N_per_m),
                                 spring_rest_stretch=s("lamspr", ld.spring_rest_stretch),
                                 mass_kg=s("mass", ld.mass_kg)),
        membrane=dataclasses.replace(mb, kappa=s("kappa", mb.kappa), damping_Pa_s=s("cd", mb.damping_Pa_s)),
        drive=scene.drive, analysis=scene.analysis)


_MODE_FUNCS = {"I1": ("i1", ("l",), "first invariant I1 at stretch l (MODEL.md 1)"),
               "dI1": ("di1", ("l",), "dI1/dl"),
               "cap": ("cap", ("l",), "capacitance factor c(l): one layer is eps A0 c(l) / H"),
               "dcap": ("dcap", ("l",), "dc/dl"),
               "area_stretch": ("area", ("l",), "in-plane area stretch lambda1 lambda2"),
               "resistance_shape": ("rshape", ("l",), "lambda1 / lambda2")}
_MECH_FUNCS = {"elastic_stress": ("sel", ("l",), "elastic stress s_a + s_electrode [Pa] at stretch l (MODEL.md 2, 4)"),
               "load_stress": ("sload", ("l",), "stress of the force-type loads [Pa]"),
               "maxwell_coefficient": ("emax", ("l",), "Maxwell stress per mean squared voltage e(l) [F/m^3]")}


def _header(system: DeaSystem, params: list[SubcktParameter]) -> list[str]:
    sc = system.scene
    name = subckt_name(sc)
    electrode = ("ideal electrodes" if sc.electrodes.sheet_resistance_ohm_per_sq == 0 else
                 f"{system.N}-segment electrode line ({sc.electrodes.law} sheet resistance)")
    load = {"clamp": "clamped", "prescribed": "prescribed stretch history"}.get(sc.load.kind, "force-loaded")
    rest = {"clamp": "lamc", "prescribed": f"{num(system.lam0)} (the history's start)", "prestretch": "lamp",
            "unloaded": "1", "parameter": "the parameter lam0"}[_rest_stretch_form(system)]
    lines = [
        f"* {name}: dielectric elastomer actuator exported by dynsim from scene '{sc.name}' (docs/spice.md)",
        f"*   {sc.device.mode} film, {load}, {electrode},",
        f"*   inertia {'on' if system.inertia else 'off'}, {system.K} Maxwell branches; equations of MODEL.md 1-6",
        "* Pins",
        "*   tab    contact tab of the electrodes; the terminal current flows in here [V, A]",
        "*   ret    return electrode [V]",
        "*   lam    output: V(lam) is the stretch lambda1 [1 V = stretch 1]",
        "*   force  input: V(force) is an extra force on the face W0*layers*H, like a dead load [1 V = 1 N];",
        "*          may be left open (0 N): tied to ground inside through 1e12 ohm",
        "* Parameters (SI units; defaults are the scene's; override on the X line, e.g.",
        f"*   X1 tab 0 lam force {name} layers=2 H=0.5e-3, or with alterparam {name} layers=2 + reset)",
    ]
    w = max(len(f"{p.name}={num(p.value)}") for p in params)
    for p in params:
        lines.append(f"*   {p.name + '=' + num(p.value):<{w}}  {'[' + p.unit + ']':<9} {p.meaning} ({p.key})")
    lines += [f"* Internal nodes are offsets from the rest stretch lam0 = {rest} at zero voltage: start a",
              "* transient from rest with 'uic'. Which terms exist was decided at the scene's values.",
              "* Internal nodes: v(x) = stretch - lam0, v(v<j>) = segment voltages [V], v(vsq) = their mean square",
              "* [V^2]" + (", v(w) = stretch rate [1/s]" if system.inertia else "")
              + (", v(xi<k>) = viscous stretch - lam0" if system.K else "")
              + (", v(react) = force of the clamp on the film [N]" if system.prescribed else "") + "."]
    return lines


def _subckt(system: DeaSystem) -> tuple[list[str], Netlist]:
    """(header and ``.subckt`` line, the body) of the actuator's parameterised subckt."""
    scene = system.scene
    _check_expressible(scene)
    params = subckt_parameters(system)
    p = {q.name: Sym(q.name, value=float(q.value)) for q in params}
    net = Netlist()
    for q in params:
        net.reserve(q.name)
    mech = Mechanics.from_scene(_symbolic_scene(scene, p))  # the same constructor, on symbols
    mode = Functions(net, mech.mode, _MODE_FUNCS)
    form = _rest_stretch_form(system)
    lam0 = {"clamp": p.get("lamc"), "prestretch": p.get("lamp"), "unloaded": 1.0,
            "prescribed": system.lam0, "parameter": p.get("lam0")}[form]
    if form != "parameter":
        lam0 = net.param("lam0", lam0, "rest stretch at zero voltage", always=True)
    eps = net.param("eps", mech.eps, "permittivity [F/m]")
    s_dead = net.param("sdead", mech.s_dead, "dead-load stress [Pa]" + (" holding the prestretch lamp"
                                                                       if "lamp" in p else ""))
    mech = dataclasses.replace(mech, mode=mode, eps=eps, s_dead=s_dead)
    fmech = Functions(net, mech, _MECH_FUNCS)
    sheet = dataclasses.replace(system.sheet, mode=mode, lam_dep=lam0, R_sq0=p.get("rsq", 0.0),
                                D=p.get("dratio", system.sheet.D), t=p.get("pexp", system.sheet.t))
    line = dataclasses.replace(system.line, L0=p["L0"], W0=p["W0"], n=p["layers"], mode=mode)
    branches = [(p[f"mu{k}"], p.get(f"Jm{k}", math.inf), p[f"tau{k}"]) for k in range(1, system.K + 1)]
    # the stretch in expressions is lam0 + v(x), never v(lam): with 'uic' every node starts at 0 V, and
    # a stretch of 0 in the first Newton iterate would divide by zero
    lam = lam0 + Sym("v(x)")
    net.element("Blam lam 0", f"v={lam}")
    net.element("Rforce force 0", 1e12)
    mean_v2 = system.electrode.spice(net, lam, fmech, sheet, line, lam0)
    lam_t, lam_s = (system._lam_t, system._lam_s) if system.prescribed else (None, None)
    system.membrane.spice(net, lam, mean_v2, fmech, branches, lam0, lam_t, lam_s)
    head = _header(system, params)
    opening = f".subckt {subckt_name(scene)} tab ret lam force params: " + " ".join(
        f"{q.name}={num(q.value)}" for q in params)
    return head + wrap(opening, 110), net


def subckt_text(system: DeaSystem) -> str:
    """The actuator's parameterised ``.subckt ... .ends`` block with its header, to include in a user's own
    circuit (docs/spice.md)."""
    head, net = _subckt(system)
    name = subckt_name(system.scene)
    return "\n".join([*head, *net.lines(), f".ends {name}"]) + "\n"


# -- complete decks -------------------------------------------------------------------------------------------
def _source_spec(system: DeaSystem, t_end: float) -> str:
    scene = system.scene
    w = Waveform(scene.drive)
    d = scene.drive
    if d.waveform == "dc":
        return f"DC {num(w(0.0))}"
    if d.waveform == "sine":
        return f"DC {num(d.bias_V)} SIN({num(d.bias_V)} {num(d.amplitude_V)} {num(d.frequency_Hz)} 0 0 0)"
    # every other waveform is piecewise linear between its breakpoints, each a corner of the PWL source: as
    # many as a run may restart at (counted before any is listed)
    n, key, value = breakpoint_count(system, t_end)
    if n > MAX_BREAKPOINTS:
        raise SceneError(key, value, f"at most {MAX_BREAKPOINTS} corners of the deck's PWL source before t_end = "
                                     f"{t_end:g} s; this makes {n}: fewer periods or stairs, or a shorter t_end")
    times = [0.0, *w.breakpoints(t_end), t_end]
    pts = " ".join(f"{num(t)} {num(w(t))}" for t in times)
    return f"DC {num(w(0.0))} PWL({pts})"


def _deck(system: DeaSystem, what: str, source: str, analysis: list[str]) -> str:
    """Title, the subckt, the scene's source behind its series resistance, the force pin at 0 N, the analysis."""
    scene = system.scene
    R_s = scene.drive.series_resistance_ohm
    drive_node = "src" if R_s > 0 else "tab"
    lines = [f"* dynsim deck of scene '{scene.name}': {what} ({system.N} segment{'s' if system.N > 1 else ''}, inertia "
             f"{'on' if system.inertia else 'off'}, {system.K} viscous branches; docs/spice.md)",
             subckt_text(system).rstrip("\n"),
             "* the scene's drive behind its series resistance; the force pin at 0 N"]
    lines += wrap(f"Vsrc {drive_node} 0 {source}")
    if R_s > 0:
        lines.append(f"Rs src tab {num(R_s)}")
    lines += ["Vforce force 0 DC 0", f"Xdea tab 0 lam force {subckt_name(scene)}", *analysis, ".end"]
    return "\n".join(lines) + "\n"


def transient_deck(system: DeaSystem, t_end: float | None = None, settings: SpiceSettings | None = None) -> str:
    """A complete ngspice deck: the actuator subckt, the scene's drive behind its series resistance, and a
    ``.tran`` from rest (``uic``)."""
    scene = system.scene
    st = settings or SpiceSettings()
    t_end = t_end or scene.analysis.t_end_s
    n_out = st.output_points or scene.analysis.output_points
    max_step = st.max_step_s or _default_max_step(scene, t_end)
    return _deck(system, ".tran from rest", _source_spec(system, t_end), [
        _options(st), f".tran {num(t_end / (n_out - 1))} {num(t_end)} 0 {num(max_step)} uic"])


def _options(st: SpiceSettings) -> str:
    # ngspice's default reltol (1e-3) also ends its Newton iterations in .op and .dc: tighten it everywhere
    return (f".options reltol={num(st.reltol)} abstol={num(st.abstol)} vntol={num(st.vntol)} "
            f"chgtol={num(st.chgtol)} pivrel={num(st.pivrel)} method={st.method}")


def _default_max_step(scene: Scene, t_end: float) -> float:
    # trapezoidal phase error at the membrane resonance sets the floor (STACK-NOTES 11): keep steps small
    h = t_end / 10000.0
    if scene.drive.waveform in ("sine", "square"):
        h = min(h, 1.0 / (200.0 * scene.drive.frequency_Hz))
    return h


def small_signal_deck(system: DeaSystem, f_start: float, f_stop: float, points_per_decade: int = 20) -> str:
    """The deck's ``.ac`` about its operating point: the source at the drive's DC value with ``AC 1``, the film
    relaxed there (ngspice's ``.op``), ``points_per_decade`` log-spaced frequencies [Hz]."""
    from ..analysis.frequency import dc_bias

    bias = dc_bias(system.scene)
    return _deck(system, f".ac about the {num(bias)} V bias", f"DC {num(bias)} AC 1",
                 [_options(SpiceSettings()), f".ac dec {int(points_per_decade)} {num(f_start)} {num(f_stop)}"])


def ac_deck(system: DeaSystem) -> str:
    """:func:`small_signal_deck` on the scene's frequency band, with at least the scene's points per decade
    (``.ac dec`` has a whole number of points per decade; dynsim's grid is ``frequency_points`` log-spaced)."""
    a = system.scene.analysis
    if not a.f_stop_Hz > a.f_start_Hz:
        raise SceneError("analysis.f_stop_Hz", a.f_stop_Hz, f"> analysis.f_start_Hz = {a.f_start_Hz:g} Hz")
    decades = math.log10(a.f_stop_Hz / a.f_start_Hz)
    ppd = max(1, math.ceil((a.frequency_points - 1) / decades - 1e-9))
    return small_signal_deck(system, a.f_start_Hz, a.f_stop_Hz, ppd)


# the .dc sweep stops this fraction below the EMI voltage: past the fold there is no equilibrium nearby
_DC_EMI_MARGIN = 0.98
# without an EMI, up to this fraction of the highest voltage on dynsim's curve (which ends near the lock)
_DC_TOP_FRACTION = 0.9


def dc_deck(system: DeaSystem, points: int | None = None) -> str:
    """The relaxed equilibrium curve as a ``.dc`` sweep of the source from 0 V along the stable branch: to
    just below the electromechanical instability (past it no equilibrium is nearby, ngspice would not
    converge), else to 90 % of the highest voltage of dynsim's quasi-static curve. ``points`` defaults to
    the scene's ``analysis.points`` (at most 2000)."""
    from ..analysis.quasistatic import solve_quasistatic

    qs = solve_quasistatic(system.scene)
    top = _DC_EMI_MARGIN * qs.emi.voltage_V if qs.emi is not None else _DC_TOP_FRACTION * float(np.max(qs.voltage_V))
    n = points or min(system.scene.analysis.points, 2000)
    step = top / (n - 1)
    return _deck(system, f".dc sweep of the relaxed equilibrium, 0 to {top:.6g} V", "DC 0",
                 [_options(SpiceSettings()), f".dc Vsrc 0 {num(top)} {num(step)}"])


def export_netlist(scene: Scene, settings: SpiceSettings | None = None) -> str:
    """The complete deck of ``scene`` for its analysis (its plan decides N and the blocks, as for a dynsim
    run): ``.tran`` from rest for a transient (``settings`` apply), ``.ac`` about the DC bias over the scene's
    band for small-signal and blocking scenes, ``.dc`` along the stable branch for a quasi-static scene."""
    from ..plan import planned_system

    kind = scene.analysis.kind
    if kind == "large_signal":
        raise SpiceError(f"scene '{scene.name}' (analysis.kind = 'large_signal'): a large-signal sweep is one "
                         "periodic steady state per frequency, which no single ngspice analysis runs; export "
                         "the transient at one frequency (kind = 'transient') or the small-signal .ac deck "
                         "(kind = 'small_signal')")
    if kind == "quasistatic":
        return dc_deck(_dc_system(scene))
    system = planned_system(scene)
    if kind in ("small_signal", "blocking"):
        return ac_deck(system)
    return transient_deck(system, settings=settings)


def _dc_system(scene: Scene) -> DeaSystem:
    """The scene with ideal electrodes behind 1 ohm: no current flows at a relaxed equilibrium, so neither
    matters (dynsim's quasi-static analysis has no electrodes either), and a percolating electrode's
    resistance, which grows without bound towards its loss of percolation, would leave the segment nodes
    floating in ngspice's DC matrix."""
    scene = scene.replace(electrodes={"law": "constant", "sheet_resistance_ohm_per_sq": 0.0},
                          drive={"series_resistance_ohm": 1.0, "current_limit_A": None},
                          analysis={"segments": 1, "electrode_model": "ladder"})
    return DeaSystem.from_scene(scene, ledger=False)
