"""A hand-written model of the benchmark actuators on scikit-sundae: the thing a capable user writes in a day
instead of using dynsim (issue 12, targets). Written from MODEL.md (sections 2-6) and dynsim's documented
conventions (docs/model.md A, C, G: the line's first half link, the percolation law's reference state, the
prestretch load; the VHB preset's Gent lock from its note); it imports nothing from dynsim. The terminal current
is the rate of the film's charge from IDA's derivative rows (:func:`current`).

The film: equibiaxial, one layer, square (``L0 = W0``), a Gent equilibrium spring, ``K`` neo-Hookean Maxwell
branches, inertia ``rho L0**2 / 12``, a dead load that holds the prestretch ``lam0`` at rest. The electrode: an
``N``-segment RC line, segment centres at ``(j - 1/2) L / N`` (first link ``R / 2N``, the others ``R / N``),
end-to-end resistance ``R = 2 R_sq(lam)`` (top and bottom electrodes in series; ``L0 lam1 / (W0 lam2) = 1``),
``R_sq`` constant or the percolation law ``R_sq0 ((D - 1) / (D / a - 1))**t`` with the area stretch
``a = (lam / lam0)**2`` (no memory). Drive: ``v_s = bias + amp sin(2 pi f t)`` behind ``R_s``.

States ``y = [lam, dlam/dt, xi_1..xi_K, u_1..u_N]`` with ``u_j = q_j / C0`` [V] (the segment charge over the
rest capacitance ``C0 = eps A0 lam0**4 / (H N)``), so the segment voltage is ``v_j = u_j (lam0 / lam)**4``.
Residual ``F(t, y, y') = y' - f(y)`` (the velocity row times the inertia coefficient), with its analytic
Jacobian ``dF/dy + cj dF/dy'``, both numba ``@njit`` functions called from the Python callbacks scikit-sundae
requires. Dense Newton matrix, or band with half-bandwidth ``K + 2`` (the first segment's row sees the stretch;
the stretch's coupling to the other segments falls outside the band and IDA's Newton iteration does without).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

EPS0 = 8.8541878128e-12  # F/m

# parameter vector slots
(P_MU, P_JM, P_M, P_SLOAD, P_E, P_LAM0, P_C0, P_RS, P_RSQ, P_D, P_T, P_PERC, P_BIAS, P_AMP, P_OMEGA, P_N, P_K,
 P_BR) = range(18)


@dataclass
class Actuator:
    """Plain parameters (SI) of the equibiaxial film, its line and its drive."""

    N: int
    t_end: float
    H: float = 1e-3                      # layer thickness [m]
    L0: float = 0.02                     # side of the square electrode [m]
    mu: float = 15.36e3                  # equilibrium shear modulus [Pa]
    Jm: float = 104.6                    # Gent lock
    eps_r: float = 4.8
    rho: float = 1000.0                  # [kg/m^3]
    branches: list = field(default_factory=list)   # (mu_k [Pa], tau_k [s]), neo-Hookean springs
    lam0: float = 1.5                    # prestretch
    R_sq: float = 1e6                    # sheet resistance of one electrode at rest [ohm/sq]
    percolation: bool = True
    D: float = 3.0                       # density over critical density at rest
    t_exp: float = 1.8                   # percolation exponent
    bias: float = 1500.0                 # [V]
    amp: float = 1000.0                  # [V]
    f: float = 200.0                     # [Hz]
    R_s: float = 1e3                     # source series resistance [ohm]

    @property
    def K(self) -> int:
        return len(self.branches)

    @property
    def n(self) -> int:
        return 2 + self.K + self.N

    @property
    def C0(self) -> float:
        """Rest capacitance of one segment [F]."""
        return EPS0 * self.eps_r * self.L0**2 * self.lam0**4 / (self.H * self.N)

    def params(self) -> np.ndarray:
        lam = self.lam0
        s_a = self.mu * (lam - lam**-5) / (1.0 - (2 * lam**2 + lam**-4 - 3.0) / self.Jm)
        p = np.zeros(P_BR + 2 * self.K)
        p[P_MU], p[P_JM], p[P_M], p[P_SLOAD] = self.mu, self.Jm, self.rho * self.L0**2 / 12.0, s_a
        p[P_E], p[P_LAM0], p[P_C0], p[P_RS] = EPS0 * self.eps_r / self.H**2, self.lam0, self.C0, self.R_s
        p[P_RSQ], p[P_D], p[P_T], p[P_PERC] = self.R_sq, self.D, self.t_exp, float(self.percolation)
        p[P_BIAS], p[P_AMP], p[P_OMEGA] = self.bias, self.amp, 2 * np.pi * self.f
        p[P_N], p[P_K] = self.N, self.K
        for k, (mu_k, tau_k) in enumerate(self.branches):
            p[P_BR + 2 * k], p[P_BR + 2 * k + 1] = mu_k, mu_k * tau_k  # modulus, viscosity
        return p

    def start(self) -> tuple[np.ndarray, np.ndarray]:
        """Rest (relaxed, uncharged, still) and its consistent derivative: only the first segment charges."""
        y = np.zeros(self.n)
        y[0] = self.lam0
        y[2:2 + self.K] = self.lam0
        yp = np.zeros(self.n)
        yp[2 + self.K] = self.bias / (self.R_s + 2 * self.R_sq / (2 * self.N)) / self.C0
        return y, yp


def reference_actuator(N: int) -> Actuator:
    """benchmarks/reference.py's scene: Gent film, one branch, percolation line, 1500 V + 1000 V at 200 Hz."""
    return Actuator(N=N, t_end=0.05, branches=[(26.06e3, 0.6074)])


def vhb_sine_actuator(N: int) -> Actuator:
    """dynsim's builtin vhb_sine: VHB 4910 after Wang et al. 2016 (three neo-Hookean branches; the equilibrium
    spring's Arruda-Boyce locking stretch 5.99 as the Gent lock 3 (5.99**2 - 1)), prestretch 3, carbon grease
    (10 kOhm/sq, constant), 2 kV + 1.5 kV at 50 Hz behind 100 kOhm, 0.2 s."""
    return Actuator(N=N, t_end=0.2, branches=[(26.06e3, 0.6074), (26.53e3, 6.56), (10.83e3, 61.25)],
                    Jm=3.0 * (5.99**2 - 1.0),  # Arruda-Boyce locking stretch 5.99 as a Gent lock (MODEL.md 3)
                    lam0=3.0, R_sq=1e4, percolation=False, bias=2000.0, amp=1500.0, f=50.0, R_s=1e5)


ACTUATORS = {"reference": reference_actuator, "vhb_sine": vhb_sine_actuator}


@njit(cache=True)
def _line(lam, p):
    """(R [ohm], dR/dlam) of the whole line."""
    R = 2.0 * p[P_RSQ]
    if p[P_PERC] == 0.0:
        return R, 0.0
    D, t, l0 = p[P_D], p[P_T], p[P_LAM0]
    X = D * l0 * l0 / (lam * lam) - 1.0
    R = R * ((D - 1.0) / X) ** t
    return R, R * t * 2.0 * D * l0 * l0 / (lam**3 * X)


@njit(cache=True)
def residual(t, y, yp, res, p):
    N, K = int(p[P_N]), int(p[P_K])
    lam, w = y[0], y[1]
    a = (p[P_LAM0] / lam) ** 4  # v_j = a u_j
    g = 1.0 - (2.0 * lam * lam + lam**-4 - 3.0) / p[P_JM]
    stress = p[P_SLOAD] - p[P_MU] * (lam - lam**-5) / g
    res[0] = yp[0] - w
    for k in range(K):
        xi, mu_k, eta = y[2 + k], p[P_BR + 2 * k], p[P_BR + 2 * k + 1]
        stress -= mu_k * (lam / (xi * xi) - xi**4 / lam**5)
        res[2 + k] = yp[2 + k] - mu_k / (6.0 * eta) * (lam * lam / xi - xi**5 / lam**4)
    R, _ = _line(lam, p)
    G = N / R
    vs = p[P_BIAS] + p[P_AMP] * np.sin(p[P_OMEGA] * t)
    o, C0 = 2 + K, p[P_C0]
    I = (vs - a * y[o]) / (p[P_RS] + 0.5 * R / N)  # into segment 1
    u2 = 0.0
    for j in range(N):
        u = y[o + j]
        u2 += u * u
        I_next = a * (u - y[o + j + 1]) * G if j + 1 < N else 0.0
        res[o + j] = yp[o + j] - (I - I_next) / C0
        I = I_next
    stress += p[P_E] * lam**3 * a * a * u2 / N
    res[1] = p[P_M] * yp[1] - stress


@njit(cache=True)
def jacobian(t, y, yp, cj, J, p, band):
    """``J = dF/dy + cj dF/dy'`` into the (n, n) array ``J``; ``band`` >= 0: only the band is cleared (the
    solver reads nothing else), -1: all of it."""
    N, K = int(p[P_N]), int(p[P_K])
    n = 2 + K + N
    if band < 0:
        J[:, :] = 0.0
    else:
        for i in range(n):
            for j in range(max(0, i - band), min(n, i + band + 1)):
                J[i, j] = 0.0
    lam = y[0]
    a = (p[P_LAM0] / lam) ** 4
    da = -4.0 * a / lam
    Jm, mu = p[P_JM], p[P_MU]
    f = lam - lam**-5
    g = 1.0 - (2.0 * lam * lam + lam**-4 - 3.0) / Jm
    dsa = mu * ((1.0 + 5.0 * lam**-6) * g + f * (4.0 * lam - 4.0 * lam**-5) / Jm) / (g * g)
    J[0, 0] = cj
    J[0, 1] = -1.0
    J[1, 1] = cj * p[P_M]
    d_stress = -dsa
    for k in range(K):
        xi, mu_k, eta = y[2 + k], p[P_BR + 2 * k], p[P_BR + 2 * k + 1]
        d_stress -= mu_k * (1.0 / (xi * xi) + 5.0 * xi**4 / lam**6)
        J[1, 2 + k] = mu_k * (-2.0 * lam / xi**3 - 4.0 * xi**3 / lam**5)  # -(d stress / d xi)
        c = mu_k / (6.0 * eta)
        J[2 + k, 0] = -c * (2.0 * lam / xi + 4.0 * xi**5 / lam**5)
        J[2 + k, 2 + k] = cj + c * (lam * lam / (xi * xi) + 5.0 * xi**4 / lam**4)
    o, C0, e = 2 + K, p[P_C0], p[P_E]
    R, dR = _line(lam, p)
    G, dG = N / R, -N * dR / (R * R)
    vs = p[P_BIAS] + p[P_AMP] * np.sin(p[P_OMEGA] * t)
    Rin = p[P_RS] + 0.5 * R / N
    u1 = y[o]
    dI_du_self = -a / Rin                      # dI_1/du_1
    dI_dlam = -da * u1 / Rin - (vs - a * u1) / (Rin * Rin) * 0.5 * dR / N
    u2 = 0.0
    for j in range(N):
        u = y[o + j]
        u2 += u * u
        J[1, o + j] = -e * lam**3 * a * a * 2.0 * u / N
        J[o + j, o + j] = cj - dI_du_self / C0
        if j + 1 < N:
            un = y[o + j + 1]
            # I_next = a G (u - un)
            J[o + j, o + j] += a * G / C0
            J[o + j, o + j + 1] = -a * G / C0
            J[o + j + 1, o + j] = -a * G / C0    # d I_next / d u_j, in the next row with sign +
            dIn = (da * G + a * dG) * (u - un)
        else:
            dIn = 0.0
        J[o + j, 0] = -(dI_dlam - dIn) / C0
        dI_du_self = -a * G
        dI_dlam = dIn
    d_stress += -5.0 * e * lam**2 * a * a * u2 / N  # d/dlam of e lam0**8 lam**-5 mean(u**2)
    J[1, 0] = -d_stress


def current(act: Actuator, Yp: np.ndarray) -> np.ndarray:
    """Terminal current [A]: the rate of change of the film's charge, ``C0 sum_j du_j/dt``, from IDA's
    derivative rows ``Yp`` (more accurate than the feed drop over its resistance, a small difference of two
    large voltages)."""
    return act.C0 * Yp[:, 2 + act.K:].sum(axis=1)


def solver(act: Actuator, rtol: float, linsolver: str = "dense", stretch_scale: float = 1.0):
    """A scikit-sundae IDA for ``act`` at ``rtol``. atol: ``rtol`` times each state's scale: the stretch's
    ``stretch_scale`` (default 1: the stretch itself is of order 1; smaller where its swing is small), its rate
    at the drive frequency, the viscous stretches, the drive's peak voltage."""
    from sksundae.ida import IDA

    p = act.params()
    K = act.K
    band = K + 2 if linsolver == "band" else -1
    scale = np.empty(act.n)
    scale[0], scale[1] = stretch_scale, stretch_scale * 2 * np.pi * act.f
    scale[2:2 + K] = stretch_scale
    scale[2 + K:] = abs(act.bias) + abs(act.amp)

    def resfn(t, y, yp, res):
        residual(t, y, yp, res, p)

    def jacfn(t, y, yp, res, cj, JJ):
        jacobian(t, y, yp, cj, JJ, p, band)

    opts = dict(rtol=rtol, atol=rtol * scale, jacfn=jacfn, max_num_steps=100000, linsolver=linsolver)
    if linsolver == "band":
        opts.update(lband=band, uband=band)
    return IDA(resfn, **opts)


def run(act: Actuator, rtol: float, times: np.ndarray, linsolver: str = "dense", stretch_scale: float = 1.0):
    """(t, stretch, current [A], stats) at ``times``."""
    y0, yp0 = act.start()
    sol = solver(act, rtol, linsolver, stretch_scale).solve(times, y0, yp0)
    if not sol.success:
        raise RuntimeError(f"hand-written model at rtol {rtol:g}: {sol.message}")
    return sol.t, sol.y[:, 0], current(act, sol.yp), {"residuals": int(sol.nfev), "jacobians": int(sol.njev)}
