"""Linearization of the same DAE about an operating point: ``(j w M - A) x = B u`` (DESIGN.md "Linearize").

``A = df/dy`` is the analytic Jacobian of :class:`~dynsim.system.DeaSystem` (the one IDA uses), ``M`` its
mass diagonal, ``B = df/dv_s`` the input vector of the source voltage. Outputs are rows ``C x + D u``. One
sparse LU factorization per frequency serves every output.

The modes of the linear model are the finite eigenvalues ``s`` of the pencil ``(A, M)``, ``A v = s M v``
(solutions ``v e^{st}`` of ``M x' = A x``). ``M`` is a singular diagonal (algebraic rows have ``M = 0``):
their eigenvalues are infinite and dropped. Up to ``_DENSE_MAX`` states the pencil is solved densely
(QZ, ``scipy.linalg.eig``, under 0.2 s); above, the poles of a coarser model of the same film (fewer
electrode segments, solved densely) are refined on the full model by Rayleigh-quotient inverse iteration,
one sparse LU per step (shift-invert Arnoldi was tried: the RC line's many real modes crowd every shift
above its corner frequency and ARPACK stalls). A complex pair
``s = -zeta w0 +- j w0 sqrt(1 - zeta**2)`` is a resonance with natural frequency ``w0 = |s|``, damping
ratio ``zeta = -Re s / |s|`` and quality factor ``Q = 1 / (2 zeta)``.

:meth:`LinearModel.to_statespace` eliminates the algebraic states (Kron reduction, the Schur complement of
their block) and returns a ``control.StateSpace``.

The operating point (:func:`operating_point`) is issue 2's relaxed equilibrium at the DC bias: the viscous
branches relaxed (``xi = lam``), every segment at the bias voltage, no current, the film at rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from .errors import SceneError
from .system import DeaSystem

#: transfer-function name -> (output signal, input signal, unit of the ratio). Signal names carry their units
#: as dynsim's outputs do (``stretch`` and ``thickness_strain`` are dimensionless); the ratio's unit follows
#: from them (docs/frequency.md, "Naming").
TRANSFER = {
    "stretch": ("stretch", "source_voltage_V", "1/V"),
    "displacement_m": ("displacement_m", "source_voltage_V", "m/V"),
    "thickness_strain": ("thickness_strain", "source_voltage_V", "1/V"),
    "blocked_force_N": ("blocked_force_N", "source_voltage_V", "N/V"),
    "current_A": ("current_A", "source_voltage_V", "A/V"),
    "admittance_S": ("current_A", "tab_voltage_V", "S"),
    "impedance_ohm": ("tab_voltage_V", "current_A", "ohm"),
}
#: transfer-function name -> unit
TRANSFER_UNITS = {k: v[2] for k, v in TRANSFER.items()}


def operating_point(system: DeaSystem, bias_V: float) -> np.ndarray:
    """The state of the relaxed film held at DC voltage ``bias_V`` (MODEL.md section 4, docs/model.md F).

    Raises SceneError when the bias is beyond the electromechanical instability (no stable state)."""
    mech = system.mech
    if system.prescribed:
        lam = system.lam0
    elif bias_V**2 <= abs(mech.voltage_squared(system.lam0)):
        # a bias whose square is within the curve's rounding at rest (the curve is 0 there up to the rest
        # stretch's own rounding; a square that underflows) leaves the film at rest
        lam = system.lam0
    else:
        target = bias_V**2
        lam_hi = system.lam0
        step = 1e-3
        # walk up the stable branch until phi2(lam) exceeds the target or the branch folds
        while mech.voltage_squared(lam_hi) < target:
            nxt = lam_hi * (1 + step)
            if mech.voltage_squared_slope(nxt) <= 0 or nxt >= mech.lock_stretch:
                raise SceneError("drive.bias_V", bias_V,
                                 f"a bias below the electromechanical instability ({np.sqrt(max(mech.voltage_squared(lam_hi), 0)):.6g} V"
                                 " per layer) so that a stable operating point exists")
            lam_hi = nxt
            step = min(step * 1.5, 0.05)
        # a bias whose square is below the curve at rest (it underflows, or rounds to it) leaves the film there
        lam = system.lam0 if lam_hi == system.lam0 else brentq(
            lambda z: mech.voltage_squared(z) - target, system.lam0, lam_hi, xtol=1e-15, rtol=1e-14)
    y = np.zeros(system.n)
    y[system.iL] = lam - system.lam0
    y[system.sX] = lam - system.lam0
    y[system.sU] = bias_V * mech.mode.cap(lam) / system.c0  # v_j = u_j c0 / c(lam) = bias
    system.lam_max = max(system.lam_max, lam)
    return y


# below this many states a dense complex solve beats building and factoring a sparse matrix, and the dense
# eigen-solve of the pencil takes under 0.2 s
_DENSE_MAX = 200


@dataclass(frozen=True)
class Resonance:
    """An oscillatory mode: the pole pair ``s = -zeta w0 +- j w0 sqrt(1 - zeta**2)`` of the linear model.

    Attributes
    ----------
    f_Hz : float
        Natural frequency ``|s| / (2 pi)`` [Hz].
    damping_ratio : float
        ``zeta = -Re s / |s|`` [1] (negative for an unstable mode).
    quality_factor : float
        ``Q = 1 / (2 zeta)`` [1] (inf when undamped).
    """

    f_Hz: float
    damping_ratio: float
    quality_factor: float

    @classmethod
    def from_pole(cls, s: complex) -> "Resonance":
        w0 = abs(s)
        zeta = -s.real / w0
        return cls(float(w0 / (2 * np.pi)), float(zeta), float(0.5 / zeta) if zeta != 0 else float("inf"))

    def to_dict(self) -> dict:
        return {"f_Hz": self.f_Hz, "damping_ratio": self.damping_ratio, "quality_factor": self.quality_factor}


@dataclass
class LinearModel:
    """``M x' = A x + B u``, outputs ``C x + D u`` by name; ``u`` is the source voltage [V]."""

    M: np.ndarray
    A: sp.csc_matrix
    B: np.ndarray
    C: dict
    D: dict
    R_s: float
    meta: dict = field(default_factory=dict)
    state_names: list = field(default_factory=list)  # with units, e.g. "segment_charge_over_C0[0]_V"

    def __post_init__(self) -> None:
        n = len(self.M)
        if n <= _DENSE_MAX:
            self._dense = -self.A.toarray()
            return
        # K(w) = j w M - A on a fixed CSC pattern (A's entries plus the diagonal): per frequency only the
        # data vector changes, so no sparse-matrix arithmetic runs inside the sweep
        self._dense = None
        pattern = (abs(self.A) + sp.identity(n, format="csc")).tocsc()
        pattern.sort_indices()
        self._indptr, self._indices = pattern.indptr, pattern.indices
        coo = pattern.tocoo()  # entries in CSC storage order
        self._minus_A = -np.asarray(self.A.tocsr()[coo.row, coo.col]).ravel()
        self._diag_slots = np.nonzero(coo.row == coo.col)[0]

    def solve(self, omega: float, rhs: np.ndarray | None = None) -> np.ndarray:
        """Solve ``(j w M - A) x = rhs`` (default ``B``: the response to a unit source-voltage phasor): one
        sparse LU, or a dense solve when small."""
        b = (self.B if rhs is None else rhs).astype(complex)
        if self._dense is not None:
            K = self._dense.astype(complex)
            K[np.diag_indices_from(K)] += 1j * omega * self.M
            return np.linalg.solve(K, b)
        data = self._minus_A.astype(complex)
        data[self._diag_slots] += 1j * omega * self.M
        K = sp.csc_matrix((data, self._indices, self._indptr), shape=(len(self.M), len(self.M)))
        return spla.splu(K).solve(b)

    def _solve_all(self, omega: np.ndarray) -> np.ndarray:
        """x(w) for every frequency: stacked dense solves in blocks when small, else one sparse LU each."""
        if self._dense is None:
            return np.array([self.solve(w) for w in omega])
        n = len(self.M)
        block = max(1, int(4e6 // (n * n)))  # about 64 MB of complex matrices at a time
        out = np.empty((len(omega), n), complex)
        idx = np.arange(n)
        for a in range(0, len(omega), block):
            w = omega[a:a + block]
            K = np.broadcast_to(self._dense, (len(w), n, n)).astype(complex)
            K[:, idx, idx] += 1j * w[:, None] * self.M[None, :]
            out[a:a + block] = np.linalg.solve(K, np.broadcast_to(self.B.astype(complex), (len(w), n))[..., None])[..., 0]
        return out

    def response(self, omega: np.ndarray, names: list[str]) -> dict[str, np.ndarray]:
        """Complex transfer functions (TRANSFER_UNITS) at each angular frequency [rad/s]."""
        omega = np.atleast_1d(np.asarray(omega, float))
        out = {n: np.empty(len(omega), complex) for n in names}
        direct = [n for n in names if n in self.C]
        X = self._solve_all(omega)
        for k, w in enumerate(omega):
            x = X[k]
            i = self.C["current_A"] @ x + self.D["current_A"]
            for n in direct:
                out[n][k] = self.C[n] @ x + self.D[n]
            Y_tab = i / (1.0 - self.R_s * i)  # i / v_tab with v_tab = v_s - R_s i
            if "admittance_S" in names:
                out["admittance_S"][k] = Y_tab
            if "impedance_ohm" in names:
                out["impedance_ohm"][k] = 1.0 / Y_tab
        return out

    def admittance(self, omega: np.ndarray) -> np.ndarray:
        """Current per source voltage [S] (source resistance included)."""
        return self.response(omega, ["current_A"])["current_A"]

    # -- modes ----------------------------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """Every finite eigenvalue ``s`` [1/s] of the pencil ``(A, M)``, ``A v = s M v`` (dense QZ)."""
        alpha, beta = scipy.linalg.eig(self.A.toarray(), np.diag(self.M), right=False, homogeneous_eigvals=True)
        finite = np.abs(beta) > 1e-10 * np.abs(alpha)  # beta = 0: an algebraic row's infinite eigenvalue
        return alpha[finite] / beta[finite]

    def refine_pole(self, s0: complex, rtol: float = 1e-12, max_iter: int = 12) -> complex:
        """The eigenvalue of the pencil nearest a guess ``s0`` [1/s], by Rayleigh-quotient inverse iteration:
        ``(A - sigma M) x_k+1 = M x_k``, ``s = sigma + <x_k, x_k+1>^-1 <x_k, x_k>``, one sparse LU per step."""
        n = len(self.M)
        Ms = sp.diags(self.M).tocsc()
        x = np.ones(n, complex) / np.sqrt(n)
        sigma = complex(s0)
        for _ in range(max_iter):
            try:
                lu = spla.splu((self.A - sigma * Ms).tocsc().astype(complex))
            except RuntimeError:  # exactly singular: sigma is an eigenvalue to working precision
                return sigma
            x_new = lu.solve(self.M * x)
            nu = np.vdot(x, x_new) / np.vdot(x, x)  # 1 / (s - sigma) along x
            s = sigma + 1.0 / nu
            x = x_new / np.linalg.norm(x_new)
            if abs(s - sigma) <= rtol * abs(s):
                return complex(s)
            sigma = s
        return complex(sigma)

    def resonances(self, f_band_Hz: tuple[float, float], guesses: np.ndarray | None = None) -> list[Resonance]:
        """The oscillatory modes (complex pole pairs) with natural frequencies between ``f_lo / 2`` and
        ``2 f_hi``, sorted by frequency.

        Up to ``_DENSE_MAX`` states the candidates come from the dense eigen-solve; above, ``guesses`` (poles of
        a coarser model of the same film, e.g. fewer electrode segments) stand in for them (without guesses a
        large model is solved densely, slowly). Each candidate is then refined on this model by
        :meth:`refine_pole` (QZ on the badly scaled pencil leaves residuals ~1e4 times larger)."""
        lo, hi = 0.5 * f_band_Hz[0], 2.0 * f_band_Hz[1]

        def oscillatory(s):
            # a real pole may carry rounding noise in its imaginary part
            s = np.asarray(s, complex)
            return s[(s.imag > 1e-6 * np.abs(s)) & (np.abs(s) >= 2 * np.pi * lo) & (np.abs(s) <= 2 * np.pi * hi)]

        candidates = self.poles() if len(self.M) <= _DENSE_MAX or guesses is None else guesses
        s = oscillatory([self.refine_pole(g) for g in oscillatory(candidates)])
        return sorted((Resonance.from_pole(complex(p)) for p in s), key=lambda r: r.f_Hz)

    # -- state space ----------------------------------------------------------------------------------
    def to_statespace(self, outputs: list[str] | None = None):
        """The model as a ``control.StateSpace`` from the source voltage [V] to ``outputs``.

        The algebraic states ``a`` (rows with ``M = 0``) are eliminated by the Schur complement of their
        block (Kron reduction): ``x_a = -A_aa^-1 (A_ad x_d + B_a u)``, so that

            x_d' = M_d^-1 (A_dd - A_da A_aa^-1 A_ad) x_d + M_d^-1 (B_d - A_da A_aa^-1 B_a) u
            y    = (C_d - C_a A_aa^-1 A_ad) x_d + (D - C_a A_aa^-1 B_a) u

        Parameters
        ----------
        outputs : list of str, optional
            Among the linear outputs ``stretch`` [1/V], ``displacement_m`` [m/V], ``thickness_strain`` [1/V],
            ``current_A`` [A/V] and, for a clamped film, ``blocked_force_N`` [N/V] (default: all of them).
            Admittance and impedance are ratios of two signals (current over tab voltage), not outputs of
            the source-driven system.

        Returns
        -------
        control.StateSpace
            Input ``source_voltage_V``; outputs named as asked (units in the names); states named by the
            layout with their units. Dense matrices.
        """
        import control

        outputs = list(outputs or self.C)
        for o in outputs:
            if o not in self.C:
                raise ValueError(f"output {o!r}: valid outputs are {', '.join(self.C)}")
        A = self.A.toarray()
        d = self.M != 0.0
        a = ~d
        C = np.array([self.C[o] for o in outputs])
        D = np.array([[self.D[o]] for o in outputs])
        B = self.B[:, None]
        Ad, Bd, Cd = A[np.ix_(d, d)], B[d], C[:, d]
        if a.any():
            Aaa = A[np.ix_(a, a)]
            X = np.linalg.solve(Aaa, np.hstack([A[np.ix_(a, d)], B[a]]))  # A_aa^-1 [A_ad, B_a]
            Ad = Ad - A[np.ix_(d, a)] @ X[:, :-1]
            Bd = Bd - A[np.ix_(d, a)] @ X[:, -1:]
            D = D - C[:, a] @ X[:, -1:]
            Cd = Cd - C[:, a] @ X[:, :-1]
        Minv = 1.0 / self.M[d]
        names = [nm for nm, keep in zip(self.state_names, d) if keep] if self.state_names else None
        return control.StateSpace(Minv[:, None] * Ad, Minv[:, None] * Bd, Cd, D, inputs=["source_voltage_V"],
                                  outputs=outputs, states=names, name="dea_linear_model")


def linearize(system: DeaSystem, t: float, y: np.ndarray) -> LinearModel:
    """Linear model of ``system`` at state ``y`` and time ``t``; the ledger quadratures are dropped (they
    never feed back)."""
    n = system.n
    A = sp.csc_matrix((system.jac_values(t, y), (system.pat_rows, system.pat_cols)), shape=(n, n))
    mech = system.mech
    lam, _, xi, u = system._unpack(y)
    el = system._electrical(t, lam, u)
    di0_dvs = -el["di0_dv1"]  # i0 depends on v_s - v1 only (blocks.drive)
    B = np.zeros(n)
    B[system.sU.start] = di0_dvs / system.C0
    e_L = np.zeros(n)
    e_L[system.iL] = 1.0
    C_i = np.zeros(n)  # i0(v1(u1, lam), r1(lam))
    C_i[system.sU.start] = el["di0_dv1"] * el["a"]
    dv1_dlam = -el["v"][0] * el["dc"] / el["c"]
    C_i[system.iL] = el["di0_dv1"] * dv1_dlam + el["di0_dr1"] * system.line.share[0] * el["dR_line"]
    A_area = mech.mode.area_stretch(lam)
    dA = 2.0 * lam if mech.mode.multiplicity == 2 else 1.0
    C = {"stretch": e_L, "displacement_m": mech.L0 * e_L, "thickness_strain": -(dA / A_area) * e_L,
         "current_A": C_i}
    D = {k: 0.0 for k in C}
    D["current_A"] = di0_dvs
    if system.prescribed:
        # the actuation force on the clamp: face area times (s_e - s_el - sum s_k), MODEL.md section 4
        dF_dlam, dF_du, dF_dxi = system.force_partials(lam, xi, el)
        row = np.zeros(n)
        row[system.sU] = dF_du * mech.face_area
        row[system.iL] = dF_dlam * mech.face_area
        row[system.sX] = dF_dxi * mech.face_area
        C["blocked_force_N"], D["blocked_force_N"] = row, 0.0
    keep = np.ones(n, bool)
    keep[system.sQ] = False
    idx = np.nonzero(keep)[0]
    names = [nm if unit in ("-", "") else f"{nm}_{unit.replace('/', '_per_')}"
             for nm, unit in zip(system.layout.names, system.layout.units)]
    return LinearModel(system.mass[idx], A[idx][:, idx].tocsc(), B[idx], {k: v[idx] for k, v in C.items()}, D,
                       system.port.R_s, {"stretch": lam}, [names[i] for i in idx])
