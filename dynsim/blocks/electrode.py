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
