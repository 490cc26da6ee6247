"""Linearization of the same DAE about an operating point: ``(j w M - A) x = B u`` (DESIGN.md "Linearize").

``A = df/dy`` is the analytic Jacobian of :class:`~dynsim.system.DeaSystem` (the one IDA uses), ``M`` its
mass diagonal, ``B = df/dv_s`` the input vector of the source voltage. Outputs are rows ``C x + D u``. One
sparse LU factorization per frequency serves every output.

The operating point (:func:`operating_point`) is issue 2's relaxed equilibrium at the DC bias: the viscous
branches relaxed (``xi = lam``), every segment at the bias voltage, no current, the film at rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from .errors import SceneError
from .system import DeaSystem

#: transfer-function name -> unit (per volt of source voltage unless stated)
TRANSFER_UNITS = {
    "stretch": "1/V", "displacement_m": "m/V", "thickness_strain": "1/V", "blocked_force_N": "N/V",
    "current_A": "A/V", "admittance_S": "S", "impedance_ohm": "ohm",
}


def operating_point(system: DeaSystem, bias_V: float) -> np.ndarray:
    """The state of the relaxed film held at DC voltage ``bias_V`` (MODEL.md section 4, docs/model.md F).

    Raises SceneError when the bias is beyond the electromechanical instability (no stable state)."""
    mech = system.mech
    if system.prescribed:
        lam = system.lam0
    elif bias_V == 0.0:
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
        lam = brentq(lambda z: mech.voltage_squared(z) - target, system.lam0, lam_hi, xtol=1e-15, rtol=1e-14)
    y = np.zeros(system.n)
    y[system.iL] = lam - system.lam0
    y[system.sX] = lam - system.lam0
    y[system.sU] = bias_V * mech.mode.cap(lam) / system.c0  # v_j = u_j c0 / c(lam) = bias
    system.lam_max = max(system.lam_max, lam)
    return y


# below this many states a dense complex solve beats building and factoring a sparse matrix
_DENSE_MAX = 200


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
    return LinearModel(system.mass[idx], A[idx][:, idx].tocsc(), B[idx], {k: v[idx] for k, v in C.items()}, D,
                       system.port.R_s, {"stretch": lam})
