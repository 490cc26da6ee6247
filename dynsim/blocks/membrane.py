"""The membrane block: stretch, its rate and the viscous stretches (MODEL.md sections 2-4).

States (offsets from the rest stretch ``lam0``, so the tolerances act on the swing):

    lam - lam0      differential with inertia or damping, else algebraic (quasi-static force balance)
    w = dlam/dt     only with inertia
    xi_k - lam0     one per Maxwell branch

Rows: ``dlam/dt = w``, ``(rho L0**2/kappa + M_eff) dw/dt = F - c_d w`` with the net force
``F = s_load + s_e - s_el - sum s_k``; without inertia ``c_d dlam/dt = F`` or ``0 = F / mu_a``; for a
prescribed stretch ``0 = lam_p(t) - lam``; ``dxi_k/dt`` the flow rule (constitutive module). The Maxwell
stress ``s_e = e(lam) <v**2>`` couples this block to every electrode segment: that is its dense row.
"""

from __future__ import annotations

import math

import numpy as np

from .. import constitutive as con
from ..mechanics import Mechanics


class MembraneBlock:
    """Owns the mechanical states, their rows, their Jacobian entries, events and energy terms."""

    name = "membrane"

    def __init__(self, mech: Mechanics, lam0: float, branches: list, inertia: bool, prescribed: bool,
                 prescribed_stretch=None):
        self.mech = mech
        self.lam0 = lam0
        self.branches = branches  # (mu_k, J_k, eta_k)
        self.K = len(branches)
        self.inertia = inertia
        self.damped = mech.c_d > 0.0
        self.prescribed = prescribed
        self.prescribed_stretch = prescribed_stretch  # t -> (lam_p, dlam_p/dt) arrays
        self.inertia_coefficient = mech.inertia  # [kg/m], constant: computed once for the residual

    # -- states ---------------------------------------------------------------------------------------
    def declare(self, lay) -> None:
        self.iL = lay.add("stretch_dev", "-", (self.inertia or self.damped) and not self.prescribed).start
        self.iW = lay.add("stretch_rate", "1/s", True).start if self.inertia else None
        self.sX = lay.add("viscous_stretch_dev", "-", True, self.K)

    def unpack(self, y):
        lam = float(y[self.iL]) + self.lam0
        w = float(y[self.iW]) if self.inertia else None
        xi = (y[self.sX] + self.lam0).tolist()
        return lam, w, xi

    # -- physics shared by rows, Jacobian and outputs (MODEL.md section 4) ---------------------------
    def stresses(self, lam: float, xi: list, mean_v2: float):
        """(s_load, s_e, s_el, [s_k]) [Pa] at a stretch, viscous stretches and <v**2>."""
        mech = self.mech
        s_e = mech.maxwell_coefficient(lam) * mean_v2
        s_el = mech.elastic_stress(lam)
        s_k = [con.branch_stress(mech.mode, lam, x, mu, J) for x, (mu, J, _) in zip(xi, self.branches)]
        s_load = 0.0 if self.prescribed else mech.load_stress(lam)
        return s_load, s_e, s_el, s_k

    def net_force(self, ctx) -> float:
        s_load, s_e, s_el, s_k = ctx.stresses
        return s_load + s_e - s_el - sum(s_k)

    def stretch_rate(self, t: float, ctx, voltage_rate: float | None = None):
        """dlam/dt [1/s]: a state (inertia), the damper's (F / c_d), the prescribed history's, or, for a
        quasi-static film whose voltage an ideal source holds and moves at ``voltage_rate`` [V/s], the rate
        that keeps the force balance ``F(lam, xi, v) = 0``:
        ``dlam/dt = -(sum_k dF/dxi_k dxi_k/dt + 2 e v dv/dt) / (dF/dlam at fixed v)``. Else None."""
        if self.prescribed:
            return self.prescribed_stretch(t)[1][0]
        if self.inertia:
            return ctx.w
        if self.damped:
            return self.net_force(ctx) / self.mech.c_d
        if voltage_rate is None:
            return None
        mech, lam, xi = self.mech, ctx.lam, ctx.xi
        dF_dlam_v, dF_dxi = self._slopes_at_fixed_voltage(lam, xi, ctx.mean_v2)
        xi_rate = [con.branch_flow_rate(mech.mode, lam, x, mu, J, eta) for x, (mu, J, eta) in zip(xi, self.branches)]
        v = math.sqrt(ctx.mean_v2)  # one segment: the film's voltage
        drive = float(np.dot(dF_dxi, xi_rate)) + 2.0 * mech.maxwell_coefficient(lam) * v * voltage_rate
        return -drive / dF_dlam_v

    def _slopes_at_fixed_voltage(self, lam: float, xi: list, mean_v2: float):
        """(dF/dlam at fixed segment voltages, dF/dxi_k) of the net force [Pa]."""
        mech = self.mech
        dF_dlam = (0.0 if self.prescribed else mech.load_stiffness(lam)) \
            + mech.maxwell_coefficient_slope(lam) * mean_v2 - mech.elastic_stiffness(lam)
        dF_dxi = np.zeros(self.K)
        for k, (mu, J, _) in enumerate(self.branches):
            lam_e = lam / xi[k]
            stiff = con.nominal_stiffness(mech.mode, lam_e, mu, J)
            dF_dlam -= stiff / xi[k] ** 2
            dF_dxi[k] = stiff * lam / xi[k] ** 3 + con.nominal_stress(mech.mode, lam_e, mu, J) / xi[k] ** 2
        return dF_dlam, dF_dxi

    def force_partials(self, lam: float, xi: list, el: dict, N: int):
        """(dF/dlam, dF/du_j, dF/dxi_k) of the net force [Pa], with the line's shared quantities ``el``."""
        v, a = el["v"], el["a"]
        dv_dlam = -v * el["dc"] / el["c"]  # at fixed charge
        e = self.mech.maxwell_coefficient(lam)
        dF_dlam_v, dF_dxi = self._slopes_at_fixed_voltage(lam, xi, float(np.dot(v, v)) / N)
        dF_dlam = dF_dlam_v + e * 2.0 * float(np.dot(v, dv_dlam)) / N
        dF_du = e * 2.0 * v * a / N
        return dF_dlam, dF_du, dF_dxi

    # -- rows -----------------------------------------------------------------------------------------
    def rhs(self, t: float, ctx, f: np.ndarray) -> None:
        mech, lam, w, xi = self.mech, ctx.lam, ctx.w, ctx.xi
        F = self.net_force(ctx)
        if self.prescribed:
            f[self.iL] = self.prescribed_stretch(t)[0][0] - lam
        elif self.inertia:
            f[self.iL] = w
            f[self.iW] = (F - mech.c_d * w) / self.inertia_coefficient
        elif self.damped:
            f[self.iL] = F / mech.c_d
        else:
            f[self.iL] = F / mech.mu_a  # algebraic: scaled force balance
        if self.K:
            f[self.sX] = [con.branch_flow_rate(mech.mode, lam, x, mu, J, eta) for x, (mu, J, eta) in zip(xi, self.branches)]

    # -- Jacobian -------------------------------------------------------------------------------------
    def pattern(self, U: list[int]) -> list[tuple[int, int]]:
        L, W = self.iL, self.iW
        X = list(range(self.sX.start, self.sX.stop))
        out = []
        if self.prescribed:
            out.append((L, L))
        elif self.inertia:
            out.append((L, W))
            out += [(W, c) for c in (L, W, *X, *U)]
        else:
            out += [(L, c) for c in (L, *X, *U)]
        for x in X:
            out += [(x, L), (x, x)]
        return out

    def bind(self, slot: dict, U: list[int]) -> None:
        """Index arrays of the entries filled vectorised (after the system built its slot map)."""
        F_row = self.iW if self.inertia else self.iL
        self._ix_F_U = np.array([slot.get((F_row, u), -1) for u in U], dtype=np.intp)
        self._slot = slot

    def jac(self, ctx, vals: np.ndarray, N: int) -> None:
        mech, slot, lam, xi = self.mech, self._slot, ctx.lam, ctx.xi
        L, W = self.iL, self.iW
        dF_dlam, dF_du, dF_dxi = self.force_partials(lam, xi, ctx.el, N)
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
        cdash = con.dashpot_factor(mech.mode)
        for k, (mu, J, eta) in enumerate(self.branches):
            x = self.sX.start + k
            lam_e = lam / xi[k]
            D = con.branch_driving(mech.mode, lam, xi[k], mu, J)
            I1e, dI1e = mech.mode.I1(lam_e), mech.mode.dI1(lam_e)
            dD = con.dW_dI1(I1e, mu, J) * dI1e + lam_e * (con.d2W_dI12(I1e, mu, J) * dI1e**2
                                                          + con.dW_dI1(I1e, mu, J) * mech.mode.d2I1(lam_e))
            vals[slot[x, L]] = dD / (cdash * eta)
            vals[slot[x, x]] = (D - lam_e * dD) / (cdash * eta)

    # -- events ---------------------------------------------------------------------------------------
    def events(self, pull_in_stretch: float | None, N: int, c0: float) -> list:
        """(name, direction, g(ctx)) of the membrane's physical events."""
        mech = self.mech
        out = []
        if math.isfinite(mech.Jm_a):
            # 1 % of the lock left: (1 - (I1 - 3)/Jm) falls to 0.01
            out.append(("gent_lock", -1, lambda ctx: 1.0 - (mech.mode.I1(ctx.lam) - 3.0) / mech.Jm_a - 0.01))
        if pull_in_stretch is not None and not self.prescribed:
            v2_fold = max(mech.voltage_squared(pull_in_stretch), 1.0)

            def pull_in(ctx):
                # past the quasi-static fold with more voltage than any relaxed equilibrium there can hold
                mean_v2 = float(np.dot(ctx.u, ctx.u)) * (c0 / mech.mode.cap(ctx.lam)) ** 2 / N
                return min(ctx.lam - pull_in_stretch, (mean_v2 - mech.voltage_squared(ctx.lam)) / v2_fold)

            out.append(("pull_in", 1, pull_in))
        return out

    # -- energy terms (MODEL.md section 9) ------------------------------------------------------------
    def powers(self, t: float, ctx) -> dict:
        """Dissipation and work rates [W]: viscous, damping, work of the film on a prescribing clamp."""
        mech, lam, w, xi = self.mech, ctx.lam, ctx.w, ctx.xi
        mV = mech.mode.multiplicity * mech.volume
        s_load, s_e, s_el, s_k = ctx.stresses
        c = con.dashpot_factor(mech.mode)
        p = {"D_viscous": 0.0, "D_damping": 0.0, "W_prescribed": 0.0}
        for k, (mu, J, eta) in enumerate(self.branches):
            d = con.branch_flow_rate(mech.mode, lam, xi[k], mu, J, eta) / xi[k]
            p["D_viscous"] += mech.volume * c * eta * d * d
        if self.inertia and mech.c_d > 0:
            p["D_damping"] = mV * mech.c_d * w * w
        elif self.damped and not self.prescribed:
            F = self.net_force(ctx)
            p["D_damping"] = mV * F * F / mech.c_d
        if self.prescribed:
            s_presc = s_el + sum(s_k) - s_e  # stress the clamp exerts on the film
            p["W_prescribed"] = -mV * s_presc * self.prescribed_stretch(t)[1][0]
        return p

    def elastic_energy(self, lam, xi: list):
        """Springs and electrodes, branches at their elastic stretch lam / xi_k [J] (floats or arrays)."""
        mech = self.mech
        U = mech.elastic_energy(lam)
        for k, (mu, J, _) in enumerate(self.branches):
            U = U + mech.volume * con.energy_density(mech.mode.I1(lam / xi[k]), mu, J)
        return U

    # -- SPICE (docs/spice.md) ------------------------------------------------------------------------
    def spice(self, net, lam, mean_v2, mech, branches, lam0, lam_t=None, lam_s=None) -> None:
        """Write the force balance and the branches into ``net`` (:class:`dynsim.spice.netlist.Netlist`) as
        an analog computer in units of mu_a. ``mech`` is the mechanics with symbolic parameters whose stresses
        print as ``.func`` s; ``branches`` the symbolic ``(mu_k, J_k, tau_k)``; ``lam``, ``lam0`` and
        ``mean_v2`` symbols. The laws are the residual's (constitutive module, :class:`Mechanics`); the net
        force is :meth:`net_force`."""
        from ..spice.expr import Sym, num

        xis = [lam0 + Sym(f"v(xi{k})") for k in range(self.K)]
        laws, s_k, flows = {}, [], []
        for k, (mu, J, tau) in enumerate(branches):
            gent = isinstance(J, Sym) or math.isfinite(J)
            if gent not in laws:  # one definition for all branches of a kind
                laws[gent] = _spice_branch_laws(net, mech.mode, gent)
            stress, flow = laws[gent]
            lock = (J,) if gent else ()
            s_k.append(stress(lam, xis[k], mu, *lock))
            flows.append(flow(lam, xis[k], mu, *lock, tau))
        s_e = mech.maxwell_coefficient(lam) * mean_v2
        s_el = mech.elastic_stress(lam)
        s_branches = sum(s_k, 0.0)
        face = net.param("face", mech.face_area, "loaded face W0 layers H [m^2]")
        if self.prescribed:
            net.comment("prescribed stretch: lam0+v(x) follows the source; v(react) is the clamp force [N]")
            if len(lam_t) > 1:  # a history: numbers (offsets from its start, self.lam0)
                pts = " ".join(f"{num(t)} {num(v - self.lam0)}" for t, v in zip(lam_t, lam_s))
                net.element("Vx x 0", f"DC 0 PWL({pts})")
            else:
                net.element("Vx x 0 DC 0")
            net.element("Breact react 0", f"v={(s_el + s_branches - s_e) * face}")
        else:
            F = mech.load_stress(lam) + s_e - s_el - s_branches  # net_force
            F_scaled = (F + Sym("v(force)") / face) / mech.mu_a
            net.comment("force balance in units of mu (MODEL.md 4): node x = stretch - lam0")
            if self.inertia:
                inertia = net.param("minert", mech.inertia, "inertia coefficient rho L0^2/kappa + mass L0/face [kg/m]")
                net.element("Cw w 0", f"{{{inertia / mech.mu_a}}}")
                net.element("Gd w 0 w 0", f"{{{mech.c_d / mech.mu_a}}}")
                net.element("BF 0 w", f"i={F_scaled}")
                net.element("Cx x 0 1")
                net.element("Bx 0 x i=v(w)")
            else:
                if self.damped:
                    net.element("Cx x 0", f"{{{mech.c_d / mech.mu_a}}}")
                net.element("BF 0 x", f"i={F_scaled}")
            net.element("Rleak x 0", LEAK_OHM)
        for k, flow in enumerate(flows):
            net.comment(f"viscous branch {k + 1}: node xi{k} = xi_{k + 1} - lam0, its flow rule (MODEL.md 3)")
            net.element(f"Cxi{k} xi{k} 0 1")
            net.element(f"Bxi{k} 0 xi{k}", f"i={flow}")


def _spice_branch_laws(net, mode, gent: bool):
    """The branch stress and flow rule (constitutive module) as ``.func`` s of the stretch l, the viscous
    stretch z, the modulus g, the Gent lock jl (Gent branches only) and the relaxation time tc."""
    if gent:
        stress = net.func("sbrg", ("l", "z", "g", "jl"), lambda l, z, g, jl: con.branch_stress(mode, l, z, g, jl),
                          "Maxwell branch stress [Pa]: stretch l, viscous stretch z, modulus g, Gent lock jl")
        flow = net.func("flowg", ("l", "z", "g", "jl", "tc"),
                        lambda l, z, g, jl, tc: con.branch_flow_rate(mode, l, z, g, jl, g * tc),
                        "its flow rule dz/dt [1/s], relaxation time tc")
    else:
        stress = net.func("sbr", ("l", "z", "g"), lambda l, z, g: con.branch_stress(mode, l, z, g, math.inf),
                          "Maxwell branch stress [Pa]: stretch l, viscous stretch z, modulus g (neo-Hookean)")
        flow = net.func("flow", ("l", "z", "g", "tc"),
                        lambda l, z, g, tc: con.branch_flow_rate(mode, l, z, g, math.inf, g * tc),
                        "its flow rule dz/dt [1/s], relaxation time tc")
    return stress, flow


LEAK_OHM = 1e12  # on the SPICE stretch node: a unique .op, with a 1e12 s time constant
