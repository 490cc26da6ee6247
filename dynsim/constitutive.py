"""Hyperelastic springs and viscous branches (MODEL.md sections 2-3), vectorised over stretch.

Free energy per reference volume ``W(I1)``: Gent ``-mu Jm/2 ln(1 - (I1 - 3)/Jm)``, which is neo-Hookean
``mu/2 (I1 - 3)`` for ``Jm = inf``. The nominal stress conjugate to ``lam`` is ``s = (1/m) dW/dlam`` with the
mode multiplicity ``m`` (see :mod:`dynsim.kinematics`).

Viscous branch ``k`` (MODEL.md section 3): its spring sees the elastic stretch ``lam_e = lam / xi``. The
dashpot flows in the same mode as the film (equibiaxial ``xi1 = xi2 = xi``; pure shear ``xi2 = 1``) with
rate of deformation ``D = d diag(1, 1, -2)`` resp. ``d diag(1, 0, -1)``, ``d = (dxi/dt)/xi``. Equating the
power the spring releases into the dashpot, ``lam_e W'(I1e) dI1e/dlam_e d``, to the dashpot dissipation
``2 eta D:D = c eta d**2`` (``c = 12`` equibiaxial, ``4`` pure shear) gives the flow rule

    dxi/dt = xi * lam_e W'(I1e) dI1e/dlam_e / (c eta),

which for equibiaxial flow is MODEL.md's ``xi/(6 eta) mu ((lam/xi)**2 - (xi/lam)**4) / g``, and the
dissipation rate ``c eta d**2 >= 0`` per reference volume. ``docs/model.md`` has the derivation.
"""

from __future__ import annotations

import numpy as np

from .kinematics import Mode


# These run in the residual at every call: plain float arithmetic (numpy arrays work too), no numpy scalars.
_INF = float("inf")


def _g(I1, Jm):
    return 1.0 - (I1 - 3.0) / Jm  # Jm = inf gives exactly 1


def energy_density(I1, mu, Jm):
    """W(I1) [J/m^3] of a Gent (or neo-Hookean, Jm = inf) spring."""
    if Jm == _INF:
        return 0.5 * mu * (I1 - 3.0)
    return -0.5 * mu * Jm * np.log(_g(I1, Jm))


def dW_dI1(I1, mu, Jm):
    if Jm == _INF:
        return 0.5 * mu + 0.0 * I1
    return 0.5 * mu / _g(I1, Jm)


def d2W_dI12(I1, mu, Jm):
    if Jm == _INF:
        return 0.0 * I1
    return 0.5 * mu / (Jm * _g(I1, Jm) ** 2)


def nominal_stress(mode: Mode, lam, mu, Jm):
    """s = (1/m) dW/dlam [Pa]: equibiaxial Gent ``mu (lam - lam**-5) / g`` (MODEL.md section 2)."""
    I1 = mode.I1(lam)
    return dW_dI1(I1, mu, Jm) * mode.dI1(lam) / mode.multiplicity


def nominal_stiffness(mode: Mode, lam, mu, Jm):
    """ds/dlam [Pa]."""
    I1 = mode.I1(lam)
    return (d2W_dI12(I1, mu, Jm) * mode.dI1(lam) ** 2 + dW_dI1(I1, mu, Jm) * mode.d2I1(lam)) / mode.multiplicity


def dashpot_factor(mode: Mode) -> float:
    """c in the dashpot dissipation ``c eta d**2`` (12 equibiaxial, 4 pure shear)."""
    return 12.0 if mode.multiplicity == 2 else 4.0


def branch_stress(mode: Mode, lam, xi, mu, Jm):
    """Nominal stress of a Maxwell branch with viscous stretch xi: ``(1/m) W'(I1e) dI1e/dlam_e / xi``."""
    lam_e = lam / xi
    return nominal_stress(mode, lam_e, mu, Jm) / xi


def branch_driving(mode: Mode, lam, xi, mu, Jm):
    """``lam_e W'(I1e) dI1e/dlam_e`` [Pa]: the power per unit flow rate d that the spring offers the dashpot."""
    lam_e = lam / xi
    return lam_e * dW_dI1(mode.I1(lam_e), mu, Jm) * mode.dI1(lam_e)


def branch_flow_rate(mode: Mode, lam, xi, mu, Jm, eta):
    """dxi/dt [1/s] of a Maxwell branch (module docstring)."""
    return xi * branch_driving(mode, lam, xi, mu, Jm) / (dashpot_factor(mode) * eta)
