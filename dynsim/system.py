"""The assembled DAE of one scene: membrane + electrode line + drive port (+ energy ledger).

Written as ``M y' = f(t, y)`` with a diagonal mass matrix ``M`` (1 on differential rows, 0 on algebraic
rows); IDA's residual is ``M yp - f`` and its Jacobian ``cj M - df/dy``. The small-signal path (issue 5)
uses the same ``M`` and ``df/dy``.

State layout (``StateLayout`` names every slot with its unit):

    u_j             segment charge over the segment's initial capacitance, q_j / C0 [V] (section 6)
    lam - lam0      stretch deviation (MODEL.md sections 1, 4); offset so the tolerance acts on the swing
    w               dlam/dt [1/s], only with inertia
    xi_k - lam0     viscous stretches of the Maxwell branches (section 3)
    E_*             energy quadratures [J] (section 9), only when the ledger is asked for

Blocks meet through the shared quantities: the stretch, the segment voltages ``v_j = u_j c(lam0)/c(lam)``
and the port current ``i0`` into the first segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import constitutive as con
from .blocks.drive import SourcePort, Waveform
from .blocks.electrode import LineGeometry, SheetResistance
from .errors import SceneError
from .mechanics import Mechanics
from .scene import Scene

LEDGER = ("E_source", "D_source", "D_electrode", "D_viscous", "D_damping", "W_prescribed")


@dataclass
class StateLayout:
    names: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    differential: list[bool] = field(default_factory=list)

    def add(self, name: str, unit: str, differential: bool, count: int = 1) -> slice:
        start = len(self.names)
        for j in range(count):
            self.names.append(name if count == 1 else f"{name}[{j}]")
            self.units.append(unit)
            self.differential.append(differential)
        return slice(start, start + count)

    @property
    def size(self) -> int:
        return len(self.names)


class DeaSystem:
    """The DAE of one scene. Build with :meth:`from_scene`; the plan fixes N, inertia and the ledger."""

    def __init__(self, scene: Scene, segments: int, lumped: bool, inertia: bool, ledger: bool):
        self.scene = scene
        self.mech = mech = Mechanics.from_scene(scene)
        load = scene.load
        self.prescribed = load.kind in ("clamp", "prescribed")
        if self.prescribed:
            # a prescribed stretch is imposed quasi-statically: the load supplies inertia and damping
            inertia = False
            if load.kind == "clamp":
                self._lam_t, self._lam_s = np.array([0.0]), np.array([load.stretch])
            else:
                self._lam_t, self._lam_s = np.asarray(load.times_s, float), np.asarray(load.stretches, float)
            self.lam0 = float(self.prescribed_stretch(0.0)[0][0])
        else:
            self.lam0 = mech.rest_stretch()
        self.inertia = inertia
        self.damped = mech.c_d > 0.0
        self.N = segments
        self.branches = [(b.shear_modulus_Pa, b.lock_Jm, b.shear_modulus_Pa * b.relaxation_time_s)
                         for b in scene.elastomer.branches]
        self.K = len(self.branches)
        self.ledger = ledger
        mode = mech.mode
        self.sheet = SheetResistance.from_scene(scene.electrodes, mode, self.lam0)
        self.line = LineGeometry(segments, lumped, mech.L0, mech.W0, mech.n, mode)
        self.waveform = Waveform(scene.drive)
        self.port = SourcePort(self.waveform, scene.drive.series_resistance_ohm, scene.drive.current_limit_A)
        if self.port.R_s == 0.0 and self.sheet.R_sq0 == 0.0:
            raise SceneError("drive.series_resistance_ohm", 0.0,
                             "> 0 when the electrodes are ideal (sheet resistance 0): an ideal voltage source on "
                             "a capacitor has no dynamics to integrate")
        self.c0 = float(mode.cap(self.lam0))
        self.C0 = float(mech.capacitance(self.lam0)) / segments  # initial segment capacitance [F]
        self.lam_max = self.lam0  # remembered maximum stretch (updated after each accepted step)
        # the remembered maximum is the one state updated between steps: only then must the solver step in Python
        self.needs_step_hook = self.sheet.law == "percolation" and self.sheet.memory and self.sheet.R_sq0 > 0

        # -- layout -----------------------------------------------------------------------------------------
        # charges first, mechanics after: the dense Maxwell row and stretch column then sit at the end, so
        # sparse LU has no fill-in (an arrow pointing at the last rows) and the chain stays banded
        lay = self.layout = StateLayout()
        self.sU = lay.add("segment_charge_over_C0", "V", True, self.N)
        self.iL = lay.add("stretch_dev", "-", self.inertia or self.damped).start
        self.iW = lay.add("stretch_rate", "1/s", True).start if self.inertia else None
        self.sX = lay.add("viscous_stretch_dev", "-", True, self.K)
        self.sQ = lay.add("energy", "J", True, len(LEDGER)) if ledger else slice(0, 0)
        if self.prescribed:
            lay.differential[self.iL] = False
        self.n = lay.size
        self.mass = np.array(lay.differential, dtype=float)
        self.algebraic_idx = [i for i, d in enumerate(lay.differential) if not d]
        self._build_pattern()

    @classmethod
    def from_scene(cls, scene: Scene, segments: int | None = None, lumped: bool | None = None,
                   inertia: bool | None = None, ledger: bool = True) -> "DeaSystem":
        a = scene.analysis
        return cls(scene, segments or a.segments, a.electrode_model == "lumped" if lumped is None else lumped,
                   scene.membrane.inertia if inertia is None else inertia, ledger)

    # -- prescribed stretch -------------------------------------------------------------------------------
    def prescribed_stretch(self, t):
        """(lam_p(t), dlam_p/dt) of a clamp or a prescribed history (piecewise linear)."""
        t = np.atleast_1d(np.asarray(t, float))
        lam = np.interp(t, self._lam_t, self._lam_s)
        if len(self._lam_t) == 1:
            return lam, 0.0 * t
        slopes = np.diff(self._lam_s) / np.diff(self._lam_t)
        k = np.clip(np.searchsorted(self._lam_t, t, side="right") - 1, 0, len(slopes) - 1)
        inside = (t >= self._lam_t[0]) & (t < self._lam_t[-1])
        return lam, np.where(inside, slopes[k], 0.0)

    def breakpoints(self, t_end: float) -> list[float]:
        pts = set(self.waveform.breakpoints(t_end))
        if self.prescribed:
            pts |= {float(x) for x in self._lam_t if 0.0 < x < t_end}
        return sorted(pts)

    # -- initial state --------------------------------------------------------------------------------------
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Film relaxed at rest with no charge; yp consistent with it."""
        y0 = np.zeros(self.n)
        self.lam_max = self.lam0
        yp0 = self.rhs(0.0, y0) * self.mass
        return y0, yp0

    # -- evaluation shared by rhs, Jacobian and outputs ---------------------------------------------------
    def _unpack(self, y):
        lam = float(y[self.iL]) + self.lam0
        w = float(y[self.iW]) if self.inertia else None
        xi = (y[self.sX] + self.lam0).tolist()
        u = y[self.sU]
        return lam, w, xi, u

    def _electrical(self, t, lam, u):
        """Segment voltages, link resistances and currents at one state (lam a float, u a 1-D array)."""
        mode, line, N = self.mech.mode, self.line, self.N
        c, dc = mode.cap(lam), mode.dcap(lam)
        a = self.c0 / c  # dv/du
        v = u * a
        R_sq, dR_sq = self.sheet(lam, max(self.lam_max, lam))
        R_line, dR_line = line.line_resistance(R_sq, dR_sq, lam)
        r = line.share * R_line
        i0, di0_dv1, di0_dr1 = self.port.current(t, v[0], r[0])
        I = np.empty(N + 1)
        I[0] = i0
        if N > 1:
            I[1:N] = (v[:-1] - v[1:]) * (N / R_line)  # links 2..N are R / N each
        I[N] = 0.0
        return dict(c=c, dc=dc, a=a, v=v, R_line=R_line, dR_line=dR_line, r=r, I=I,
                    di0_dv1=di0_dv1, di0_dr1=di0_dr1)

    def _stresses(self, lam, xi, v):
        """Force balance terms (MODEL.md section 4) [Pa]; s_k is the list of branch stresses."""
        mech = self.mech
        mean_v2 = float(np.dot(v, v)) / self.N
        s_e = mech.maxwell_coefficient(lam) * mean_v2
        s_el = mech.elastic_stress(lam)
        s_k = [con.branch_stress(mech.mode, lam, x, mu, J) for x, (mu, J, _) in zip(xi, self.branches)]
        s_load = 0.0 if self.prescribed else mech.load_stress(lam)
        return s_load, s_e, s_el, s_k, mean_v2

    # -- f(t, y) ------------------------------------------------------------------------------------------
    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """f(t, y) of ``M y' = f``."""
        mech = self.mech
        lam, w, xi, u = self._unpack(y)
        el = self._electrical(t, lam, u)
        s_load, s_e, s_el, s_k, _ = self._stresses(lam, xi, el["v"])
        F = s_load + s_e - s_el - sum(s_k)
        f = np.empty(self.n)
        # balances: mechanics
        if self.prescribed:
            f[self.iL] = self.prescribed_stretch(t)[0][0] - lam
        elif self.inertia:
            f[self.iL] = w
            f[self.iW] = (F - mech.c_d * w) / mech.inertia
        elif self.damped:
            f[self.iL] = F / mech.c_d
        else:
            f[self.iL] = F / mech.mu_a  # algebraic: scaled force balance
        if self.K:
            f[self.sX] = [con.branch_flow_rate(mech.mode, lam, x, mu, J, eta) for x, (mu, J, eta) in zip(xi, self.branches)]
        # balances: charge of each segment, in and out through its links
        I = el["I"]
        f[self.sU] = (I[:-1] - I[1:]) / self.C0
        if self.ledger:
            f[self.sQ] = self._powers(t, lam, w, xi, el, s_e, s_el, s_k)
        return f

    def _stretch_rate(self, t, lam, w, xi, F):
        if self.prescribed:
            return self.prescribed_stretch(t)[1][0]
        if self.inertia:
            return w
        return F / self.mech.c_d if self.damped else None

    def _powers(self, t, lam, w, xi, el, s_e, s_el, s_k):
        """Rates of the ledger quadratures (MODEL.md section 9) [W]."""
        mech = self.mech
        mV = mech.mode.multiplicity * mech.volume
        I, r, v = el["I"], el["r"], el["v"]
        vs = self.waveform(t)
        i0 = I[0]
        v_term = v[0] + r[0] * i0
        p = np.zeros(len(LEDGER))
        p[0] = vs * i0
        p[1] = (vs - v_term) * i0
        p[2] = float(np.sum(r * I[:-1] ** 2))
        c = con.dashpot_factor(mech.mode)
        for k, (mu, J, eta) in enumerate(self.branches):
            d = con.branch_flow_rate(mech.mode, lam, xi[k], mu, J, eta) / xi[k]
            p[3] += mech.volume * c * eta * d * d
        if self.inertia and mech.c_d > 0:
            p[4] = mV * mech.c_d * w * w
        elif self.damped and not self.prescribed:
            F = s_e - s_el - sum(s_k) + mech.load_stress(lam)
            p[4] = mV * F * F / mech.c_d
        if self.prescribed:
            s_presc = s_el + sum(s_k) - s_e  # stress the clamp exerts on the film
            p[5] = -mV * s_presc * self.prescribed_stretch(t)[1][0]  # work of the film on the clamp
        return p

    # -- Jacobian df/dy -----------------------------------------------------------------------------------
    def _build_pattern(self) -> None:
        """The fixed (row, col) list of df/dy entries plus the mass diagonal."""
        rows, cols = [], []
        L, W, N = self.iL, self.iW, self.N
        X = list(range(self.sX.start, self.sX.stop))
        U = list(range(self.sU.start, self.sU.stop))

        def add(r, c):
            rows.append(r)
            cols.append(c)

        # stretch row
        if self.prescribed:
            add(L, L)
        elif self.inertia:
            add(L, W)
            for c in [L, W, *X, *U]:
                add(W, c)
        else:
            for c in [L, *X, *U]:
                add(L, c)
        for x in X:
            add(x, L)
            add(x, x)
        for j, uj in enumerate(U):
            add(uj, L)
            for dj in (-1, 0, 1):
                if 0 <= j + dj < N:
                    add(uj, U[j + dj])
        self.pat_rows = np.array(rows, dtype=np.intp)
        self.pat_cols = np.array(cols, dtype=np.intp)
        slot = self._slot = {(r, c): k for k, (r, c) in enumerate(zip(rows, cols))}
        # index arrays of the entry groups that jac_values fills vectorised
        F_row = W if self.inertia else L
        self._ix_F_U = np.array([slot.get((F_row, u), -1) for u in U], dtype=np.intp)
        self._ix_U_L = np.array([slot[(u, L)] for u in U], dtype=np.intp)
        self._ix_U_U = np.array([slot[(u, u)] for u in U], dtype=np.intp)
        self._ix_U_lo = np.array([slot[(U[j], U[j - 1])] for j in range(1, N)], dtype=np.intp)
        self._ix_U_up = np.array([slot[(U[j], U[j + 1])] for j in range(N - 1)], dtype=np.intp)

    def jac_values(self, t: float, y: np.ndarray) -> np.ndarray:
        """df/dy at the pattern entries (ledger rows are left out: they never feed back)."""
        mech, N = self.mech, self.N
        lam, w, xi, u = self._unpack(y)
        el = self._electrical(t, lam, u)
        v, a, r, I = el["v"], el["a"], el["r"], el["I"]
        dv_dlam = -v * el["dc"] / el["c"]
        vals = np.zeros(len(self.pat_rows))
        mech = self.mech
        slot = self._slot
        L, W = self.iL, self.iW

        dF_dlam, dF_du, dF_dxi = self.force_partials(lam, xi, el)
        dq_dlam = np.zeros(self.K)
        dq_dxi = np.zeros(self.K)
        cdash = con.dashpot_factor(mech.mode)
        for k, (mu, J, eta) in enumerate(self.branches):
            lam_e = lam / xi[k]
            D = con.branch_driving(mech.mode, lam, xi[k], mu, J)
            I1e = mech.mode.I1(lam_e)
            dI1e = mech.mode.dI1(lam_e)
            dD = con.dW_dI1(I1e, mu, J) * dI1e + lam_e * (con.d2W_dI12(I1e, mu, J) * dI1e**2
                                                          + con.dW_dI1(I1e, mu, J) * mech.mode.d2I1(lam_e))
            dq_dlam[k] = dD / (cdash * eta)
            dq_dxi[k] = (D - lam_e * dD) / (cdash * eta)

        if self.prescribed:
            vals[slot[L, L]] = -1.0
        elif self.inertia:
            Minv = 1.0 / mech.inertia
            vals[slot[L, W]] = 1.0
            vals[slot[W, L]] = dF_dlam * Minv
            vals[slot[W, W]] = -mech.c_d * Minv
            for k in range(self.K):
                vals[slot[W, self.sX.start + k]] = dF_dxi[k] * Minv
            vals[self._ix_F_U] = dF_du * Minv
        else:
            scale = 1.0 / (mech.c_d if self.damped else mech.mu_a)
            vals[slot[L, L]] = dF_dlam * scale
            for k in range(self.K):
                vals[slot[L, self.sX.start + k]] = dF_dxi[k] * scale
            vals[self._ix_F_U] = dF_du * scale
        for k in range(self.K):
            x = self.sX.start + k
            vals[slot[x, L]] = dq_dlam[k]
            vals[slot[x, x]] = dq_dxi[k]

        # charge balances: I_j in, I_{j+1} out; I_0 = i0 from the port (module docstring of blocks.drive)
        dRl = el["dR_line"]
        dI_dlam = np.zeros(N + 1)
        dI_dlam[0] = el["di0_dv1"] * dv_dlam[0] + el["di0_dr1"] * self.line.share[0] * dRl
        if N > 1:
            dI_dlam[1:N] = (dv_dlam[:-1] - dv_dlam[1:]) / r[1:] - I[1:N] * dRl / el["R_line"]
        inv_C0 = 1.0 / self.C0
        g = a / r  # conductance of each link times dv/du
        vals[self._ix_U_L] = (dI_dlam[:-1] - dI_dlam[1:]) * inv_C0
        d_in = -g.copy()
        d_in[0] = el["di0_dv1"] * a
        d_out = np.zeros(N)
        d_out[:-1] = g[1:]
        vals[self._ix_U_U] = (d_in - d_out) * inv_C0
        vals[self._ix_U_lo] = g[1:] * inv_C0
        vals[self._ix_U_up] = g[1:] * inv_C0
        return vals

    def force_partials(self, lam: float, xi: list, el: dict):
        """Partials of the net force F = s_load + s_e - s_el - sum s_k (MODEL.md section 4) [Pa]:
        (dF/dlam, dF/du_j array, dF/dxi_k array)."""
        mech, N = self.mech, self.N
        v, a = el["v"], el["a"]
        dv_dlam = -v * el["dc"] / el["c"]
        e, de = mech.maxwell_coefficient(lam), mech.maxwell_coefficient_slope(lam)
        dF_dlam = (0.0 if self.prescribed else mech.load_stiffness(lam)) + de * float(np.dot(v, v)) / N \
            + e * 2.0 * float(np.dot(v, dv_dlam)) / N - mech.elastic_stiffness(lam)
        dF_du = e * 2.0 * v * a / N
        dF_dxi = np.zeros(self.K)
        for k, (mu, J, _) in enumerate(self.branches):
            lam_e = lam / xi[k]
            stiff = con.nominal_stiffness(mech.mode, lam_e, mu, J)
            dF_dlam -= stiff / xi[k] ** 2
            dF_dxi[k] = stiff * lam / xi[k] ** 3 + con.nominal_stress(mech.mode, lam_e, mu, J) / xi[k] ** 2
        return dF_dlam, dF_du, dF_dxi

    def jacobian_dense(self, t: float, y: np.ndarray) -> np.ndarray:
        """df/dy as a dense matrix (for tests and small systems)."""
        J = np.zeros((self.n, self.n))
        J[self.pat_rows, self.pat_cols] = self.jac_values(t, y)
        return J

    # -- events -------------------------------------------------------------------------------------------
    def event_functions(self, pull_in_stretch: float | None, disabled: set[str] = frozenset()):
        """(names, g(t, y) -> array, directions). Each g crosses zero at its physical event."""
        mech = self.mech
        names, dirs = [], []
        wanted = [("gent_lock", math.isfinite(mech.Jm_a), -1),
                  ("percolation_loss", self.sheet.law == "percolation", -1),
                  ("pull_in", pull_in_stretch is not None and not self.prescribed, 1)]
        for name, applies, direction in wanted:
            if applies and name not in disabled:
                names.append(name)
                dirs.append(direction)

        v2_fold = max(mech.voltage_squared(pull_in_stretch), 1.0) if pull_in_stretch is not None else 1.0

        def g(t, y):
            lam, _, _, u = self._unpack(y)
            out = []
            if "gent_lock" in names:
                # 1 % of the lock left: (1 - (I1 - 3)/Jm) falls to 0.01
                out.append(1.0 - (mech.mode.I1(lam) - 3.0) / mech.Jm_a - 0.01)
            if "percolation_loss" in names:
                # the sheet resistance has risen 1e4 x: X / (D - 1) = 1e-4**(1/t)
                out.append(self.sheet.percolation_margin(lam, max(self.lam_max, lam)) - 1e-4 ** (1.0 / self.sheet.t))
            if "pull_in" in names:
                # past the quasi-static fold with more voltage than any relaxed equilibrium there can hold
                mean_v2 = float(np.dot(u, u)) * (self.c0 / mech.mode.cap(lam)) ** 2 / self.N
                excess = (mean_v2 - mech.voltage_squared(lam)) / v2_fold
                out.append(min(lam - pull_in_stretch, excess))
            return np.array(out)

        return names, g, dirs
