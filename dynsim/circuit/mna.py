"""Modified nodal analysis of an element list as ``M y' = f(t, y)`` with a diagonal ``M`` (docs/circuits.md).

A capacitor between two nodes makes the nodal capacitance matrix non-diagonal. Instead of handing IDA a
general ``F(t, y, y')``, every capacitor carries its voltage ``v_C`` as a differential state and its current
``i_C`` as an algebraic unknown, related by a branch row; every inductor its current; nodes carry only
Kirchhoff's current law. So the DAE keeps dynsim's form: residual ``M yp - f``, Newton matrix ``cj M - df/dy``.

Unknowns (the layout names each with its unit):

    e_n          node voltage [V]                        algebraic: row = KCL, sum of currents into n [A]
    i_V, i_C     voltage-source / capacitor current [A]  algebraic: row = branch law [V]
    i_X          actuator-port current [A]               algebraic: row = the port's terminal law [V]
    v_C          capacitor voltage [V]                   differential: C v_C' = i_C
    i_L          inductor current [A]                    differential: i_L' = sum_j Gamma_Lj (v_j - R_j i_j)
    v_X          fixed-capacitor stand-in of the actuator [V]   differential (circuit alone only)
    E_k          energy of element k [J]                 differential: delivered power (sources) or
                                                         dissipation (resistors, switches, diodes, windings)

``Gamma`` is the inverse of each coupled group's inductance matrix ``L_ij = k_ij sqrt(L_i L_j)``: coupled
inductors keep a diagonal ``M``. A loop of capacitors and voltage sources or a cutset of inductors and current
sources would make the DAE index 2; both are rejected with the elements named.

The actuator port stamps ``-i_X`` / ``+i_X`` into the KCL rows of its tab and return. With a
:class:`FixedCapacitor` (a circuit alone) its row is ``v_tab - v_ret - v_X - R_feed i_X = 0`` and
``C v_X' = i_X``; coupled to the actuator (``FixedCapacitor`` omitted) the port's rows belong to the actuator:
``i_X`` is the electrode line's feed current ``i0`` and its row ``v_tab - v_ret - v_1 - r_1 i_X = 0``.

The compiled kernel (:func:`rows`, :func:`jacobian`) stamps every element from integer and float arrays
(kind, unknown indices, parameters, coupled-group data): a new topology is new data, not new code. The
:class:`Assembly` methods ``reference_rows`` and ``reference_jacobian`` evaluate the same equations element by
element in plain Python from the dataclasses: the specification the kernel is tested against.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..blocks.drive import Waveform, merged_breakpoints
from ..errors import SceneError, SolverError
from .elements import (GROUND, ActuatorPort, Capacitor, Circuit, Coupling, CurrentSource, Diode, Inductor,
                       Resistor, Switch, VoltageSource)
from .controllers import parse_signal

# -- element kinds and the columns of the integer array E ---------------------------------------------------
K_R, K_C, K_L, K_V, K_I, K_DDROP, K_DEXP, K_SW, K_PORT, K_DSW = range(10)
KIND_NAMES = ("resistor", "capacitor", "inductor", "voltage source", "current source", "diode (drop)",
              "diode (exp)", "switch", "actuator port", "diode (switched)")
(C_KIND, C_A, C_B, C_D, C_BR, C_X, C_Q, C_JB, C_GPTR, C_GLEN, C_GROW) = range(11)
N_COLS = 11
N_PAR = 4
EXP_LIMIT = 40.0  # the junction exponential continues linearly beyond exp(40) (no overflow in Newton)


@dataclass(frozen=True)
class FixedCapacitor:
    """The actuator replaced by a fixed capacitor behind its feed resistance (a circuit simulated alone).

    Parameters
    ----------
    capacitance_F : float
        Capacitance [F].
    feed_resistance_ohm : float
        Resistance between the tab and the capacitor [ohm] (0: the tab is the capacitor).
    initial_V : float
        Capacitor voltage at t = 0 [V].
    """

    capacitance_F: float
    feed_resistance_ohm: float = 0.0
    initial_V: float = 0.0

    def __post_init__(self) -> None:
        if not (self.capacitance_F > 0.0 and math.isfinite(self.capacitance_F)):
            raise SceneError("actuator.capacitance_F", self.capacitance_F, "0 < value < inf [F]")
        if not (self.feed_resistance_ohm >= 0.0 and math.isfinite(self.feed_resistance_ohm)):
            raise SceneError("actuator.feed_resistance_ohm", self.feed_resistance_ohm, "0 <= value < inf [ohm]")


class Layout:
    """Names, units and differential flags of the unknowns (mirrors ``dynsim.system.StateLayout``)."""

    def __init__(self, offset: int = 0):
        self.offset = offset
        self.names: list[str] = []
        self.units: list[str] = []
        self.differential: list[bool] = []

    def add(self, name: str, unit: str, differential: bool) -> int:
        self.names.append(name)
        self.units.append(unit)
        self.differential.append(differential)
        return self.offset + len(self.names) - 1

    @property
    def size(self) -> int:
        return len(self.names)


# -- the compiled kernel -------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _val(y, i):
    return y[i] if i >= 0 else 0.0


@njit(cache=True, inline="always")
def _add(f, i, x):
    if i >= 0:
        f[i] += x


@njit(cache=True)
def diode_drop(v, Vf, Ron, Goff, w):
    """(i, di/dv) of the forward-drop diode: ``G_off v + s(v - V_f) / R_on`` with the C1 blend ``s(u) = 0``
    below ``-w``, ``(u + w)**2 / (4 w)`` within ``+-w`` and ``u`` above (exactly linear outside the band, so
    Newton iterations cross the knee in one or two steps)."""
    u = v - Vf
    if u <= -w:
        return Goff * v, Goff
    if u >= w:
        return Goff * v + u / Ron, Goff + 1.0 / Ron
    return Goff * v + (u + w) * (u + w) / (4.0 * w * Ron), Goff + (u + w) / (2.0 * w * Ron)


@njit(cache=True)
def diode_exp(v, Is, nVT, Gmin):
    """(i, di/dv) of the Shockley junction ``I_s (exp(v/(n V_T)) - 1) + G_min v`` (linear beyond EXP_LIMIT)."""
    x = v / nVT
    if x > EXP_LIMIT:
        e = math.exp(EXP_LIMIT)
        ex, dex = e * (1.0 + x - EXP_LIMIT), e
    else:
        ex = math.exp(x)
        dex = ex
    return Is * (ex - 1.0) + Gmin * v, Is * dex / nVT + Gmin


@njit(cache=True, inline="always")
def _conductance(k, p, s, v):
    """(i, di/dv) of the two-terminal conductances: resistor, switch, forward-drop diode (smooth or switched)."""
    if k == K_R:
        return p[0] * v, p[0]
    if k == K_SW:
        g = p[0] if s > 0.5 else p[1]
        return g * v, g
    if k == K_DSW:  # p = V_f, 1/R_on, G_off; on: the forward branch conducts
        if s > 0.5:
            return p[2] * v + p[1] * (v - p[0]), p[2] + p[1]
        return p[2] * v, p[2]
    return diode_drop(v, p[0], p[1], p[2], p[3])


@njit(cache=True)
def rows(y, src, sw, E, par, gmem, gamma, node_rows, f):
    """The circuit's rows of ``f(t, y)`` into ``f`` (KCL rows are zeroed here, the others written).

    ``src[e]`` is source ``e``'s value at t [V or A], ``sw[e]`` switch ``e``'s state (1 on, 0 off)."""
    for n in node_rows:
        f[n] = 0.0
    for e in range(E.shape[0]):
        k, a, b, q = E[e, C_KIND], E[e, C_A], E[e, C_B], E[e, C_Q]
        p = par[e]
        va, vb = _val(y, a), _val(y, b)
        if k == K_R or k == K_SW or k == K_DDROP or k == K_DSW:
            i, _ = _conductance(k, p, sw[e], va - vb)
            _add(f, a, -i)
            _add(f, b, i)
            if q >= 0:
                f[q] = i * (va - vb)
        elif k == K_DEXP:
            d = E[e, C_D]
            vd = _val(y, d)
            ij, _ = diode_exp(vd - vb, p[0], p[1], p[3])
            _add(f, d, -ij)
            _add(f, b, ij)
            loss = ij * (vd - vb)
            if p[2] > 0.0:  # series resistance between the anode and the junction
                ir = p[2] * (va - vd)
                _add(f, a, -ir)
                _add(f, d, ir)
                loss += ir * (va - vd)
            if q >= 0:
                f[q] = loss
        elif k == K_V:
            br = E[e, C_BR]
            i = y[br]
            _add(f, a, -i)
            _add(f, b, i)
            f[br] = src[e] - (va - vb)
            if q >= 0:
                f[q] = -src[e] * i
        elif k == K_I:
            i = src[e]
            _add(f, a, -i)
            _add(f, b, i)
            if q >= 0:
                f[q] = -(va - vb) * i
        elif k == K_C or k == K_PORT:
            br = E[e, C_BR]
            i = y[br]
            _add(f, a, -i)
            _add(f, b, i)
            if k == K_C or p[2] == 0.0:  # the port's rows only with a fixed capacitor model
                x = E[e, C_X]
                R = p[1] if k == K_PORT else 0.0
                f[br] = va - vb - y[x] - R * i
                f[x] = i * p[0]
                if q >= 0:
                    f[q] = R * i * i
        elif k == K_L:
            x = E[e, C_X]
            i = y[x]
            _add(f, a, -i)
            _add(f, b, i)
            acc = 0.0
            g0, gr = E[e, C_GPTR], E[e, C_GROW]
            for j in range(E[e, C_GLEN]):
                m = gmem[g0 + j]
                vm = _val(y, E[m, C_A]) - _val(y, E[m, C_B])
                acc += gamma[gr + j] * (vm - par[m, 0] * y[E[m, C_X]])
            f[x] = acc
            if q >= 0:
                f[q] = p[0] * i * i


@njit(cache=True)
def jacobian(y, src, sw, E, par, gmem, gamma, vals):
    """df/dy at the pattern entries (element by element, in the order of ``Assembly.pat_rows``/``pat_cols``)."""
    for e in range(E.shape[0]):
        k, a, b, jb = E[e, C_KIND], E[e, C_A], E[e, C_B], E[e, C_JB]
        p = par[e]
        va, vb = _val(y, a), _val(y, b)
        if k == K_R or k == K_SW or k == K_DDROP or k == K_DSW:
            _, g = _conductance(k, p, sw[e], va - vb)
            vals[jb], vals[jb + 1], vals[jb + 2], vals[jb + 3] = -g, g, g, -g
        elif k == K_DEXP:
            d = E[e, C_D]
            vd = _val(y, d)
            G = p[2]
            vals[jb], vals[jb + 1], vals[jb + 2], vals[jb + 3] = -G, G, G, -G
            _, g = diode_exp(vd - vb, p[0], p[1], p[3])
            vals[jb + 4], vals[jb + 5], vals[jb + 6], vals[jb + 7] = -g, g, g, -g
        elif k == K_V:
            vals[jb], vals[jb + 1], vals[jb + 2], vals[jb + 3] = -1.0, 1.0, -1.0, 1.0
        elif k == K_C or k == K_PORT:
            vals[jb], vals[jb + 1] = -1.0, 1.0
            vals[jb + 2], vals[jb + 3], vals[jb + 4], vals[jb + 5] = 1.0, -1.0, -1.0, p[0]
            if k == K_PORT:
                vals[jb + 6] = -p[1]
        elif k == K_L:
            vals[jb], vals[jb + 1] = -1.0, 1.0
            g0, gr = E[e, C_GPTR], E[e, C_GROW]
            for j in range(E[e, C_GLEN]):
                m = gmem[g0 + j]
                G = gamma[gr + j]
                vals[jb + 2 + 3 * j] = G
                vals[jb + 3 + 3 * j] = -G
                vals[jb + 4 + 3 * j] = -G * par[m, 0]


@njit(cache=True)
def newton_matrix(y, src, sw, E, par, gmem, gamma, prow, pcol, mass, cj, vals, JJ):
    """IDA's Newton matrix ``cj M - df/dy`` into the zeroed-here dense array ``JJ`` (duplicates add)."""
    JJ[:, :] = 0.0
    for i in range(JJ.shape[0]):
        JJ[i, i] = cj * mass[i]
    subtract_jacobian(y, src, sw, E, par, gmem, gamma, prow, pcol, vals, JJ)


@njit(cache=True)
def subtract_jacobian(y, src, sw, E, par, gmem, gamma, prow, pcol, vals, JJ):
    """``JJ -= df/dy`` of the circuit's rows at its pattern entries (ground entries skipped, duplicates add): the
    circuit's part of a Newton matrix that the actuator's kernel has started (coupled use)."""
    jacobian(y, src, sw, E, par, gmem, gamma, vals)
    for k in range(len(prow)):
        if prow[k] >= 0 and pcol[k] >= 0:
            JJ[prow[k], pcol[k]] -= vals[k]


@njit(cache=True)
def residual(y, yp, src, sw, E, par, gmem, gamma, node_rows, mass, res):
    """IDA's residual ``M yp - f`` into ``res``."""
    rows(y, src, sw, E, par, gmem, gamma, node_rows, res)
    for i in range(len(res)):
        res[i] = mass[i] * yp[i] - res[i]


def _q(f, q, value):
    if q is not None:
        f[q] = value


# -- the assembly --------------------------------------------------------------------------------------------
class Assembly:
    """The DAE of one circuit: layout, packed arrays, Jacobian pattern, stored energies, signals.

    Parameters
    ----------
    circuit : Circuit
    actuator : FixedCapacitor or None
        The actuator's stand-in for a circuit alone. None: the port's rows belong to the actuator (coupled
        use), or the circuit has no port.
    offset : int
        Index of the circuit's first unknown in the full state vector (coupled use); 0 alone.
    ledger : bool
        Add one energy quadrature per source and per dissipating element.
    """

    def __init__(self, circuit: Circuit, actuator: FixedCapacitor | None = None, offset: int = 0,
                 ledger: bool = True):
        self.circuit = circuit
        self.actuator = actuator
        self.offset = offset
        self.elements = [el for el in circuit.elements if not isinstance(el, Coupling)]
        self.couplings = [el for el in circuit.elements if isinstance(el, Coupling)]
        self.port = next((el for el in self.elements if isinstance(el, ActuatorPort)), None)
        self.external_port = self.port is not None and actuator is None
        self._check_topology()
        lay = self.layout = Layout(offset)
        # -- unknowns: nodes, branch currents, differential states, energies ------------------------------
        self.node_index: dict[str, int] = {}
        for n in circuit.nodes:
            self.node_index[n] = lay.add(f"v({n})", "V", False)
        self.internal_node: dict[str, int] = {}
        for el in self.elements:
            if isinstance(el, Diode) and el.model.kind == "exp" and el.model.series_resistance_ohm > 0.0:
                self.internal_node[el.name] = lay.add(f"v({el.name.lower()}#junction)", "V", False)
        self.branch_index: dict[str, int] = {}
        for el in self.elements:
            if isinstance(el, (VoltageSource, Capacitor, ActuatorPort)):
                self.branch_index[el.name] = lay.add(f"i({el.name})", "A", False)
        self.state_index: dict[str, int] = {}
        for el in self.elements:
            if isinstance(el, Capacitor):
                self.state_index[el.name] = lay.add(f"v_C({el.name})", "V", True)
            elif isinstance(el, Inductor):
                self.state_index[el.name] = lay.add(f"i({el.name})", "A", True)
            elif isinstance(el, ActuatorPort) and not self.external_port:
                self.state_index[el.name] = lay.add(f"v_C({el.name})", "V", True)
        self.energy_index: dict[str, int] = {}
        if ledger:
            for el in self.elements:
                if self._has_ledger(el):
                    unit_name = "E_delivered" if isinstance(el, (VoltageSource, CurrentSource)) else "E_dissipated"
                    self.energy_index[el.name] = lay.add(f"{unit_name}({el.name})", "J", True)
        self.n = lay.size
        self.mass = np.array(lay.differential, dtype=float)
        self.algebraic_idx = [offset + i for i, d in enumerate(lay.differential) if not d]
        # the elements whose state is an entry of the switch vector: switches and event-driven diodes
        self.switch_index = {el.name: k for k, el in enumerate(self.elements)
                             if isinstance(el, Switch) or (isinstance(el, Diode) and el.model.switched)}
        self.waveforms = {k: Waveform(el.drive) for k, el in enumerate(self.elements)
                          if isinstance(el, (VoltageSource, CurrentSource))}
        self._varying = [(k, w) for k, w in self.waveforms.items() if w.drive.waveform != "dc"]
        self._groups()
        self._pack()

    # -- checks -------------------------------------------------------------------------------------------------
    def _has_ledger(self, el) -> bool:
        if isinstance(el, Capacitor):
            return False
        if isinstance(el, ActuatorPort):
            return not self.external_port
        return True

    def _check_topology(self) -> None:
        """Every node reaches ground; no loop of capacitors and voltage sources; no cutset of inductors and
        current sources (either would make the DAE index 2)."""
        nodes = [GROUND] + self.circuit.nodes
        edges = [(el.name, el.a, el.b, el) for el in self.elements]

        def components(keep) -> dict[str, str]:
            parent = {n: n for n in nodes}

            def find(x):
                while parent[x] != x:
                    parent[x] = parent[parent[x]]
                    x = parent[x]
                return x

            for _, a, b, el in edges:
                if keep(el):
                    parent[find(a)] = find(b)
            return {n: find(n) for n in nodes}

        full = components(lambda el: True)
        floating = [n for n in nodes if full[n] != full[GROUND]]
        if floating:
            raise SceneError("circuit.nodes", floating, "nodes connected to ground through the circuit (these float)")
        stiff_port = self.external_port is False and self.actuator is not None and self.actuator.feed_resistance_ohm == 0.0
        parent = {n: n for n in nodes}

        def find(x):
            while parent[x] != x:
                x = parent[x]
            return x

        loop: list[str] = []
        for name, a, b, el in edges:
            if isinstance(el, (Capacitor, VoltageSource)) or (isinstance(el, ActuatorPort) and stiff_port):
                loop.append(name)
                ra, rb = find(a), find(b)
                if ra == rb:
                    raise SceneError(f"circuit.{name}", loop, "no loop of capacitors and voltage sources alone "
                                     "(index 2): put a resistance in the loop")
                parent[ra] = rb
        rest = components(lambda el: not isinstance(el, (Inductor, CurrentSource)))
        cut = [n for n in nodes if rest[n] != rest[GROUND]]
        if cut:
            names = [el.name for el in self.elements if isinstance(el, (Inductor, CurrentSource))
                     and (el.a in cut) != (el.b in cut)]
            raise SceneError("circuit.nodes", cut, "nodes reached through more than inductors and current sources: "
                             f"{names} form a cutset (index 2); add a resistance or capacitance to those nodes")

    def _groups(self) -> None:
        """Coupled inductor groups and the inverse of each group's inductance matrix (``Gamma``)."""
        inductors = [el.name for el in self.elements if isinstance(el, Inductor)]
        parent = {n: n for n in inductors}

        def find(x):
            while parent[x] != x:
                x = parent[x]
            return x

        pairs: dict[frozenset, float] = {}
        for k in self.couplings:
            pair = frozenset((k.first, k.second))
            if pair in pairs:
                raise SceneError(f"circuit.{k.name}", k.name, "one coupling per pair of inductors")
            pairs[pair] = k.coupling
            parent[find(k.first)] = find(k.second)
        groups: dict[str, list[str]] = {}
        for n in inductors:
            groups.setdefault(find(n), []).append(n)
        self.inductor_groups = list(groups.values())
        self.inductance = {}
        self.gamma = {}
        by_name = {el.name: el for el in self.elements}
        for members in self.inductor_groups:
            m = len(members)
            L = np.zeros((m, m))
            for i, a in enumerate(members):
                for j, b in enumerate(members):
                    La, Lb = by_name[a].inductance_H, by_name[b].inductance_H
                    L[i, j] = La if i == j else pairs.get(frozenset((a, b)), 0.0) * math.sqrt(La * Lb)
            try:
                np.linalg.cholesky(L)
            except np.linalg.LinAlgError:
                raise SceneError("circuit.couplings", members, "coupling factors with a positive definite "
                                 "inductance matrix (these imply a negative magnetic energy)") from None
            self.inductance[tuple(members)] = L
            G = np.linalg.inv(L)
            for i, a in enumerate(members):
                self.gamma[a] = (members, G[i])

    # -- packing -------------------------------------------------------------------------------------------------
    def node(self, name: str) -> int:
        return -1 if name == GROUND else self.node_index[name]

    def _pack(self) -> None:
        n_el = len(self.elements)
        E = np.full((n_el, N_COLS), -1, dtype=np.int64)
        par = np.zeros((n_el, N_PAR))
        gmem: list[int] = []
        gamma: list[float] = []
        index = {el.name: k for k, el in enumerate(self.elements)}
        prow: list[int] = []
        pcol: list[int] = []
        for e, el in enumerate(self.elements):
            a, b = self.node(el.a), self.node(el.b)
            E[e, C_A], E[e, C_B] = a, b
            E[e, C_Q] = self.energy_index.get(el.name, -1)
            E[e, C_BR] = self.branch_index.get(el.name, -1)
            E[e, C_X] = self.state_index.get(el.name, -1)
            E[e, C_JB] = len(prow)
            br, x = E[e, C_BR], E[e, C_X]
            if isinstance(el, (Resistor, Switch)) or (isinstance(el, Diode) and el.model.kind == "drop"):
                if isinstance(el, Resistor):
                    E[e, C_KIND], par[e, 0] = K_R, 1.0 / el.resistance_ohm
                elif isinstance(el, Switch):
                    E[e, C_KIND] = K_SW
                    par[e, 0], par[e, 1] = 1.0 / el.model.on_resistance_ohm, el.model.off_conductance_S
                elif el.model.switched:
                    m = el.model
                    E[e, C_KIND] = K_DSW
                    par[e, :3] = m.forward_V, 1.0 / m.on_resistance_ohm, m.off_conductance_S
                else:
                    m = el.model
                    E[e, C_KIND] = K_DDROP
                    par[e, :4] = m.forward_V, m.on_resistance_ohm, m.off_conductance_S, m.smoothing_V
                prow += [a, a, b, b]
                pcol += [a, b, a, b]
            elif isinstance(el, Diode):
                m = el.model
                d = self.internal_node.get(el.name, a)
                E[e, C_KIND], E[e, C_D] = K_DEXP, d
                Gs = 1.0 / m.series_resistance_ohm if m.series_resistance_ohm > 0.0 else 0.0
                par[e, :4] = m.saturation_current_A, m.thermal_V, Gs, m.min_conductance_S
                ra = -1 if Gs == 0.0 else 1  # no series part: its entries are absent
                prow += [a if ra > 0 else -1, a if ra > 0 else -1, d if ra > 0 else -1, d if ra > 0 else -1, d, d, b, b]
                pcol += [a, d, a, d, d, b, d, b]
            elif isinstance(el, VoltageSource):
                E[e, C_KIND] = K_V
                prow += [a, b, br, br]
                pcol += [br, br, a, b]
            elif isinstance(el, CurrentSource):
                E[e, C_KIND] = K_I
            elif isinstance(el, (Capacitor, ActuatorPort)):
                own = not (isinstance(el, ActuatorPort) and self.external_port)
                if isinstance(el, Capacitor):
                    E[e, C_KIND], par[e, 0] = K_C, 1.0 / el.capacitance_F
                else:
                    E[e, C_KIND] = K_PORT
                    if own:
                        par[e, 0], par[e, 1] = 1.0 / self.actuator.capacitance_F, self.actuator.feed_resistance_ohm
                    else:
                        par[e, 2] = 1.0  # external: the actuator writes the port's row
                r = br if own else -1
                prow += [a, b, r, r, r, x if own else -1]
                pcol += [br, br, a, b, x, br]
                if isinstance(el, ActuatorPort):
                    prow.append(r)
                    pcol.append(br)
            elif isinstance(el, Inductor):
                E[e, C_KIND], par[e, 0] = K_L, el.winding_resistance_ohm
                members, G = self.gamma[el.name]
                E[e, C_GPTR], E[e, C_GLEN], E[e, C_GROW] = len(gmem), len(members), len(gamma)
                gmem += [index[mname] for mname in members]
                gamma += list(G)
                prow += [a, b]
                pcol += [x, x]
                for mname in members:
                    mel = self.elements[index[mname]]
                    prow += [x, x, x]
                    pcol += [self.node(mel.a), self.node(mel.b), self.state_index[mname]]
            else:  # pragma: no cover - ELEMENT_TYPES is closed
                raise SceneError(f"circuit.{el.name}", type(el).__name__, "a supported element")
        self.E, self.par = E, par
        self.gmem = np.array(gmem, dtype=np.int64)
        self.gamma_flat = np.array(gamma, dtype=float)
        self.pat_rows = np.array(prow, dtype=np.int64)
        self.pat_cols = np.array(pcol, dtype=np.int64)
        self.node_rows = np.array(sorted(list(self.node_index.values()) + list(self.internal_node.values())),
                                  dtype=np.int64)
        self.src = np.zeros(n_el)
        for k, w in self.waveforms.items():
            self.src[k] = w(0.0)

    # -- per-call inputs -------------------------------------------------------------------------------------
    def source_values(self, t: float) -> np.ndarray:
        """Sources' values at ``t`` into (and returning) the shared ``src`` array [V or A]."""
        for k, w in self._varying:
            self.src[k] = w(t)
        return self.src

    def initial_switches(self) -> np.ndarray:
        sw = np.zeros(len(self.elements))
        for name, k in self.switch_index.items():
            sw[k] = 1.0 if getattr(self.elements[k], "initial_on", False) else 0.0
        return sw

    def iter_breakpoints(self, t_end: float) -> Iterator[float]:
        """Every source's corners in (0, t_end), increasing, each once, generated lazily."""
        return merged_breakpoints([w.iter_breakpoints(t_end) for w in self.waveforms.values()], t_end)

    # -- compiled evaluation ---------------------------------------------------------------------------------
    def rhs(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        f = np.zeros(len(y))
        rows(y, self.source_values(t), sw, self.E, self.par, self.gmem, self.gamma_flat, self.node_rows, f)
        return f

    def jac_values(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        vals = np.zeros(len(self.pat_rows))
        jacobian(y, self.source_values(t), sw, self.E, self.par, self.gmem, self.gamma_flat, vals)
        return vals

    def jacobian_dense(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        """df/dy (n x n, the circuit alone) from the compiled pattern values."""
        J = np.zeros((len(y), len(y)))
        ok = (self.pat_rows >= 0) & (self.pat_cols >= 0)
        np.add.at(J, (self.pat_rows[ok], self.pat_cols[ok]), self.jac_values(t, y, sw)[ok])
        return J

    # -- the Python reference ----------------------------------------------------------------------------------
    def reference_rows(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        """f(t, y) element by element from the dataclasses (the specification of :func:`rows`)."""
        f = np.zeros(len(y))
        V = self._voltage(y)

        def kcl(el, node, current_into):
            if node != GROUND:
                f[self.node_index[node]] += current_into

        for k, el in enumerate(self.elements):
            q = self.energy_index.get(el.name)
            v = V(el.a) - V(el.b)
            if isinstance(el, Resistor):
                i = v / el.resistance_ohm
                kcl(el, el.a, -i), kcl(el, el.b, i)
                _q(f, q, v * v / el.resistance_ohm)
            elif isinstance(el, Switch):
                g = 1.0 / el.model.on_resistance_ohm if sw[k] > 0.5 else el.model.off_conductance_S
                kcl(el, el.a, -g * v), kcl(el, el.b, g * v)
                _q(f, q, g * v * v)
            elif isinstance(el, Diode):
                i, loss, vj, jn = self._diode_reference(el, y, V, sw[k])
                if jn is None:
                    kcl(el, el.a, -i), kcl(el, el.b, i)
                else:  # through the internal junction node
                    ir = (V(el.a) - y[jn]) / el.model.series_resistance_ohm
                    kcl(el, el.a, -ir)
                    f[jn] += ir - i
                    kcl(el, el.b, i)
                _q(f, q, loss)
            elif isinstance(el, VoltageSource):
                br = self.branch_index[el.name]
                vs = self.waveforms[k](t)
                kcl(el, el.a, -y[br]), kcl(el, el.b, y[br])
                f[br] = vs - v
                _q(f, q, -vs * y[br])
            elif isinstance(el, CurrentSource):
                i = self.waveforms[k](t)
                kcl(el, el.a, -i), kcl(el, el.b, i)
                _q(f, q, -v * i)
            elif isinstance(el, (Capacitor, ActuatorPort)):
                br = self.branch_index[el.name]
                kcl(el, el.a, -y[br]), kcl(el, el.b, y[br])
                if isinstance(el, Capacitor):
                    x = self.state_index[el.name]
                    f[br] = v - y[x]
                    f[x] = y[br] / el.capacitance_F
                elif not self.external_port:
                    x, R = self.state_index[el.name], self.actuator.feed_resistance_ohm
                    f[br] = v - y[x] - R * y[br]
                    f[x] = y[br] / self.actuator.capacitance_F
                    _q(f, q, R * y[br] ** 2)
            elif isinstance(el, Inductor):
                x = self.state_index[el.name]
                kcl(el, el.a, -y[x]), kcl(el, el.b, y[x])
                members, _ = self.gamma[el.name]
                L = self.inductance[tuple(members)]
                volts = np.array([V(self.circuit.element(m).a) - V(self.circuit.element(m).b)
                                  - self.circuit.element(m).winding_resistance_ohm * y[self.state_index[m]]
                                  for m in members])
                f[x] = np.linalg.solve(L, volts)[members.index(el.name)]
                _q(f, q, el.winding_resistance_ohm * y[x] ** 2)
        return f

    def _voltage(self, y):
        return lambda node: 0.0 if node == GROUND else y[self.node_index[node]]

    def _diode_reference(self, el: Diode, y, V, on: float = 0.0):
        """(junction current, dissipation, junction voltage, internal node index or None); ``on`` is the state
        of a switched diode."""
        m = el.model
        if m.switched:
            v = V(el.a) - V(el.b)
            i = m.off_conductance_S * v + ((v - m.forward_V) / m.on_resistance_ohm if on > 0.5 else 0.0)
            return i, i * v, v, None
        if m.kind == "drop":
            v = V(el.a) - V(el.b)
            u, w = v - m.forward_V, m.smoothing_V
            blend = 0.0 if u <= -w else u if u >= w else (u + w) ** 2 / (4.0 * w)
            i = m.off_conductance_S * v + blend / m.on_resistance_ohm
            return i, i * v, v, None
        jn = self.internal_node.get(el.name)
        vd = y[jn] if jn is not None else V(el.a)
        vj = vd - V(el.b)
        x = vj / m.thermal_V
        ex = math.exp(x) if x <= EXP_LIMIT else math.exp(EXP_LIMIT) * (1.0 + x - EXP_LIMIT)
        i = m.saturation_current_A * (ex - 1.0) + m.min_conductance_S * vj
        loss = i * vj
        if jn is not None:
            loss += (V(el.a) - vd) ** 2 / m.series_resistance_ohm
        return i, loss, vj, jn

    def reference_jacobian(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        """df/dy (dense) derived element by element (energy rows omitted, as in the kernel)."""
        J = np.zeros((len(y), len(y)))
        idx = lambda node: None if node == GROUND else self.node_index[node]  # noqa: E731
        V = self._voltage(y)

        def conductance(ia, ib, g):
            for r, sr in ((ia, -1.0), (ib, 1.0)):
                for c, sc in ((ia, 1.0), (ib, -1.0)):
                    if r is not None and c is not None:
                        J[r, c] += sr * sc * g

        for k, el in enumerate(self.elements):
            ia, ib = idx(el.a), idx(el.b)
            if isinstance(el, Resistor):
                conductance(ia, ib, 1.0 / el.resistance_ohm)
            elif isinstance(el, Switch):
                conductance(ia, ib, 1.0 / el.model.on_resistance_ohm if sw[k] > 0.5 else el.model.off_conductance_S)
            elif isinstance(el, Diode):
                m = el.model
                _, _, vj, jn = self._diode_reference(el, y, V, sw[k])
                if m.switched:
                    g = m.off_conductance_S + (1.0 / m.on_resistance_ohm if sw[k] > 0.5 else 0.0)
                elif m.kind == "drop":
                    u, w = vj - m.forward_V, m.smoothing_V
                    slope = 0.0 if u <= -w else 1.0 if u >= w else (u + w) / (2.0 * w)
                    g = m.off_conductance_S + slope / m.on_resistance_ohm
                else:
                    x = vj / m.thermal_V
                    dex = math.exp(min(x, EXP_LIMIT))
                    g = m.saturation_current_A * dex / m.thermal_V + m.min_conductance_S
                if jn is None:
                    conductance(ia, ib, g)
                else:
                    conductance(ia, jn, 1.0 / m.series_resistance_ohm)
                    conductance(jn, ib, g)
            elif isinstance(el, VoltageSource):
                br = self.branch_index[el.name]
                for node, s in ((ia, 1.0), (ib, -1.0)):
                    if node is not None:
                        J[node, br] -= s
                        J[br, node] -= s
            elif isinstance(el, (Capacitor, ActuatorPort)):
                br = self.branch_index[el.name]
                for node, s in ((ia, 1.0), (ib, -1.0)):
                    if node is not None:
                        J[node, br] -= s
                if isinstance(el, ActuatorPort) and self.external_port:
                    continue
                x = self.state_index[el.name]
                C = el.capacitance_F if isinstance(el, Capacitor) else self.actuator.capacitance_F
                for node, s in ((ia, 1.0), (ib, -1.0)):
                    if node is not None:
                        J[br, node] += s
                J[br, x] -= 1.0
                J[x, br] += 1.0 / C
                if isinstance(el, ActuatorPort):
                    J[br, br] -= self.actuator.feed_resistance_ohm
            elif isinstance(el, Inductor):
                x = self.state_index[el.name]
                for node, s in ((ia, 1.0), (ib, -1.0)):
                    if node is not None:
                        J[node, x] -= s
                members, _ = self.gamma[el.name]
                Linv = np.linalg.inv(self.inductance[tuple(members)])[members.index(el.name)]
                for g, mname in zip(Linv, members):
                    mel = self.circuit.element(mname)
                    for node, s in ((idx(mel.a), 1.0), (idx(mel.b), -1.0)):
                        if node is not None:
                            J[x, node] += s * g
                    J[x, self.state_index[mname]] -= g * mel.winding_resistance_ohm
        return J

    # -- quantities of a state ----------------------------------------------------------------------------------
    def stored_energy(self, y: np.ndarray) -> dict[str, float]:
        """Energy stored [J] in each capacitor, the actuator stand-in and each coupled inductor group (named by
        its members joined with '+')."""
        out: dict[str, float] = {}
        for el in self.elements:
            if isinstance(el, Capacitor):
                out[el.name] = 0.5 * el.capacitance_F * y[self.state_index[el.name]] ** 2
            elif isinstance(el, ActuatorPort) and not self.external_port:
                out[el.name] = 0.5 * self.actuator.capacitance_F * y[self.state_index[el.name]] ** 2
        for members in self.inductor_groups:
            i = np.array([y[self.state_index[m]] for m in members])
            out["+".join(members)] = 0.5 * float(i @ self.inductance[tuple(members)] @ i)
        return out

    def signal_function(self, spec: str):
        """``s(t, y, sw)`` of a signal ``"v(a)"``, ``"v(a,b)"`` or ``"i(NAME)"`` (the element's current from its
        first node to its second) [V or A]."""
        sig = parse_signal(spec)
        if sig[0] == "v":
            for n in sig[1:]:
                if n != GROUND and n not in self.node_index:
                    raise SceneError("circuit.controller.signal", spec, "a node of the circuit: " + ", ".join(self.node_index))
            ia, ib = self.node(sig[1]), self.node(sig[2])
            if ib < 0:
                return lambda t, y, sw: y[ia] if ia >= 0 else 0.0
            return lambda t, y, sw: (y[ia] if ia >= 0 else 0.0) - y[ib]
        name = sig[1]
        k = next((k for k, el in enumerate(self.elements) if el.name == name), None)
        if k is None:
            raise SceneError("circuit.controller.signal", spec, "the current of an element of the circuit: "
                             + ", ".join(el.name for el in self.elements))
        el = self.elements[k]
        if name in self.branch_index:
            j = self.branch_index[name]
            return lambda t, y, sw: y[j]
        if isinstance(el, Inductor):
            j = self.state_index[name]
            return lambda t, y, sw: y[j]
        if isinstance(el, CurrentSource):
            w = self.waveforms[k]
            return lambda t, y, sw: w(t)
        V = self._voltage
        if isinstance(el, Diode) and not el.model.switched:
            return lambda t, y, sw: self._diode_reference(el, y, V(y))[0]
        p = self.par[k]
        kind = int(self.E[k, C_KIND])
        ia, ib = self.node(el.a), self.node(el.b)
        return lambda t, y, sw: _conductance(kind, p, sw[k], (y[ia] if ia >= 0 else 0.0) - (y[ib] if ib >= 0 else 0.0))[0]

    # -- consistent initial values -------------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        """Capacitor voltages and inductor currents from their initial values, the rest zero (algebraic unknowns
        are then made consistent by :meth:`consistent`)."""
        y = np.zeros(self.n + self.offset)
        for el in self.elements:
            if isinstance(el, Capacitor):
                y[self.state_index[el.name]] = el.initial_V
            elif isinstance(el, Inductor):
                y[self.state_index[el.name]] = el.initial_A
            elif isinstance(el, ActuatorPort) and not self.external_port:
                y[self.state_index[el.name]] = self.actuator.initial_V
        return y

    def derivative(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        """A consistent ``yp``: ``f`` on the differential rows, and on the algebraic unknowns the rates that keep
        the algebraic rows satisfied, ``yp_a = -J_aa^-1 (J_ad yp_d + df_a/dt)`` (sources' one-sided rates after
        ``t``). IDA's first step after a restart then predicts the algebraic unknowns too."""
        yp = self.rhs(t, y, sw) * self.mass
        alg = np.array(self.algebraic_idx, dtype=np.int64)
        if len(alg) == 0:
            return yp
        dif = np.array([self.offset + i for i, d in enumerate(self.layout.differential) if d], dtype=np.int64)
        J = self.jacobian_dense(t, y, sw)
        h = 1e-9 * max(abs(t), 1e-6)
        dfdt = (self.rhs(t + h, y, sw)[alg] - self.rhs(t, y, sw)[alg]) / h if self._varying else 0.0
        rhs = -(J[np.ix_(alg, dif)] @ yp[dif] + dfdt)
        try:
            yp[alg] = np.linalg.solve(J[np.ix_(alg, alg)], rhs)
        except np.linalg.LinAlgError:
            pass  # consistent() has already reported a singular algebraic system
        return yp

    def consistent(self, t: float, y: np.ndarray, sw: np.ndarray, xtol_V: float = 1e-12,
                   max_iter: int = 100) -> np.ndarray:
        """Solve the algebraic rows for the algebraic unknowns at fixed differential states (damped Newton);
        returns the new state. Raises SolverError if it does not converge."""
        y = np.array(y, dtype=float)
        alg = np.array(self.algebraic_idx, dtype=np.int64)
        if len(alg) == 0:
            return y
        scale = np.maximum(np.abs(y[alg]), 1.0)

        def resid(z):
            return self.rhs(t, z, sw)[alg]

        r = resid(y)
        norm = np.linalg.norm(r)
        for it in range(max_iter):
            J = self.jacobian_dense(t, y, sw)[np.ix_(alg, alg)]
            try:
                dy = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                raise SolverError("the circuit's algebraic equations are singular (a node without a defined "
                                  "voltage or a branch without a defined current)", t, {}, "check the netlist") from None
            lam = 1.0
            while True:
                z = y.copy()
                z[alg] += lam * dy
                rz = resid(z)
                nz = np.linalg.norm(rz)
                if nz <= norm or lam < 1e-6 or not np.isfinite(norm):
                    break
                lam *= 0.5
            y, r, norm = z, rz, nz
            if np.all(np.abs(lam * dy) <= xtol_V * scale + 1e-15) or norm == 0.0:
                return y
        if np.all(np.abs(dy) <= 1e-8 * scale):
            return y
        raise SolverError("consistent initial values: Newton did not converge on the circuit's algebraic rows",
                          t, {"residual_norm": float(norm)}, "a diode or switch model too sharp for its circuit")
