"""Linearization of the same DAE about an operating point: ``(j w M - A) x = B u`` (DESIGN.md "Linearize").

``A = df/dy`` is the analytic Jacobian of :class:`~dynsim.system.DeaSystem` (the one IDA uses), ``M`` its
mass diagonal, ``B = df/dv_s`` the input vector of the source voltage. Outputs are rows ``C x + D u``; the
terminal current gives the admittance ``Y(w) = C (j w M - A)^-1 B + D``. One sparse factorization per
frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .system import DeaSystem


@dataclass
class LinearModel:
    M: np.ndarray
    A: sp.csc_matrix
    B: np.ndarray
    C_current: np.ndarray
    D_current: float
    C_stretch: np.ndarray

    def solve(self, omega: float) -> np.ndarray:
        """State response x(w) to a unit source-voltage phasor."""
        K = (1j * omega * sp.diags(self.M) - self.A).tocsc()
        return spla.spsolve(K, self.B.astype(complex))

    def admittance(self, omega: np.ndarray) -> np.ndarray:
        """Terminal admittance [S] seen by the source voltage, including the series resistance path."""
        return np.array([self.C_current @ self.solve(w) + self.D_current for w in np.atleast_1d(omega)])


def linearize(system: DeaSystem, t: float, y: np.ndarray) -> LinearModel:
    """Linear model of ``system`` at state ``y`` and time ``t`` (ledger rows excluded: they never feed back)."""
    n = system.n
    A = sp.csc_matrix((system.jac_values(t, y), (system.pat_rows, system.pat_cols)), shape=(n, n))
    lam, _, _, u = system._unpack(y)
    el = system._electrical(t, lam, u)
    di0_dvs = -el["di0_dv1"]  # i0 depends on v_s - v1 only (blocks.drive)
    B = np.zeros(n)
    B[system.sU.start] = di0_dvs / system.C0
    # current row: i0(v1(u1, lam), r1(lam))
    C = np.zeros(n)
    C[system.sU.start] = el["di0_dv1"] * el["a"]
    dv1_dlam = -el["v"][0] * el["dc"] / el["c"]
    C[system.iL] = el["di0_dv1"] * dv1_dlam + el["di0_dr1"] * system.line.share[0] * el["dR_line"]
    C_lam = np.zeros(n)
    C_lam[system.iL] = 1.0
    keep = np.ones(n, bool)
    keep[system.sQ] = False
    M = system.mass.copy()
    if system.ledger:  # drop the quadratures: a singular-free, smaller model
        idx = np.nonzero(keep)[0]
        A = A[idx][:, idx]
        return LinearModel(M[idx], A.tocsc(), B[idx], C[idx], di0_dvs, C_lam[idx])
    return LinearModel(M, A, B, C, di0_dvs, C_lam)
