"""Kinematics of the two deformation modes (MODEL.md section 1).

Everything mechanical in dynsim is written in terms of one stretch ``lam`` (lambda1) and a mode. A mode
knows the first invariant ``I1(lam)``, the factor ``c(lam)`` in the capacitance ``eps A0 c(lam) / H``, the
in-plane area stretch ``lambda1 lambda2`` and the thickness stretch ``lambda3``, and the multiplicity ``m``:
the number of face pairs that the nominal stress ``s`` works on, so that the power of ``s`` on a film of
reference volume ``V`` is ``m V s dlam/dt`` and ``s = (1/m) dW/dlam`` (MODEL.md section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Mode:
    """A deformation mode. All functions take the stretch lam (lambda1) and return plain floats/arrays."""

    name: str
    multiplicity: int  # m: 2 for equibiaxial (both in-plane directions), 1 for pure shear

    def I1(self, lam):
        return 2.0 * lam**2 + lam**-4 if self.multiplicity == 2 else lam**2 + 1.0 + lam**-2

    def dI1(self, lam):
        return 4.0 * lam - 4.0 * lam**-5 if self.multiplicity == 2 else 2.0 * lam - 2.0 * lam**-3

    def d2I1(self, lam):
        return 4.0 + 20.0 * lam**-6 if self.multiplicity == 2 else 2.0 + 6.0 * lam**-4

    def cap(self, lam):
        """c(lam): capacitance of one layer is eps A0 c(lam) / H (MODEL.md section 1)."""
        return lam**4 if self.multiplicity == 2 else lam**2

    def dcap(self, lam):
        return 4.0 * lam**3 if self.multiplicity == 2 else 2.0 * lam

    def d2cap(self, lam):
        return 12.0 * lam**2 if self.multiplicity == 2 else 2.0 + 0.0 * lam

    def area_stretch(self, lam):
        """lambda1 * lambda2, the in-plane area stretch."""
        return lam**2 if self.multiplicity == 2 else lam

    def thickness_stretch(self, lam):
        """lambda3 = 1 / (lambda1 lambda2)."""
        return 1.0 / self.area_stretch(lam)

    def resistance_shape(self, lam):
        """lambda1 / lambda2: the electrode's end-to-end resistance is R_sq (L0 / W0) times this."""
        return 1.0 + 0.0 * lam if self.multiplicity == 2 else lam


MODES = {"equibiaxial": Mode("equibiaxial", 2), "pure_shear": Mode("pure_shear", 1)}


def gent_lock_stretch(Jm: float, mode: Mode) -> float:
    """The stretch above 1 at which ``I1 - 3 = Jm`` (inf for neo-Hookean, ``Jm = inf``)."""
    if math.isinf(Jm):
        return math.inf
    lo, hi = 1.0, 2.0
    while mode.I1(hi) - 3.0 < Jm:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mode.I1(mid) - 3.0 < Jm:
            lo = mid
        else:
            hi = mid
    return lo
