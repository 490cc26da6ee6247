"""The compliant electrodes: sheet-resistance law (MODEL.md section 5) and the RC line (section 6).

Sheet resistance. A percolating mat of areal density ``rho`` conducts as ``sigma0 (rho - rho_c)**t``.
Stretching dilutes it affinely, ``rho = rho0 / (lambda1 lambda2)``; after a maximum stretch ``lam_max`` the
buckled tubes raise the threshold to ``rho_c lam_max / lam`` (seed; used for both modes here). With
``D = rho0 / rho_c`` and stretches relative to the state at which the electrode was deposited (the scene's
zero-voltage rest state, where the sheet resistance is ``R_sq0``):

    R_sq(lam) = R_sq0 * ((D - 1) / X)**t,    X = D / A_rel(lam) - M / lam_rel,    M = max(lam_rel, lam_max_rel)

``X -> 0`` is the loss of percolation: an event, never a NaN. The ``constant`` law is ``R_sq = R_sq0``.

RC line. The film's electrodes form a uniform RC line from the contact tab: top and bottom electrodes in
series (resistance ``2 R_sq L0 lambda1 / (W0 lambda2)`` per layer), the ``n`` layers in parallel. It is cut
into ``N`` equal segments whose centres sit at ``(j - 1/2) L / N``, so the first link, from the tab to the
first centre, is half a segment (``R / 2N``) and the others are ``R / N``. This midpoint ladder has the
low-frequency series resistance ``R (1/3 + 1/(6 N**2))``: second order in ``1/N`` towards the line's
``R/3`` (MODEL.md section 6). The ``lumped`` model is one segment with link ``R/3``, exact at low frequency.

Ideal source on ideal electrodes (``R_s = 0``, ``R_sq = 0``; one segment): the charge balance has no
current to integrate. The row becomes the port's algebraic constraint ``0 = v_s(t) - u a(lam)`` [V]
(``a = c(lam0)/c(lam)``, mass 0): the charge follows ``C(lam) v_s(t)``, and the current into the film is
its rate (:meth:`ElectrodeLineBlock.charging_current`), which the ledger's source power uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import Mode
from ..spice.expr import maximum, where
from ..scene import Electrodes


_X_FLOOR = 1e-12


@dataclass
class SheetResistance:
    """R_sq(lam, lam_max) of one electrode [ohm/sq] with its stretch derivative."""

    law: str
    R_sq0: float
    D: float  # rho0 / rho_c
    t: float
    memory: bool
    mode: Mode
    lam_dep: float  # stretch at which the electrode was deposited (R_sq = R_sq0 there)

    @classmethod
    def from_scene(cls, e: Electrodes, mode: Mode, lam_dep: float) -> "SheetResistance":
        return cls(e.law, e.sheet_resistance_ohm_per_sq, e.density_ratio, e.exponent, e.memory, mode, lam_dep)

    def percolation_margin(self, lam, lam_max):
        """X / (D - 1): 1 at deposition, 0 at the loss of percolation (constant law: always 1)."""
        if self.law == "constant":
            return 1.0
        return self._X(lam, lam_max)[0] / (self.D - 1.0)

    def _X(self, lam, lam_max):
        mode = self.mode
        A0 = mode.area_stretch(self.lam_dep)
        A_rel = mode.area_stretch(lam) / A0
        dA_rel = (2.0 * lam if mode.multiplicity == 2 else 1.0) / A0
        X = self.D / A_rel
        dX = -self.D * dA_rel / (A_rel * A_rel)
        if self.memory:
            # unloading below the remembered maximum raises the threshold to rho_c lam_max / lam
            below = lam < lam_max
            X = X - where(below, lam_max / lam, 1.0)
            dX = dX + where(below, lam_max / (lam * lam), 0.0)
        else:
            X = X - 1.0
        return X, dX

    def __call__(self, lam, lam_max):
        """Return ``(R_sq, dR_sq/dlam)`` at stretch ``lam`` with remembered maximum ``lam_max``. Floats give
        floats; :class:`~dynsim.spice.expr.Sym` arguments give the ngspice expressions of the same law."""
        if self.law == "constant" or (isinstance(self.R_sq0, float) and self.R_sq0 == 0.0):
            return self.R_sq0, 0.0
        X, dX = self._X(lam, lam_max)
        # a Newton iterate may step past the threshold before the event stops the run: keep R finite
        X = maximum(X, _X_FLOOR * (self.D - 1.0))
        R = self.R_sq0 * ((self.D - 1.0) / X) ** self.t
        return R, -self.t * R * dX / X


@dataclass
class LineGeometry:
    """How the line's total resistance R(lam) is split into link resistances."""

    N: int
    lumped: bool
    L0: float
    W0: float
    n: int
    mode: Mode

    def __post_init__(self) -> None:
        share = np.full(self.N, 1.0 / self.N)
        share[0] = 1.0 / 3.0 if self.lumped else 0.5 / self.N
        self.share = share  # r_k = share_k * R_line

    def line_resistance(self, R_sq, dR_sq, lam):
        """(R_line, dR_line/dlam) [ohm]: ``2 R_sq L0 lambda1 / (W0 lambda2 n)``."""
        k = 2.0 * self.L0 / (self.W0 * self.n)
        shape = self.mode.resistance_shape(lam)
        dshape = 0.0 if self.mode.multiplicity == 2 else 1.0
        return k * R_sq * shape, k * (dR_sq * shape + R_sq * dshape)


class ElectrodeLineBlock:
    """Owns the segment charges ``u_j = q_j / C0`` [V], their charge balances, their Jacobian entries, the
    loss-of-percolation event, the electrostatic energy and the electrode dissipation (sections 5, 6, 9).

    Shared quantities it offers (``electrical``): segment voltages ``v_j = u_j c(lam0)/c(lam)``, the link
    resistances and currents; it takes the current into the first segment from the drive port."""

    name = "electrode line"

    def __init__(self, sheet: SheetResistance, line: LineGeometry, mode: Mode, c0: float, C0: float, port):
        self.sheet, self.line, self.mode = sheet, line, mode
        self.N = line.N
        self.c0, self.C0 = c0, C0  # rest capacitance factor and segment capacitance [F]
        self.port = port
        self.lam_max = sheet.lam_dep  # remembered maximum stretch, updated after each accepted step
        # the remembered maximum is the one state updated between steps: only then must the solver step in Python
        self.needs_step_hook = sheet.law == "percolation" and sheet.memory and sheet.R_sq0 > 0
        self.ideal = port.ideal  # the charge is algebraic: it follows C(lam) v_s(t) (module docstring)

    def declare(self, lay) -> None:
        self.sU = lay.add("segment_charge_over_C0", "V", not self.ideal, self.N)

    # -- shared quantities ----------------------------------------------------------------------------
    def electrical(self, t: float, lam: float, u: np.ndarray) -> dict:
        """Segment voltages, link resistances and currents at one state (lam a float, u a 1-D array).

        An ideal port's current is not a function of the state: ``I[0]`` is left 0 here and the system
        sets it to :meth:`charging_current` once the stretch rate is known; ``di0_dv1`` and ``di0_dr1``
        (the port's current law) do not exist for it."""
        mode, line, N = self.mode, self.line, self.N
        c, dc = mode.cap(lam), mode.dcap(lam)
        a = self.c0 / c  # dv/du
        v = u * a
        R_sq, dR_sq = self.sheet(lam, max(self.lam_max, lam))
        R_line, dR_line = line.line_resistance(R_sq, dR_sq, lam)
        r1 = line.share[0] * R_line  # the other links are R_line / N each (link_resistances)
        I = np.zeros(N + 1)
        el = dict(c=c, dc=dc, a=a, v=v, R_line=R_line, dR_line=dR_line, r1=r1, I=I)
        if self.ideal:
            return el
        I[0], el["di0_dv1"], el["di0_dr1"] = self.port.current(t, v[0], r1)
        if N > 1:
            I[1:N] = (v[:-1] - v[1:]) * (N / R_line)  # links 2..N are R / N each
        return el

    def charging_current(self, t: float, lam, lam_rate) -> float:
        """An ideal port's current ``d(C(lam) v_s)/dt = N C0 (c'(lam) dlam/dt v_s + c(lam) dv_s/dt) / c(lam0)``
        [A] (module docstring of :mod:`dynsim.blocks.drive`)."""
        w = self.port.waveform
        return self.N * self.C0 * (self.mode.dcap(lam) * lam_rate * w(t) + self.mode.cap(lam) * w.rate(t)) / self.c0

    def link_resistances(self, el: dict) -> np.ndarray:
        """r_k of every link [ohm], from the tab (link 1) to the last segment."""
        return self.line.share * el["R_line"]

    # -- rows -----------------------------------------------------------------------------------------
    def rhs(self, ctx, f: np.ndarray) -> None:
        if self.ideal:
            f[self.sU.start] = self.port.constraint(ctx.t, ctx.el["v"][0])  # algebraic: v1 = v_s(t) [V]
            return
        I = ctx.el["I"]
        f[self.sU] = (I[:-1] - I[1:]) / self.C0  # in through link j, out through link j + 1

    # -- Jacobian -------------------------------------------------------------------------------------
    def pattern(self, L: int) -> list[tuple[int, int]]:
        U, N = list(range(self.sU.start, self.sU.stop)), self.N
        out = []
        for j, uj in enumerate(U):
            out.append((uj, L))
            out += [(uj, U[j + dj]) for dj in (-1, 0, 1) if 0 <= j + dj < N]
        return out

    def bind(self, slot: dict, L: int) -> None:
        U, N = list(range(self.sU.start, self.sU.stop)), self.N
        self._ix_U_L = np.array([slot[(u, L)] for u in U], dtype=np.intp)
        self._ix_U_U = np.array([slot[(u, u)] for u in U], dtype=np.intp)
        self._ix_U_lo = np.array([slot[(U[j], U[j - 1])] for j in range(1, N)], dtype=np.intp)
        self._ix_U_up = np.array([slot[(U[j], U[j + 1])] for j in range(N - 1)], dtype=np.intp)

    def jac(self, ctx, vals: np.ndarray) -> None:
        el, N = ctx.el, self.N
        v, a, I = el["v"], el["a"], el["I"]
        if self.ideal:  # d/dlam and d/du of v_s - u a(lam), one segment
            vals[self._ix_U_L[0]] = v[0] * el["dc"] / el["c"]
            vals[self._ix_U_U[0]] = -a
            return
        r = self.link_resistances(el)
        dv_dlam = -v * el["dc"] / el["c"]
        dRl = el["dR_line"]
        dI_dlam = np.zeros(N + 1)
        # I_0 = i0 from the port (module docstring of blocks.drive)
        dI_dlam[0] = el["di0_dv1"] * dv_dlam[0] + el["di0_dr1"] * self.line.share[0] * dRl
        if N > 1:
            dI_dlam[1:N] = (dv_dlam[:-1] - dv_dlam[1:]) / r[1:] - I[1:N] * dRl / el["R_line"]
        inv_C0 = 1.0 / self.C0
        g = a / r[1:]  # conductance of links 2..N times dv/du (link 1 is the port's)
        vals[self._ix_U_L] = (dI_dlam[:-1] - dI_dlam[1:]) * inv_C0
        d_in = np.empty(N)
        d_in[0] = el["di0_dv1"] * a
        d_in[1:] = -g
        d_out = np.zeros(N)
        d_out[:-1] = g
        vals[self._ix_U_U] = (d_in - d_out) * inv_C0
        vals[self._ix_U_lo] = g * inv_C0
        vals[self._ix_U_up] = g * inv_C0

    # -- events and energy terms ----------------------------------------------------------------------
    def events(self) -> list:
        if self.sheet.law != "percolation":
            return []
        floor = 1e-4 ** (1.0 / self.sheet.t)  # the sheet resistance has risen 1e4 x: X / (D - 1) = floor
        return [("percolation_loss", -1,
                 lambda ctx: self.sheet.percolation_margin(ctx.lam, max(self.lam_max, ctx.lam)) - floor)]

    def powers(self, ctx) -> dict:
        el = ctx.el
        return {"D_electrode": float(np.sum(self.link_resistances(el) * el["I"][:-1] ** 2))}

    def electrostatic_energy(self, u: np.ndarray, v: np.ndarray) -> float:
        """sum q_j**2 / 2 C_j = sum C0 u_j v_j / 2 [J]."""
        return float(np.sum(0.5 * self.C0 * u * v))

    # -- SPICE (docs/spice.md) ------------------------------------------------------------------------
    def spice(self, net, lam, mech, sheet, line, lam0):
        """Write the line into ``net`` (:class:`dynsim.spice.netlist.Netlist`): charge-form capacitors, the
        link sources and the peak follower of the remembered maximum stretch. ``lam`` and ``lam0`` are the
        stretch and rest-stretch symbols; ``mech``, ``sheet`` and ``line`` are this line's laws with symbolic
        parameters (their capacitance and resistance print as ``.func`` s). Returns <v**2> (node ``vsq``)."""
        from ..spice.expr import Sym

        N = self.N
        ideal = not isinstance(sheet.R_sq0, Sym) and sheet.R_sq0 == 0.0
        if ideal:  # one segment at the tab voltage (the plan allows no other with ideal electrodes)
            R_line = None
        elif self.needs_step_hook:
            net.comment("remembered maximum stretch lam0+v(m): peak follower (dynsim updates it after each step)")
            net.element("Cm m 0 1")
            net.element(f"Bm 0 m i={PEAK_FOLLOWER_RATE:g}*max(v(x)-v(m),0)")
            net.element("Rmleak m x", PEAK_LEAK_OHM)
            rline = net.func("rline", ("l", "lm"), lambda l, lm: line.line_resistance(sheet(l, lm)[0], 0.0, l)[0],
                             "line resistance [ohm] at stretch l after a maximum stretch lm (MODEL.md 5)")
            R_line = rline(lam, lam0 + Sym("v(m)"))
        else:
            rline = net.func("rline", ("l",), lambda l: line.line_resistance(sheet(l, l)[0], 0.0, l)[0],
                             "line resistance [ohm] at stretch l: both electrodes in series, layers in parallel")
            R_line = rline(lam)
        segments = f"{N} segments" if N > 1 else "1 segment"
        cseg = net.func("cseg", ("l",), lambda l: mech.capacitance(l) / N,
                        f"capacitance of one of the {segments} [F] at stretch l (MODEL.md 1, 6)")
        # With N > 1 the laws are evaluated once per Newton iterate, on a node each, not inside every one of
        # the N capacitors and N links (ngspice expands a .func in place: 2N copies of the percolation law's
        # pow). Each node holds law / law at rest - 1, zero at rest, so that 'uic''s start at 0 V is the rest
        # state. Measured on the work-precision decks: 4-5x faster in ngspice, same errors (issue 12 item 4).
        C_seg = cseg(lam)
        if N > 1 and isinstance(C_seg, Sym) and C_seg.value is None:
            cs0 = net.param("cs0", cseg(lam0), "segment capacitance at rest [F]", always=True)
            net.comment("segment capacitance over its rest value, minus 1 (node ncs)")
            net.element("Bcs ncs 0", f"v={C_seg / cs0 - 1.0}")
            C_seg = cs0 * (1.0 + Sym("v(ncs)"))
        if N > 1 and isinstance(R_line, Sym) and R_line.value is None:
            rest = rline(lam0, lam0) if self.needs_step_hook else rline(lam0)
            rl0 = net.param("rl0", rest, "line resistance at rest [ohm]", always=True)
            net.comment("line conductance over its rest value, minus 1 (node ngl)")
            net.element("Brl ngl 0", f"v={rl0 / R_line - 1.0}")
            R_line = rl0 / (1.0 + Sym("v(ngl)"))
            link = lambda v, inv: v * inv * (1.0 + Sym("v(ngl)")) / rl0  # noqa: E731
        else:
            link = lambda v, inv: v * inv / R_line  # noqa: E731
        net.comment(f"electrode line: {segments} in charge form Q = C(lam) v, links from the tab")
        nodes = ["tab"] + [f"v{k}" for k in range(1, N + 1)]
        for k in range(1, N + 1):
            a, b = nodes[k - 1], nodes[k]
            net.element(f"C{k}", b, "ret", f"Q={{{C_seg * Sym(f'v({b},ret)')}}}")
            if R_line is None:
                net.element(f"Vl{k}", a, b, "DC 0")
                continue
            share = self.line.share[k - 1]  # link k is share * R_line: write 16/rline, not rline*0.0625
            inv = round(1.0 / share)
            v = Sym(f"v({a},{b})")
            i = link(v, inv) if inv * share == 1.0 else v / (share * R_line)
            net.element(f"Bl{k}", a, b, f"i={i}")
        v2 = sum((Sym(f"v(v{k},ret)") ** 2 for k in range(1, N + 1)), 0.0)
        net.comment("mean squared segment voltage <v^2> [V^2] (the Maxwell stress is e(lam) <v^2>)")
        net.element("Bvsq vsq 0", f"v={v2 / N}")
        return Sym("v(vsq)")


PEAK_FOLLOWER_RATE = 1e8  # 1/s: the SPICE peak follower of the remembered maximum stretch
# from the peak follower's node to the stretch node: at DC the maximum is the stretch (a unique .op, as
# dynsim's operating point has it; without it Newton fails at the follower's kink), and a transient forgets
# a maximum over 1e12 s
PEAK_LEAK_OHM = 1e12
