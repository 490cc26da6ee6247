"""Quasi-static electromechanics: equilibrium stretch against voltage, the instability, the snap.

At a relaxed equilibrium the viscous branches carry no stress and the force balance of MODEL.md section 4
is ``s_load(lam) + e(lam) phi**2 = s_a(lam) + s_electrode(lam)``. It is linear in ``phi**2``, so every
equilibrium is ``phi(lam) = sqrt(phi2(lam))`` with ``phi2`` explicit (:meth:`Mechanics.voltage_squared`):
the equilibrium set is a graph over the stretch. Continuation in the stretch therefore follows the curve
through every fold in the voltage exactly. The electromechanical instability (EMI) is the first fold,
``dphi/dlam = 0`` (a local maximum of ``phi2``), found by root-finding on the analytic slope. A
voltage-controlled ramp that reaches it snaps to the next stable state at the same voltage: the first
larger stretch where ``phi2`` climbs back to the EMI value, or none below the Gent lock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError
from ..kinematics import gent_lock_stretch
from ..mechanics import Mechanics
from ..roots import bounded_minimum, bracketed_root
from ..scene import Scene

# Neo-Hookean films have no lock: the curve is followed to this stretch at the most.
_STRETCH_CAP = 20.0
_LOCK_FRACTION = 0.999
# Without voltage_max_V, the curve is shown up to this multiple of the EMI voltage.
_EMI_VOLTAGE_SPAN = 2.0
# Bytes per curve point of a quasi-static job: ~190 in memory (the curve, its landmarks, the plots; measured
# at 1e6 and 3e6 points) and ~63 in curve.csv.
_BYTES_PER_POINT = 256


@dataclass
class Instability:
    """The electromechanical instability point (a fold of the voltage-stretch curve)."""

    voltage_V: float
    stretch: float
    nominal_field_V_per_m: float
    phi_nondim: float  # sqrt(eps/mu_a) phi / H
    thickness_stretch: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class Snap:
    """Where a voltage-controlled ramp lands after the EMI (``stretch`` None: no state below the lock)."""

    stretch: float | None
    voltage_V: float
    reason: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class QuasiStaticResult:
    """The equilibrium curve and its landmarks. Arrays are along the curve, ordered by stretch."""

    stretch: np.ndarray
    voltage_V: np.ndarray
    nominal_field_V_per_m: np.ndarray
    true_field_V_per_m: np.ndarray
    thickness_stretch: np.ndarray
    stable: np.ndarray  # dphi/dlam > 0: stable under voltage control
    rest_stretch: float
    lock_stretch: float
    emi: Instability | None
    snap: Snap | None
    blocking_voltage_V: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blocking_stress_Pa: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blocking_stretch: float = 1.0

    def scalars(self) -> dict:
        return {
            "rest_stretch": self.rest_stretch,
            "lock_stretch": None if math.isinf(self.lock_stretch) else self.lock_stretch,
            "emi": None if self.emi is None else self.emi.to_dict(),
            "snap": None if self.snap is None else self.snap.to_dict(),
            "max_voltage_on_curve_V": float(np.max(self.voltage_V)),
            "blocking_stretch": self.blocking_stretch,
        }


def blocking_stress(mech: Mechanics, voltage_V, stretch: float = 1.0):
    """Nominal Maxwell stress e(lam) phi**2 [Pa] on a film held at ``stretch``; at stretch 1 this is the
    blocking stress ``eps E**2`` of seed Eq. 3 (independent of the modulus)."""
    return mech.maxwell_coefficient(stretch) * np.asarray(voltage_V, dtype=float) ** 2


def _fold_points(mech: Mechanics, lam: np.ndarray) -> list[float]:
    """Stretches where d(phi**2)/dlam = 0, in increasing order.

    Sign changes of the slope on the grid are refined with :func:`dynsim.roots.bracketed_root`. A pair of folds closer together than the
    grid spacing (near the critical Jm) shows as a positive local minimum of the slope: each such minimum
    is refined, and if it dips below zero its two roots are found too.
    """
    f = mech.voltage_squared_slope
    slope = f(lam)
    brackets = [(lam[i], lam[i + 1]) for i in np.nonzero(slope[:-1] * slope[1:] < 0)[0]]
    minima = np.nonzero((slope[1:-1] < slope[:-2]) & (slope[1:-1] < slope[2:]) & (slope[1:-1] > 0))[0] + 1
    for i in minima:
        x, fx = bounded_minimum(f, lam[i - 1], lam[i + 1], xatol=1e-13)
        if fx < 0:
            brackets += [(lam[i - 1], x), (x, lam[i + 1])]
    return sorted(bracketed_root(f, a, b, xtol=1e-14, rtol=1e-13) for a, b in brackets)


def solve_quasistatic(scene: Scene) -> QuasiStaticResult:
    """Follow the relaxed equilibrium curve of ``scene`` from zero voltage to the lock (or a voltage cap).

    Parameters
    ----------
    scene : Scene
        Any scene; the drive, the viscous branches and the inertia do not enter relaxed equilibria.

    Returns
    -------
    QuasiStaticResult
        The curve (stretch, voltage [V], fields [V/m]), the EMI (or None when the curve is monotonic), the
        state a voltage ramp snaps to, and the blocking stress [Pa] against voltage at the clamp stretch.
    """
    a = scene.analysis
    if a.points * _BYTES_PER_POINT > a.memory_limit_bytes:
        raise SceneError("analysis.points", a.points,
                         f"at most {int(a.memory_limit_bytes // _BYTES_PER_POINT)} points within "
                         f"analysis.memory_limit_bytes = {a.memory_limit_bytes:.4g} (estimated "
                         f"{a.points * _BYTES_PER_POINT / 2**30:.3g} GiB: ~{_BYTES_PER_POINT} B per point for the "
                         f"curve, its plots and curve.csv); fewer points or raise analysis.memory_limit_bytes")
    mech = Mechanics.from_scene(scene)
    lam0 = mech.rest_stretch()
    lock = mech.lock_stretch
    if math.isinf(lock):
        lam = np.geomspace(lam0, _STRETCH_CAP * max(lam0, 1.0), a.points)
    else:
        # follow the curve until I1 - 3 reaches 99.9 % of Jm, densely near the lock where Gent stiffens
        lam_end = gent_lock_stretch(_LOCK_FRACTION * mech.Jm_a, mech.mode)
        u = np.linspace(0.0, 1.0, a.points)
        lam = lock - (lock - lam0) * ((lock - lam_end) / (lock - lam0)) ** u
    phi2 = mech.voltage_squared(lam)
    phi2[0] = 0.0
    phi2 = np.maximum(phi2, 0.0)

    # the EMI is the first local maximum of phi**2 (slope from + to -) along increasing stretch
    folds = _fold_points(mech, lam)
    maxima = [x for x in folds if mech.voltage_squared_slope(x * (1 - 1e-7)) > 0]
    emi = snap = None
    if maxima:
        lam_c = maxima[0]
        phi_c = math.sqrt(max(mech.voltage_squared(lam_c), 0.0))
        emi = Instability(
            voltage_V=phi_c, stretch=lam_c, nominal_field_V_per_m=phi_c / mech.H,
            phi_nondim=math.sqrt(mech.eps / mech.mu_a) * phi_c / mech.H,
            thickness_stretch=float(mech.mode.thickness_stretch(lam_c)),
        )
        after = [x for x in folds if x > lam_c]
        snap = _snap_target(mech, after[0] if after else lam_c, phi_c, lam)
    v_cap = a.voltage_max_V if a.voltage_max_V is not None else (_EMI_VOLTAGE_SPAN * emi.voltage_V if emi else None)
    if v_cap is not None:
        over = np.nonzero(np.sqrt(phi2) > v_cap * (1 + 1e-12))[0]
        if over.size:  # keep the curve up to the first point past the cap
            lam, phi2 = lam[: over[0]], phi2[: over[0]]
    phi = np.sqrt(phi2)
    lam3 = mech.mode.thickness_stretch(lam)
    v_block_max = v_cap or float(phi.max()) or 1.0
    lam_block = scene.load.stretch if scene.load.kind == "clamp" else 1.0
    v_block = np.linspace(0.0, v_block_max, 201)
    return QuasiStaticResult(
        stretch=lam, voltage_V=phi, nominal_field_V_per_m=phi / mech.H, true_field_V_per_m=phi / (mech.H * lam3),
        thickness_stretch=lam3, stable=mech.voltage_squared_slope(lam) > 0, rest_stretch=lam0, lock_stretch=lock,
        emi=emi, snap=snap, blocking_voltage_V=v_block, blocking_stress_Pa=blocking_stress(mech, v_block, lam_block),
        blocking_stretch=lam_block,
    )


def _snap_target(mech: Mechanics, lam_min: float, phi_c: float, grid: np.ndarray) -> Snap:
    """The first stable state at the fold voltage ``phi_c`` beyond ``lam_min``, the fold that follows the
    EMI (a local minimum of the voltage, below ``phi_c``)."""
    target = phi_c**2

    def g(x):
        return mech.voltage_squared(x) - target

    beyond = grid[grid > lam_min]
    up = np.nonzero(g(beyond) >= 0.0)[0]
    if up.size == 0 or g(lam_min) >= 0.0:
        where = "Gent lock" if math.isfinite(mech.lock_stretch) else f"stretch {grid[-1]:.3g} (neo-Hookean: no lock)"
        return Snap(stretch=None, voltage_V=phi_c,
                    reason=f"no stable state below the {where}: the film thins until it breaks down")
    j = up[0]
    lo = beyond[j - 1] if j > 0 else lam_min
    lam_s = bracketed_root(g, lo, beyond[j], xtol=1e-14, rtol=1e-13)
    return Snap(stretch=lam_s, voltage_V=phi_c, reason="snap-through to the stiffening branch")
