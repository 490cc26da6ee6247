"""The force balance of the film in nominal-stress form (MODEL.md section 4), shared by every analysis.

    (rho L0**2/kappa + M_eff) d2lam/dt2 + c_d dlam/dt = s_load + s_e - s_a - sum_k s_k - s_electrode

:class:`Mechanics` holds the scene's springs, loads and Maxwell-stress coefficient as functions of the
stretch, with their derivatives, so that the quasi-static curve, the dynamic membrane block and the
linearisation all use the same expressions. Stresses are nominal, per reference area ``W0 n H`` of the
loaded face; the power of a stress ``s`` is ``m V s dlam/dt`` with ``V = n H L0 W0`` (kinematics module).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import constitutive as con
from .errors import SceneError
from .kinematics import MODES, Mode, gent_lock_stretch
from .roots import bracketed_root
from .scene import Scene

EPS0 = 8.8541878128e-12  # vacuum permittivity [F/m]


@dataclass
class Mechanics:
    """Stretch-dependent stresses of one scene. Build with :meth:`from_scene`."""

    mode: Mode
    n: int  # layers
    H: float  # layer thickness [m]
    L0: float
    W0: float
    eps: float  # permittivity [F/m]
    mu_a: float
    Jm_a: float
    rho: float
    kappa: float
    c_d: float
    mu_p: float  # electrode modulus [Pa]
    t_p_total: float  # total electrode thickness (n + 1 electrode layers) [m]
    kappa_c: float  # partial-coverage capacitance factor
    s_dead: float  # nominal dead-load stress [Pa]
    sigma_true: float  # constant true lateral stress [Pa]
    k_spring: float  # spring stiffness [N/m]
    lam_spring: float  # spring rest stretch
    mass: float  # attached mass [kg]

    @classmethod
    def from_scene(cls, scene: Scene) -> "Mechanics":
        d, el, ed, ld, mb = scene.device, scene.elastomer, scene.electrodes, scene.load, scene.membrane
        mech = cls(
            mode=MODES[d.mode], n=d.layers, H=d.layer_thickness_m, L0=d.length_m, W0=d.width_m,
            eps=EPS0 * el.relative_permittivity, mu_a=el.shear_modulus_Pa, Jm_a=el.lock_Jm,
            rho=el.density_kg_per_m3, kappa=mb.kappa, c_d=mb.damping_Pa_s, mu_p=ed.shear_modulus_Pa,
            t_p_total=(d.layers + 1) * ed.thickness_m, kappa_c=ed.capacitance_factor,
            s_dead=ld.dead_load_N / (d.width_m * d.layer_thickness_m * d.layers), sigma_true=ld.true_stress_Pa,
            k_spring=ld.spring_N_per_m, lam_spring=1.0, mass=ld.mass_kg,
        )
        if ld.spring_rest_stretch is not None:
            mech.lam_spring = ld.spring_rest_stretch
        if ld.prestretch is not None:
            mech.lam_spring = ld.spring_rest_stretch or ld.prestretch
            lam_p = ld.prestretch
            # the dead load that holds the relaxed film at the prestretch with no voltage
            mech.s_dead = mech.elastic_stress(lam_p) - (mech.load_stress(lam_p) - mech.s_dead)
        return mech

    # -- geometry -----------------------------------------------------------------------------------------
    @property
    def volume(self) -> float:
        """Reference elastomer volume V = n H L0 W0 [m^3]."""
        return self.n * self.H * self.L0 * self.W0

    @property
    def face_area(self) -> float:
        """Reference area W0 n H of the loaded face [m^2]."""
        return self.W0 * self.n * self.H

    @property
    def lock_stretch(self) -> float:
        return gent_lock_stretch(self.Jm_a, self.mode)

    def capacitance(self, lam):
        """Total capacitance n kappa_c eps A0 c(lam) / H [F] of the film (MODEL.md section 1)."""
        return self.n * self.kappa_c * self.eps * self.L0 * self.W0 * self.mode.cap(lam) / self.H

    # -- stresses (MODEL.md section 4), each with d/dlam ---------------------------------------------------
    def elastic_stress(self, lam):
        """s_a + s_electrode [Pa]: equilibrium spring plus finite-thickness electrodes (seed Eq. 29)."""
        s = con.nominal_stress(self.mode, lam, self.mu_a, self.Jm_a)
        if self.mu_p > 0.0:
            s = s + (self.t_p_total / (self.n * self.H)) * con.nominal_stress(self.mode, lam, self.mu_p, math.inf)
        return s

    def elastic_stiffness(self, lam):
        k = con.nominal_stiffness(self.mode, lam, self.mu_a, self.Jm_a)
        if self.mu_p > 0.0:
            k = k + (self.t_p_total / (self.n * self.H)) * con.nominal_stiffness(self.mode, lam, self.mu_p, math.inf)
        return k

    def elastic_energy(self, lam):
        """Stored elastic energy of the elastomer's equilibrium spring and the electrodes [J]."""
        I1 = self.mode.I1(lam)
        U = self.volume * con.energy_density(I1, self.mu_a, self.Jm_a)
        if self.mu_p > 0.0:
            U = U + self.L0 * self.W0 * self.t_p_total * con.energy_density(I1, self.mu_p, math.inf)
        return U

    def load_stress(self, lam):
        """s_load [Pa] of the force-type loads: dead load, constant true stress on the whole section
        (elastomer plus electrodes, area ``W0 (nH + t_p) / lam``), and the spring."""
        s = self.s_dead + self.sigma_true * (1.0 + self.t_p_total / (self.n * self.H)) / lam
        if self.k_spring > 0.0:
            s = s - self.k_spring * self.L0 * (lam - self.lam_spring) / self.face_area
        return s

    def load_stiffness(self, lam):
        k = -self.sigma_true * (1.0 + self.t_p_total / (self.n * self.H)) / lam**2
        if self.k_spring > 0.0:
            k = k - self.k_spring * self.L0 / self.face_area
        return k

    def load_potential(self, lam):
        """Potential energy of the force-type loads, m V (-int s_load dlam) from lam = 1 [J]."""
        mV = self.mode.multiplicity * self.volume
        P = -self.s_dead * (lam - 1.0) - self.sigma_true * (1.0 + self.t_p_total / (self.n * self.H)) * np.log(lam)
        if self.k_spring > 0.0:
            P = P + 0.5 * self.k_spring * self.L0 * ((lam - self.lam_spring) ** 2 - (1 - self.lam_spring) ** 2) / self.face_area
        return mV * P

    def maxwell_coefficient(self, lam):
        """e(lam) [F/m^3] with s_e = e(lam) <phi**2>: ``kappa_c eps c'(lam) / (2 m H**2)`` (MODEL.md section 4).

        This is d/dlam of the co-energy (1/2) C(lam) phi**2 divided by m V; equibiaxial gives eps lam**3 / H**2.
        """
        return self.kappa_c * self.eps * self.mode.dcap(lam) / (2.0 * self.mode.multiplicity * self.H**2)

    def maxwell_coefficient_slope(self, lam):
        return self.kappa_c * self.eps * self.mode.d2cap(lam) / (2.0 * self.mode.multiplicity * self.H**2)

    # -- inertia ------------------------------------------------------------------------------------------
    @property
    def inertia(self) -> float:
        """Coefficient of d2lam/dt2 [kg/m]: rho L0**2/kappa plus the attached mass M L0 / (W0 n H)
        (the mass moves with the edge displacement L0 (lam - 1) in direction 1)."""
        return self.rho * self.L0**2 / self.kappa + self.mass * self.L0 / self.face_area

    def kinetic_energy(self, dlam):
        """(m/2) V (rho L0**2/kappa) dlam**2 for the film plus (1/2) M L0**2 dlam**2 for the mass [J]
        (in equibiaxial mode the mass is mirrored on the second pair of faces, like every load)."""
        return 0.5 * self.mode.multiplicity * self.volume * self.inertia * dlam**2

    # -- equilibria ---------------------------------------------------------------------------------------
    def net_stress(self, lam, phi2=0.0):
        """s_load + s_e - s_elastic [Pa] at the relaxed state (viscous branches carry no stress)."""
        return self.load_stress(lam) + self.maxwell_coefficient(lam) * phi2 - self.elastic_stress(lam)

    def voltage_squared(self, lam):
        """phi**2 [V^2] that holds the relaxed film in equilibrium at stretch lam (may be negative)."""
        return (self.elastic_stress(lam) - self.load_stress(lam)) / self.maxwell_coefficient(lam)

    def voltage_squared_slope(self, lam):
        num = self.elastic_stress(lam) - self.load_stress(lam)
        dnum = self.elastic_stiffness(lam) - self.load_stiffness(lam)
        e, de = self.maxwell_coefficient(lam), self.maxwell_coefficient_slope(lam)
        return (dnum * e - num * de) / e**2

    def rest_stretch(self) -> float:
        """The relaxed zero-voltage equilibrium stretch under the force-type loads."""
        f = self.net_stress
        if f(1.0) == 0.0:
            return 1.0
        lock = self.lock_stretch
        upward = f(1.0) > 0.0
        lam, step = 1.0, 1.0e-3
        for _ in range(20000):
            nxt = lam * (1.0 + step) if upward else lam / (1.0 + step)
            if upward and nxt >= lock:
                nxt = 0.5 * (lam + lock)
                if nxt - lam < 1e-12:
                    break
            if (f(nxt) > 0.0) != (f(lam) > 0.0):
                return bracketed_root(f, min(lam, nxt), max(lam, nxt), xtol=1e-14, rtol=1e-14)
            lam = nxt
            step = min(step * 1.2, 0.05)
            if lam > 1e3 or lam < 1e-3:
                break
        raise SceneError("load", f"net stress {f(1.0):.4g} Pa at stretch 1",
                         "loads that the film can carry at zero voltage below the Gent lock",
                         "no zero-voltage equilibrium exists: the load pulls the film past its lock or collapses it")
