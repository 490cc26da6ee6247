"""Netlists: a SPICE-syntax subset read into the element list, the element list printed back, PySpice
circuits imported, and a runnable ngspice deck written (docs/circuits.md lists the subset).

Supported lines (case-insensitive; ``*`` comments, ``;`` inline comments, ``+`` continuations):

    .title TEXT
    R<name> n1 n2 value
    C<name> n1 n2 value [IC=v]
    L<name> n1 n2 value [RSER=r] [IC=i]          (RSER: winding resistance, LTspice's spelling)
    K<name> L<a> L<b> k
    V<name> n+ n- [DC] v | [DC v] [AC ...] PULSE(v1 v2 td tr tf pw per) | SIN(vo va f [0 [0 [0]]]) | PWL(t v ...)
    I<name> n+ n- (as V; amperes)
    D<name> anode cathode model
    S<name> n+ n- nc+ nc- model [ON|OFF]         (SPICE voltage-controlled switch)
    S<name> n+ n- model [ON|OFF]                 (dynsim: a switch that a controller drives)
    W<name> n+ n- Vsense model [ON|OFF]          (SPICE current-controlled switch)
    X<name> tab ret dea                          (the actuator; 'dea' is the reserved subcircuit name)
    .model NAME D(VF= RON= GOFF= VSMOOTH=)       (forward drop + on-resistance, smoothed)
    .model NAME D(IS= N= RS=)                    (exponential junction with series resistance)
    .model NAME SW(RON= ROFF= VT= VH=)   .model NAME CSW(RON= ROFF= IT= IH=)
    .end

Values take SPICE's scale suffixes ``t g meg k m u n p f`` (case-insensitive, so ``M`` is milli; trailing
unit letters are ignored: ``10uF``, ``1kOhm``). Anything else is rejected with an error naming the line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from decimal import Decimal

from ..errors import SceneError
from ..scene import Drive
from .elements import (GROUND, ActuatorPort, Capacitor, Circuit, Coupling, CurrentSource, Diode, DiodeModel,
                       Inductor, Resistor, Switch, SwitchModel, VoltageSource)

ACTUATOR_SUBCKT = "dea"
_SUFFIX = {"t": 12, "g": 9, "meg": 6, "k": 3, "m": -3, "u": -6, "n": -9, "p": -12, "f": -15}
_VALUE = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:e[+-]?\d+)?)(meg|[tgkmunpf])?([a-z]*)$", re.IGNORECASE)
_DIODE_DROP = {"VF": "forward_V", "RON": "on_resistance_ohm", "GOFF": "off_conductance_S", "VSMOOTH": "smoothing_V"}
_DIODE_EXP = {"IS": "saturation_current_A", "N": "emission_coefficient", "RS": "series_resistance_ohm"}


class _Line:
    def __init__(self, number: int, text: str):
        self.number, self.text = number, text

    def error(self, valid: str, detail: str = "") -> SceneError:
        return SceneError(f"circuit.netlist line {self.number}", self.text, valid, detail)


# -- values ------------------------------------------------------------------------------------------------
def parse_value(token: str, line: _Line | None = None) -> float:
    """A SPICE number with an optional scale suffix (exact decimal scaling: ``2.2u`` is ``2.2e-6``)."""
    m = _VALUE.match(token.strip())
    if not m:
        err = SceneError("circuit.netlist value", token, "a number with an optional suffix t g meg k m u n p f")
        raise (line.error("a number with an optional suffix t g meg k m u n p f", f"not a number: {token!r}")
               if line else err)
    exp = _SUFFIX[m.group(2).lower()] if m.group(2) else 0
    return float(Decimal(m.group(1)).scaleb(exp))


def format_value(x: float) -> str:
    """The shortest SPICE spelling of ``x`` with an engineering suffix that :func:`parse_value` reads back
    exactly."""
    x = float(x)
    if x == 0.0:
        return "0"
    if not math.isfinite(x):
        raise SceneError("circuit.netlist value", x, "a finite number")
    d = Decimal(repr(x))
    e3 = 3 * math.floor(math.log10(abs(x)) / 3)
    if -15 <= e3 <= 12:
        m = d.scaleb(-e3).normalize()
        text = f"{m:f}"
        if "." in text:
            text = text.rstrip("0").rstrip(".")
        suffix = {v: k for k, v in _SUFFIX.items()}.get(e3, "")
        out = text + suffix
        if parse_value(out) == x:
            return out
    return repr(x)


# -- tokens ------------------------------------------------------------------------------------------------
def _logical_lines(text: str) -> list[_Line]:
    out: list[_Line] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        body = raw.split(";", 1)[0]
        body = re.split(r"\s\$\s", body, maxsplit=1)[0].rstrip()
        stripped = body.strip()
        if not stripped or stripped.startswith("*"):
            continue
        if stripped.startswith("+"):
            if not out:
                raise _Line(number, raw.strip()).error("a continuation after a line", "nothing to continue")
            out[-1].text += " " + stripped[1:].strip()
            continue
        out.append(_Line(number, stripped))
    return out


def _tokens(text: str) -> list[str]:
    """Split on blanks and commas; parentheses are their own tokens; ``k = v`` becomes ``k=v``."""
    text = re.sub(r"\s*=\s*", "=", text)
    text = text.replace("(", " ( ").replace(")", " ) ").replace(",", " ")
    return text.split()


def _group(tokens: list[str], start: int, line: _Line) -> tuple[list[str], int]:
    """The tokens between the parentheses that open at ``tokens[start]``; returns (inner, index after)."""
    if start >= len(tokens) or tokens[start] != "(":
        raise line.error("a parenthesised list", f"expected '(' after {tokens[start - 1]!r}")
    try:
        end = tokens.index(")", start)
    except ValueError:
        raise line.error("balanced parentheses", "missing ')'") from None
    return tokens[start + 1:end], end + 1


def _params(items: list[str], line: _Line, allowed: dict) -> dict[str, float]:
    out: dict[str, float] = {}
    for it in items:
        key, eq, val = it.partition("=")
        if not eq:
            raise line.error("KEY=value parameters", f"{it!r} is not KEY=value")
        key = key.upper()
        if key not in allowed:
            raise line.error("parameters " + ", ".join(allowed), f"unsupported parameter {key}")
        out[key] = parse_value(val, line)
    return out


# -- parsing ---------------------------------------------------------------------------------------------
def parse_netlist(text: str, title: str = "dynsim circuit") -> Circuit:
    """Read a netlist of the supported subset (module docstring) into a :class:`Circuit`.

    Raises
    ------
    SceneError
        Naming the line number and text of the first unsupported or malformed line.
    """
    lines = _logical_lines(text)
    models: dict[str, object] = {}
    for ln in lines:
        if ln.text.lower().startswith(".model"):
            name, model = _parse_model(ln)
            if name in models:
                raise ln.error("one .model card per name", f"model {name} is defined twice")
            models[name] = model
    elements = []
    for ln in lines:
        low = ln.text.lower()
        if low.startswith(".model"):
            continue
        if low.startswith(".title"):
            title = ln.text[6:].strip()
            continue
        if low == ".end":
            break
        if low.startswith("."):
            raise ln.error("the cards .title, .model and .end (analyses and options come from the scene)",
                           f"unsupported card {ln.text.split()[0]}")
        try:
            elements.append(_parse_element(ln, models))
        except SceneError as exc:
            if exc.key.startswith("circuit.netlist line"):
                raise
            raise ln.error(exc.valid, f"{exc.key} = {exc.value!r}") from None
    try:
        return Circuit(tuple(elements), (), title)
    except SceneError as exc:
        raise SceneError(exc.key, exc.value, exc.valid, "in the netlist") from None


def _parse_model(ln: _Line):
    tok = _tokens(ln.text)
    if len(tok) < 3:
        raise ln.error(".model NAME D(...) | SW(...) | CSW(...)")
    name, kind = tok[1].upper(), tok[2].upper()
    inner: list[str] = []
    if len(tok) > 3:
        inner, end = _group(tok, 3, ln)
        if end != len(tok):
            raise ln.error(".model NAME TYPE(params)", "text after the parameters")
    if kind == "D":
        keys = {it.partition("=")[0].upper() for it in inner}
        if keys & set(_DIODE_DROP) and keys & set(_DIODE_EXP):
            raise ln.error("either the drop model (VF, RON, GOFF, VSMOOTH) or the exponential model (IS, N, RS)",
                           "parameters of both")
        drop = bool(keys & set(_DIODE_DROP))
        table = _DIODE_DROP if drop else _DIODE_EXP
        p = _params(inner, ln, table)
        return name, DiodeModel(name, "drop" if drop else "exp", **{table[k]: v for k, v in p.items()})
    if kind in ("SW", "CSW"):
        t, h = ("IT", "IH") if kind == "CSW" else ("VT", "VH")
        p = _params(inner, ln, {"RON": 0, "ROFF": 0, t: 0, h: 0})
        roff = p.get("ROFF", 1e12)  # ngspice's defaults: RON = 1, ROFF = 1/gmin
        if roff <= 0.0:
            raise ln.error("ROFF > 0", f"ROFF = {roff}")
        return name, SwitchModel(name, p.get("RON", 1.0), 1.0 / roff, p.get(t, 0.0), p.get(h, 0.0), kind == "CSW")
    raise ln.error("model types D, SW and CSW", f"unsupported model type {kind}")


def _model(models: dict, name: str, cls, ln: _Line):
    m = models.get(name.upper())
    if not isinstance(m, cls):
        raise ln.error(f"a .model card of type {'D' if cls is DiodeModel else 'SW/CSW'} named {name.upper()}",
                       "unknown model")
    return m


def _parse_element(ln: _Line, models: dict):
    tok = _tokens(ln.text)
    name, letter = tok[0], tok[0][0].upper()
    n = len(tok)

    def need(count: int, form: str):
        if n < count:
            raise ln.error(form, "too few fields")

    if letter in "RCL":
        need(4, f"{letter}name n1 n2 value")
        value = parse_value(tok[3], ln)
        allowed = {"R": {}, "C": {"IC": 0}, "L": {"IC": 0, "RSER": 0}}[letter]
        p = _params(tok[4:], ln, allowed) if allowed or n > 4 else {}
        if letter == "R":
            return Resistor(name, tok[1], tok[2], value)
        if letter == "C":
            return Capacitor(name, tok[1], tok[2], value, p.get("IC", 0.0))
        return Inductor(name, tok[1], tok[2], value, p.get("RSER", 0.0), p.get("IC", 0.0))
    if letter == "K":
        if n != 4:
            raise ln.error("Kname Lname1 Lname2 k")
        return Coupling(name, tok[1], tok[2], parse_value(tok[3], ln))
    if letter in "VI":
        need(4, f"{letter}name n+ n- value or waveform")
        drive = _parse_source(tok[3:], ln)
        cls = VoltageSource if letter == "V" else CurrentSource
        return cls(name, tok[1], tok[2], drive)
    if letter == "D":
        if n != 4:
            raise ln.error("Dname anode cathode model")
        return Diode(name, tok[1], tok[2], _model(models, tok[3], DiodeModel, ln))
    if letter in "SW":
        state = tok[-1].upper() if tok[-1].upper() in ("ON", "OFF") else None
        body = tok[:-1] if state else tok
        initial = state == "ON"
        if letter == "W":
            if len(body) != 5:
                raise ln.error("Wname n+ n- Vsense model [ON|OFF]")
            m = _model(models, body[4], SwitchModel, ln)
            return Switch(name, body[1], body[2], m, initial, ("i", body[3]))
        if len(body) == 6:
            m = _model(models, body[5], SwitchModel, ln)
            return Switch(name, body[1], body[2], m, initial, ("v", body[3], body[4]))
        if len(body) == 4:
            return Switch(name, body[1], body[2], _model(models, body[3], SwitchModel, ln), initial)
        raise ln.error("Sname n+ n- nc+ nc- model [ON|OFF] or Sname n+ n- model [ON|OFF]")
    if letter == "X":
        if n != 4 or tok[3].lower() != ACTUATOR_SUBCKT:
            raise ln.error(f"Xname tab ret {ACTUATOR_SUBCKT} (the actuator is the only subcircuit)")
        return ActuatorPort(name, tok[1], tok[2])
    raise ln.error("elements R, C, L, K, V, I, D, S, W and X", f"unsupported element letter {letter}")


def _parse_source(tok: list[str], ln: _Line) -> Drive:
    """The value part of a V/I line as a Drive section (the transient function wins over ``DC``)."""
    dc, func, args = None, None, None
    k = 0
    while k < len(tok):
        word = tok[k].upper()
        if word == "DC":
            if k + 1 >= len(tok):
                raise ln.error("DC value")
            dc, k = parse_value(tok[k + 1], ln), k + 2
        elif word == "AC":  # small-signal magnitude and phase: not part of a transient
            k += 1
            while k < len(tok) and _VALUE.match(tok[k]):
                k += 1
        elif word in ("PULSE", "SIN", "PWL"):
            if func is not None:
                raise ln.error("one transient function", f"{func} and {word}")
            inner, k = _group(tok, k + 1, ln)
            func, args = word, [parse_value(x, ln) for x in inner]
        elif _VALUE.match(tok[k]) and dc is None and func is None and k == 0:
            dc, k = parse_value(tok[k], ln), k + 1
        else:
            raise ln.error("DC value, AC spec, PULSE(...), SIN(...) or PWL(...)", f"unexpected {tok[k]!r}")
    if func is None:
        if dc is None:
            raise ln.error("a source value")
        return Drive(waveform="dc", amplitude_V=dc, bias_V=0.0)
    if func == "SIN":
        if not 3 <= len(args) <= 6 or any(a != 0.0 for a in args[3:]):
            raise ln.error("SIN(vo va freq) with delay, damping and phase 0 (dynsim's sine)")
        return Drive(waveform="sine", bias_V=args[0], amplitude_V=args[1], frequency_Hz=args[2])
    if func == "PWL":
        if len(args) < 2 or len(args) % 2:
            raise ln.error("PWL(t1 v1 t2 v2 ...)", "an odd number of values")
        times, values = args[0::2], args[1::2]
        if any(b <= a for a, b in zip(times, times[1:])) or times[0] < 0.0:
            raise ln.error("PWL times >= 0 and increasing")
        return Drive(waveform="pwl", times_s=times, voltages_V=values)
    if len(args) != 7:
        raise ln.error("PULSE(v1 v2 td tr tf pw per) with all seven values")
    v1, v2, td, tr, tf, pw, per = args
    if tr != tf or tr <= 0.0 or per <= 0.0 or pw < 0.0 or tr + pw + tf > per or 4.0 * tr > per:
        raise ln.error("PULSE with tr = tf > 0, tr <= per/4 and tr + pw + tf <= per (dynsim's square wave)")
    return Drive(waveform="square", bias_V=0.5 * (v1 + v2), amplitude_V=0.5 * (v2 - v1), start_s=td, rise_s=tr,
                 frequency_Hz=1.0 / per, duty=(tr + pw) / per)


def from_pyspice(circuit) -> Circuit:
    """A PySpice ``Circuit`` as a dynsim circuit: PySpice writes its netlist (its element classes and
    formatter), this module reads it. Subcircuit instances other than the actuator (``X... dea``), analyses
    and PySpice features outside the subset raise a SceneError naming the line."""
    return parse_netlist(str(circuit))


# -- printing ----------------------------------------------------------------------------------------------
def _inverse(target: float, forward, guess: float) -> float:
    """The float ``x`` with the shortest decimal spelling near ``guess`` for which ``forward(x) == target``
    (printed values must read back exactly: a period that gives the frequency, ROFF that gives G_off)."""
    for digits in range(1, 18):
        x = float(f"{guess:.{digits}g}")
        if forward(x) == target:
            return x
    for direction in (math.inf, -math.inf):
        x = guess
        for _ in range(64):
            if forward(x) == target:
                return x
            x = math.nextafter(x, direction)
    raise SceneError("circuit.netlist value", target, "a value that a SPICE card can carry exactly")


def format_source(drive: Drive) -> str:
    """A Drive as the value part of a SPICE source line (step, ramp and staircase as their exact PWL)."""
    d, f = drive, format_value
    w = d.waveform
    if w == "dc":
        return f"DC {f(d.bias_V + d.amplitude_V)}"
    if w == "sine":
        return f"SIN({f(d.bias_V)} {f(d.amplitude_V)} {f(d.frequency_Hz)})"
    if w == "square":
        v1, v2 = d.bias_V - d.amplitude_V, d.bias_V + d.amplitude_V
        per = _inverse(d.frequency_Hz, lambda p: 1.0 / p, 1.0 / d.frequency_Hz)
        pw = _inverse(d.duty, lambda x: (d.rise_s + x) / per, d.duty * per - d.rise_s)
        return f"PULSE({f(v1)} {f(v2)} {f(d.start_s)} {f(d.rise_s)} {f(d.rise_s)} {f(pw)} {f(per)})"
    if w == "pwl":
        pts = zip(d.times_s, [d.bias_V + v for v in d.voltages_V])
    elif w in ("step", "ramp"):
        pts = [(0.0, d.bias_V), (d.start_s, d.bias_V), (d.start_s + d.rise_s, d.bias_V + d.amplitude_V)]
    elif w == "staircase":
        pts = [(0.0, d.bias_V)]
        for k in range(d.steps):
            base = d.start_s + k * d.step_duration_s
            pts += [(base, d.bias_V + k * d.step_V), (base + d.rise_s, d.bias_V + (k + 1) * d.step_V)]
    else:
        raise SceneError("circuit.source.waveform", w, "a waveform SPICE can express (not a Python function)")
    pts = list(pts)
    pts = [p for k, p in enumerate(pts) if k == 0 or p[0] > pts[k - 1][0]]
    return "PWL(" + " ".join(f"{f(t)} {f(v)}" for t, v in pts) + ")"


def _model_card(m) -> str:
    f = format_value
    if isinstance(m, DiodeModel):
        if m.kind == "drop":
            return (f".model {m.name} D(VF={f(m.forward_V)} RON={f(m.on_resistance_ohm)} "
                    f"GOFF={f(m.off_conductance_S)} VSMOOTH={f(m.smoothing_V)})")
        return (f".model {m.name} D(IS={f(m.saturation_current_A)} N={f(m.emission_coefficient)} "
                f"RS={f(m.series_resistance_ohm)})")
    t, h, kind = ("IT", "IH", "CSW") if m.current_controlled else ("VT", "VH", "SW")
    roff = _inverse(m.off_conductance_S, lambda r: 1.0 / r, 1.0 / m.off_conductance_S)
    return (f".model {m.name} {kind}(RON={f(m.on_resistance_ohm)} ROFF={f(roff)} "
            f"{t}={f(m.threshold)} {h}={f(m.hysteresis)})")


def element_line(el) -> str:
    """One element as its netlist line (dynsim's subset)."""
    f = format_value
    if isinstance(el, Resistor):
        return f"{el.name} {el.a} {el.b} {f(el.resistance_ohm)}"
    if isinstance(el, Capacitor):
        return f"{el.name} {el.a} {el.b} {f(el.capacitance_F)}" + (f" IC={f(el.initial_V)}" if el.initial_V else "")
    if isinstance(el, Inductor):
        return (f"{el.name} {el.a} {el.b} {f(el.inductance_H)}"
                + (f" RSER={f(el.winding_resistance_ohm)}" if el.winding_resistance_ohm else "")
                + (f" IC={f(el.initial_A)}" if el.initial_A else ""))
    if isinstance(el, Coupling):
        return f"{el.name} {el.first} {el.second} {f(el.coupling)}"
    if isinstance(el, (VoltageSource, CurrentSource)):
        return f"{el.name} {el.a} {el.b} {format_source(el.drive)}"
    if isinstance(el, Diode):
        return f"{el.name} {el.a} {el.b} {el.model.name}"
    if isinstance(el, Switch):
        state = " ON" if el.initial_on else ""
        if not el.control:
            return f"{el.name} {el.a} {el.b} {el.model.name}{state}"
        if el.control[0] == "v":
            return f"{el.name} {el.a} {el.b} {el.control[1]} {el.control[2]} {el.model.name}{state}"
        return f"{el.name} {el.a} {el.b} {el.control[1]} {el.model.name}{state}"
    if isinstance(el, ActuatorPort):
        return f"{el.name} {el.a} {el.b} {ACTUATOR_SUBCKT}"
    raise SceneError("circuit.element", el, "a circuit element")


def _names_for_letter(el) -> None:
    letter = {Resistor: "R", Capacitor: "C", Inductor: "L", Coupling: "K", VoltageSource: "V",
              CurrentSource: "I", Diode: "D", ActuatorPort: "X"}.get(type(el))
    if isinstance(el, Switch):
        letter = "W" if el.control and el.control[0] == "i" else "S"
    if not el.name.startswith(letter):
        raise SceneError(f"circuit.{el.name}", el.name, f"a name starting with {letter} to be written as SPICE")


def format_netlist(circuit: Circuit) -> str:
    """The circuit as a netlist of the supported subset; :func:`parse_netlist` reads it back to the same
    elements. Controllers are listed as comments (they are data of the scene, not of the netlist)."""
    out = [f".title {circuit.title}"]
    models: dict[str, object] = {}
    for el in circuit.elements:
        _names_for_letter(el)
        out.append(element_line(el))
        m = getattr(el, "model", None)
        if m is not None:
            if m.name in models and models[m.name] != m:
                raise SceneError(f"circuit.{el.name}.model", m.name, "one definition per model name")
            models[m.name] = m
    out += [_model_card(m) for m in models.values()]
    for c in circuit.controllers:
        out.append(f"* controller {c.name}: drives {', '.join(c.switches)}; states {', '.join(s.name for s in c.states)}")
    out.append(".end")
    return "\n".join(out) + "\n"


# -- a runnable ngspice deck -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SubcktActuator:
    """The actuator in an ngspice deck as an instance of a subcircuit with pins ``tab ret lam force`` (the one
    :func:`dynsim.spice.export.subckt_text` writes): ``definition`` is its ``.subckt ... .ends`` text, written
    once at the top of the deck; ``lam_node`` receives the stretch [1 V = 1], ``force_node`` is held at 0 N."""

    subckt: str
    definition: str
    lam_node: str = "lam"
    force_node: str = "force"


def _gate_pwl(log: list[tuple[float, bool]], edge_s: float) -> str:
    """A 0/1 V gate through the logged switching instants: each edge spans ``t -+ edge_s/2``, so the gate
    crosses the switch threshold 0.5 V at the logged time."""
    f = format_value
    on0 = bool(log[0][1]) if log else False
    pts = [(0.0, float(on0))]
    prev = on0
    for t, on in log[1:] if log and log[0][0] == 0.0 else log:
        if on == prev:
            continue
        pts += [(t - 0.5 * edge_s, float(prev)), (t + 0.5 * edge_s, float(on))]
        prev = on
    return "PWL(" + " ".join(f"{f(t)} {f(v)}" for t, v in pts) + ")"


def to_ngspice(circuit: Circuit, t_end_s: float, max_step_s: float, actuator=None, switch_log: dict | None = None,
               options: dict | None = None, gate_edge_s: float = 1e-10, probes: tuple = (),
               gate_form: str = "switch") -> str:
    """A runnable ngspice deck of ``circuit`` with a ``.tran`` to ``t_end_s`` (``uic``: capacitors and inductors
    start at their initial values).

    What ngspice lacks is written in its terms: an inductor's ``RSER`` as a resistor to a node
    ``<name>_w``; the forward-drop diode as a B source of the same characteristic (the quadratic blend, or
    ``max()`` for a switched diode, whose knee ngspice handles by its own step control); a switch that a
    dynsim controller drives as an S switch whose gate ``g_<name>`` replays ``switch_log`` (``{switch:
    [(time_s, on), ...]}``, e.g. :attr:`Transient.switch_log`) with edges of ``gate_edge_s`` centred on the logged
    instants (without a log the gate holds the initial state); the actuator port as its fixed-capacitor model
    (``actuator``, a :class:`~dynsim.circuit.mna.FixedCapacitor`) behind its feed resistance, or as an instance
    of the actuator's subckt (``actuator``, a :class:`SubcktActuator`: the definition at the top, ``X<port> tab
    ret lam force <subckt>``, the force pin at 0 V). ``probes``: extra ``.save`` vectors. ``gate_form``: a
    replayed switch as an S switch that turns where its gate crosses 0.5 V (``"switch"``), or as a B source
    whose conductance goes geometrically from ``G_off`` to ``1/R_on`` across each edge, ``G_off (G_on /
    G_off)**v(gate)`` (``"conductance"``: no threshold for ngspice to locate; an S switch on a 1e-11 s edge
    ended a coupled run with "Timestep too small" at its crossing, the B form ran it in 40 % of the time. A
    linear ramp would not do: two complementary switches at half conductance short the supply through
    each other, while geometric ramps cross at ``sqrt(G_on G_off)``)."""
    if gate_form not in ("switch", "conductance"):
        raise SceneError("gate_form", gate_form, "'switch' or 'conductance'")
    f = format_value
    log = switch_log or {}
    out = [f"* {circuit.title} (dynsim circuit as an ngspice deck)"]
    if isinstance(actuator, SubcktActuator):
        nodes = {n.lower() for el in circuit.elements for n in (getattr(el, "a", None), getattr(el, "b", None)) if n}
        for pin in (actuator.lam_node, actuator.force_node):
            if pin.lower() in nodes:
                raise SceneError("circuit.netlist", pin, f"a circuit without a node named {pin!r} (the actuator's "
                                                         "subckt pin of that name is a node of the deck)")
        out.append(actuator.definition.rstrip("\n"))
    models: dict[str, str] = {}
    edges = {}
    for name, ev in log.items():
        times = [t for t, _ in ev]
        gaps = [b - a for a, b in zip(times, times[1:]) if b > a]
        edges[name] = min([gate_edge_s] + [0.25 * g for g in gaps])
    for el in circuit.elements:
        _names_for_letter(el)
        if isinstance(el, Inductor) and el.winding_resistance_ohm:
            w = f"{el.name.lower()}_w"
            out.append(f"{el.name} {el.a} {w} {f(el.inductance_H)}" + (f" IC={f(el.initial_A)}" if el.initial_A else ""))
            out.append(f"R{el.name}_W {w} {el.b} {f(el.winding_resistance_ohm)}")
        elif isinstance(el, Diode) and el.model.kind == "drop":
            m = el.model
            v = f"v({el.a},{el.b})" if el.b != GROUND else f"v({el.a})"
            u = f"(({v})-({f(m.forward_V)}))"
            if m.switched:  # the knee without its event: the same characteristic
                blend = f"max({u},0)"
            else:
                w = f(m.smoothing_V)
                blend = f"(({u}<-{w})?0:(({u}>{w})?{u}:({u}+{w})*({u}+{w})/(4*{w})))"
            out.append(f"B{el.name} {el.a} {el.b} I={f(m.off_conductance_S)}*({v})+{blend}/{f(m.on_resistance_ohm)}")
        elif isinstance(el, Switch) and not el.control:
            gate = f"g_{el.name.lower()}"
            m = el.model
            events = log.get(el.name, [(0.0, el.initial_on)])
            out.append(f"VG_{el.name} {gate} 0 {_gate_pwl(events, edges.get(el.name, gate_edge_s))}")
            if gate_form == "conductance":  # G_off (G_on/G_off)**v(gate): no threshold, no switch state
                v = f"v({el.a},{el.b})" if el.b != GROUND else f"v({el.a})"
                decades = math.log(1.0 / (m.on_resistance_ohm * m.off_conductance_S))
                out.append(f"B{el.name} {el.a} {el.b} I={v}*{f(m.off_conductance_S)}*exp({f(decades)}*v({gate}))")
                continue
            gname = f"{m.name}_GATE"
            out.append(f"{el.name} {el.a} {el.b} {gate} 0 {gname}")
            roff = _inverse(m.off_conductance_S, lambda r: 1.0 / r, 1.0 / m.off_conductance_S)
            models[gname] = f".model {gname} SW(RON={f(m.on_resistance_ohm)} ROFF={f(roff)} VT=0.5 VH=0)"
        elif isinstance(el, ActuatorPort) and isinstance(actuator, SubcktActuator):
            out.append(f"{el.name} {el.a} {el.b} {actuator.lam_node} {actuator.force_node} {actuator.subckt}")
            out.append(f"V{el.name}_FORCE {actuator.force_node} 0 DC 0")
        elif isinstance(el, ActuatorPort):
            if actuator is None:
                raise SceneError("actuator", None, "a FixedCapacitor or a SubcktActuator for the ngspice deck")
            c = f"{el.name.lower()}_c"
            ic = f" IC={f(actuator.initial_V)}" if actuator.initial_V else ""
            if actuator.feed_resistance_ohm > 0.0:
                out.append(f"R{el.name}_FEED {el.a} {c} {f(actuator.feed_resistance_ohm)}")
                out.append(f"C{el.name} {c} {el.b} {f(actuator.capacitance_F)}{ic}")
            else:
                out.append(f"C{el.name} {el.a} {el.b} {f(actuator.capacitance_F)}{ic}")
        else:
            out.append(element_line(el))
            m = getattr(el, "model", None)
            if m is not None:
                models[m.name] = _model_card(m)
    out += list(models.values())
    opts = {"method": "trap", **(options or {})}
    out.append(".options " + " ".join(f"{k}={v}" for k, v in opts.items()))
    if probes:
        out.append(".save " + " ".join(probes))
    out.append(f".tran {f(max_step_s)} {f(t_end_s)} 0 {f(max_step_s)} uic")
    out.append(".end")
    return "\n".join(out) + "\n"
