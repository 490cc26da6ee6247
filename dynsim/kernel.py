"""The compiled rows and Jacobian of the assembled DAE: the hot path of every transient.

IDA calls the residual 10^3-10^4 times per run. The blocks (:mod:`dynsim.blocks`) state the equations
readably, evaluate them on symbols for the SPICE export and compute the outputs, but one evaluation through
them costs ~18 us of Python at N = 64; this module evaluates the same rows (MODEL.md sections 2-7 and 9:
membrane, electrode line, drive port, ledger rates) and the same Jacobian entries in one compiled call of
~1-2 us. ``tests/test_kernel.py`` checks kernel against blocks, row by row and entry by entry, in a matrix
of configurations that exercises every row and option of the blocks; the blocks stay the specification.

Everything scene-dependent is packed once into a float array ``P`` (indices below), the branches into a
``(K, 3)`` array of ``(mu_k, J_k, eta_k)`` and the Jacobian slots into an int array. What depends on time in
Python (the drive waveform and, for an ideal source's ledger, its rate; a prescribed stretch history) and
the electrode's remembered maximum stretch are passed per call as scalars.

The kernel has one compiled function per block, mirroring :mod:`dynsim.blocks`: the port current, the
line's rows and entries, the membrane's, and the ledger rates; ``rows`` and ``jacobian`` assemble them. A
new block (a switching drive with states of its own) adds its functions here, its flag in ``P`` and its
configurations to ``tests/test_kernel.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- indices into P ---------------------------------------------------------------------------------------
(M_MULT, LAM0, C0_FACTOR, C0_SEG, N_SEG, I_L, I_W, I_X, I_Q, K_BR,
 MU_A, JM_A, TP_RATIO, MU_P, S_DEAD, SIGMA_TRUE, K_SPRING_L0_FACE, LAM_SPRING,
 E_COEF, INERTIA, C_D, PRESCRIBED, HAS_INERTIA, DAMPED,
 LAW_PERC, R_SQ0, D_RATIO, T_EXP, MEMORY, AREA_DEP, K_LINE, SHARE0,
 R_S, I_LIM, LEDGER, VOLUME, IDEAL,
 PORT_EXT, I_PORT, I_TAB, I_RET, PORT_SLOT, I_BDQ) = range(43)
N_PARAMS = 43
# After the N_PARAMS scalars, two per-segment arrays (soft breakdown, MODEL.md section 8; dynsim.breakdown):
# P[N_PARAMS + j] the conductance [S] of a channel across segment j (0: none), P[N_PARAMS + N + j] the
# segment's active area fraction w_j (1: no electrode cleared). Segment j's capacitance is w_j C0 c/c0, its
# voltage v_j = u_j a / w_j, its weight in the Maxwell stress w_j. I_BDQ: the first of the channels' energy
# and charge quadratures (N each, after the ledger), or -1.
# PORT_EXT: the actuator is a port of a drive circuit (dynsim.circuit): its current i0 = y[I_PORT] is an unknown,
# its row ``v(tab) - v(ret) - v1 - r1 i0`` [V] is the line's (docs/circuits.md section 7); I_TAB, I_RET are the
# node voltages' indices (-1: ground) and PORT_SLOT the first of the port row's six Jacobian slots

# -- indices into the Jacobian slot array (-1: entry absent in this configuration) -------------------------
(S_L_W, S_W_L, S_W_W, S_L_L) = range(4)
# then K entries each: F row / x_k column, x_k row / L column, x_k row / x_k column; then the vectors of
# :func:`_slot_offsets` (the order :func:`pack` concatenates them in)


def pack(system) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P, branches, slots) of a :class:`~dynsim.system.DeaSystem` (plain arrays: they pickle). A slot of -1
    marks an entry that the configuration does not have; the kernel never writes those."""
    mech, sheet, line, port, mb = system.mech, system.sheet, system.line, system.port, system.membrane
    m = mech.mode.multiplicity
    P = np.zeros(N_PARAMS + 2 * system.N)
    P[N_PARAMS + system.N:] = 1.0  # every segment fully electroded
    P[M_MULT] = m
    P[LAM0], P[C0_FACTOR], P[C0_SEG], P[N_SEG] = system.lam0, system.c0, system.C0, system.N
    P[I_L] = system.iL
    P[I_W] = -1 if system.iW is None else system.iW
    P[I_X], P[K_BR] = system.sX.start, system.K
    P[I_Q] = system.sQ.start if system.ledger else -1
    P[MU_A], P[JM_A] = mech.mu_a, mech.Jm_a
    P[TP_RATIO], P[MU_P] = mech.t_p_total / (mech.n * mech.H), mech.mu_p
    P[S_DEAD], P[SIGMA_TRUE] = mech.s_dead, mech.sigma_true
    P[K_SPRING_L0_FACE], P[LAM_SPRING] = mech.k_spring * mech.L0 / mech.face_area, mech.lam_spring
    P[E_COEF] = mech.kappa_c * mech.eps / (2.0 * m * mech.H**2)  # e(lam) = E_COEF c'(lam)
    P[INERTIA], P[C_D] = mech.inertia, mech.c_d
    P[PRESCRIBED], P[HAS_INERTIA], P[DAMPED] = mb.prescribed, mb.inertia, mb.damped
    P[LAW_PERC] = sheet.law == "percolation" and sheet.R_sq0 > 0.0
    P[R_SQ0], P[D_RATIO], P[T_EXP], P[MEMORY] = sheet.R_sq0, sheet.D, sheet.t, sheet.memory
    P[AREA_DEP] = mech.mode.area_stretch(sheet.lam_dep)
    P[K_LINE] = 2.0 * line.L0 / (line.W0 * line.n)
    P[SHARE0] = line.share[0]
    P[R_S], P[I_LIM] = port.R_s, port.I_lim or 0.0
    # 0: no ledger; 1: the ledger; 2: the ledger with the quadrature Q_dvs of the source energy by parts
    P[LEDGER], P[VOLUME] = (2.0 if system.q_dvs_row else 1.0) if system.ledger else 0.0, mech.volume
    P[IDEAL] = port.ideal
    ext = getattr(system, "circuit", None) is not None
    P[PORT_EXT] = ext
    P[I_PORT], P[I_TAB], P[I_RET] = system.port_indices if ext else (-1, -1, -1)
    bd = getattr(system, "sB", None)
    P[I_BDQ] = bd.start if bd is not None and bd.stop > bd.start else -1
    branches = np.array(system.branches, dtype=float).reshape(system.K, 3)

    slot = system._slot
    L, W, F = system.iL, system.iW, (system.iW if mb.inertia else system.iL)
    X = range(system.sX.start, system.sX.stop)
    scalar = [slot.get((L, W), -1), slot.get((W, L), -1), slot.get((W, W), -1), slot.get((L, L), -1)]
    scalar += [slot.get((F, x), -1) for x in X] + [slot[(x, L)] for x in X] + [slot[(x, x)] for x in X]
    el = system.electrode
    slots = np.concatenate([np.array(scalar, dtype=np.int64), mb._ix_F_U.astype(np.int64),
                            el._ix_U_L.astype(np.int64), el._ix_U_U.astype(np.int64),
                            el._ix_U_lo.astype(np.int64), el._ix_U_up.astype(np.int64)])
    if ext:  # the port row's slots: f[0] / i0, f[port] / u_1, / lam, / i0, / v(tab), / v(ret)
        P[PORT_SLOT] = len(slots)
        slots = np.concatenate([slots, np.array(system.port_slots, dtype=np.int64)])
    return P, branches, slots


@njit(cache=True, inline="always")
def _slot_offsets(K, N):
    """Start of each slot group in S: F row / x_k, x_k / L, x_k / x_k (K each), F row / u_j, u_j / L, u_j / u_j
    (N each), u_j / u_j-1, u_j / u_j+1 (N - 1 each)."""
    s_FX, s_XL, s_XX = 4, 4 + K, 4 + 2 * K
    s_FU = 4 + 3 * K
    return s_FX, s_XL, s_XX, s_FU, s_FU + N, s_FU + 2 * N, s_FU + 3 * N, s_FU + 4 * N - 1


# -- mode kinematics (dynsim.kinematics) and Gent springs (dynsim.constitutive) ----------------------------
@njit(cache=True, inline="always")
def _I1(m, lam):
    return 2.0 * lam * lam + lam**-4 if m == 2 else lam * lam + 1.0 + lam**-2


@njit(cache=True, inline="always")
def _dI1(m, lam):
    return 4.0 * lam - 4.0 * lam**-5 if m == 2 else 2.0 * lam - 2.0 * lam**-3


@njit(cache=True, inline="always")
def _d2I1(m, lam):
    return 4.0 + 20.0 * lam**-6 if m == 2 else 2.0 + 6.0 * lam**-4


@njit(cache=True, inline="always")
def _cap(m, lam):
    return lam**4 if m == 2 else lam * lam


@njit(cache=True, inline="always")
def _dcap(m, lam):
    return 4.0 * lam**3 if m == 2 else 2.0 * lam


@njit(cache=True, inline="always")
def _d2cap(m, lam):
    return 12.0 * lam * lam if m == 2 else 2.0


@njit(cache=True, inline="always")
def _dW(I1, mu, Jm):
    return 0.5 * mu / (1.0 - (I1 - 3.0) / Jm)  # Jm = inf: neo-Hookean


@njit(cache=True, inline="always")
def _d2W(I1, mu, Jm):
    g = 1.0 - (I1 - 3.0) / Jm
    return 0.5 * mu / (Jm * g * g)


@njit(cache=True, inline="always")
def _stress(m, lam, mu, Jm):
    """Nominal stress (1/m) dW/dlam [Pa] (MODEL.md section 2)."""
    return _dW(_I1(m, lam), mu, Jm) * _dI1(m, lam) / m


@njit(cache=True, inline="always")
def _stiffness(m, lam, mu, Jm):
    I1, d = _I1(m, lam), _dI1(m, lam)
    return (_d2W(I1, mu, Jm) * d * d + _dW(I1, mu, Jm) * _d2I1(m, lam)) / m


@njit(cache=True, inline="always")
def _sheet(P, lam, lam_max):
    """(R_sq, dR_sq/dlam) of the percolation law with memory (MODEL.md section 5), or the constant law."""
    if P[LAW_PERC] == 0.0:
        return P[R_SQ0], 0.0
    m, D = P[M_MULT], P[D_RATIO]
    A_rel = (lam * lam if m == 2 else lam) / P[AREA_DEP]
    dA_rel = (2.0 * lam if m == 2 else 1.0) / P[AREA_DEP]
    X = D / A_rel
    dX = -D * dA_rel / (A_rel * A_rel)
    if P[MEMORY] != 0.0 and lam < lam_max:
        X -= lam_max / lam
        dX += lam_max / (lam * lam)
    else:
        X -= 1.0
    X = max(X, 1e-12 * (D - 1.0))  # past the threshold only within a Newton iterate: keep R finite
    R = P[R_SQ0] * ((D - 1.0) / X) ** P[T_EXP]
    return R, -P[T_EXP] * R * dX / X


# -- the drive port (blocks.drive.SourcePort) -----------------------------------------------------------
@njit(cache=True, inline="always")
def _port_current(P, vs, v1, r1):
    """(i0, di0/dv1, di0/dr1) into the first segment through R_s + r1, with the smooth current limit."""
    R = P[R_S] + r1
    i_lin = (vs - v1) / R
    di_dv, di_dr = -1.0 / R, -i_lin / R
    if P[I_LIM] <= 0.0:
        return i_lin, di_dv, di_dr
    root = math.sqrt(1.0 + (i_lin / P[I_LIM]) ** 2)
    g = 1.0 / root**3  # d i0 / d i_lin
    return i_lin / root, g * di_dv, g * di_dr


# -- the electrode line (blocks.electrode.ElectrodeLineBlock) -------------------------------------------
@njit(cache=True, inline="always")
def _line_resistance(P, lam, lam_max):
    """(R_line, dR_line/dlam) [ohm]: both electrodes, layers in parallel (section 6)."""
    R_sq, dR_sq = _sheet(P, lam, max(lam_max, lam))
    shape, dshape = (1.0, 0.0) if P[M_MULT] == 2 else (lam, 1.0)
    return P[K_LINE] * R_sq * shape, P[K_LINE] * (dR_sq * shape + R_sq * dshape)


@njit(cache=True)
def _line_rows(P, y, lam, lam_max, vs, f):
    """Charge balances of the segments into f[0:N] (and the breakdown channels' quadratures); returns
    (i0, v1, r1, sum w_j v_j**2, electrode dissipation, channel dissipation). An ideal port writes its
    constraint ``v_s - v1`` instead and returns i0 = 0 (``rows`` computes it)."""
    N = int(P[N_SEG])
    a = P[C0_FACTOR] / _cap(P[M_MULT], lam)
    G0, W0 = N_PARAMS, N_PARAMS + N  # the segments' channel conductances and active area fractions
    v1 = y[0] * a / P[W0]
    q = int(P[I_BDQ])
    if P[IDEAL] != 0.0:
        f[0] = vs - v1
        d_bd = P[G0] * v1 * v1
        if q >= 0:
            f[q], f[q + 1] = d_bd, P[G0] * v1
        return 0.0, v1, 0.0, P[W0] * v1 * v1, 0.0, d_bd
    R_line, _ = _line_resistance(P, lam, lam_max)
    r1 = P[SHARE0] * R_line
    if P[PORT_EXT] != 0.0:  # vs is the port voltage v(tab) - v(ret); the circuit's KCL takes i0
        i0 = y[int(P[I_PORT])]
        f[int(P[I_PORT])] = vs - v1 - r1 * i0
    else:
        i0, _, _ = _port_current(P, vs, v1, r1)
    inv_C0 = 1.0 / P[C0_SEG]
    g = N / R_line if N > 1 else 0.0  # conductance of links 2..N
    i_in, v_prev, sum_v2, d_el, d_bd = i0, v1, P[W0] * v1 * v1, r1 * i0 * i0, 0.0
    for j in range(N):
        i_out, v_next = 0.0, 0.0
        if j < N - 1:
            v_next = y[j + 1] * a / P[W0 + j + 1]
            i_out = (v_prev - v_next) * g
            d_el += i_out * i_out / g
            sum_v2 += P[W0 + j + 1] * v_next * v_next
        i_ch = P[G0 + j] * v_prev  # a breakdown channel across the film drains the segment
        f[j] = (i_in - i_out - i_ch) * inv_C0
        d_bd += i_ch * v_prev
        if q >= 0:
            f[q + j], f[q + N + j] = i_ch * v_prev, i_ch
        i_in, v_prev = i_out, v_next
    return i0, v1, r1, sum_v2, d_el, d_bd


@njit(cache=True)
def _line_jacobian(P, y, lam, lam_max, vs, S, vals):
    """The line's entries (d/du, d/dlam of the charge balances); returns (sum w v**2, sum w v dv/dlam, dv/du
    of a full segment)."""
    N, m = int(P[N_SEG]), P[M_MULT]
    c, dc = _cap(m, lam), _dcap(m, lam)
    a = P[C0_FACTOR] / c
    G0, W0 = N_PARAMS, N_PARAMS + N
    a1 = a / P[W0]
    v1 = y[0] * a1
    _, _, _, _, sUL, sUU, sUlo, sUup = _slot_offsets(int(P[K_BR]), N)
    if P[IDEAL] != 0.0:  # d/dlam and d/du of v_s - u a(lam) / w, one segment
        vals[S[sUL]] = v1 * dc / c
        vals[S[sUU]] = -a1
        return P[W0] * v1 * v1, -P[W0] * v1 * v1 * dc / c, a
    R_line, dR_line = _line_resistance(P, lam, lam_max)
    inv_C0 = 1.0 / P[C0_SEG]
    if P[PORT_EXT] != 0.0:  # i0 is a state: the charge rows do not see v1 through it; the port row's entries
        di_dv, di_dr = 0.0, 0.0
        i0, ps = y[int(P[I_PORT])], int(P[PORT_SLOT])
        vals[S[ps]] = inv_C0
        vals[S[ps + 1]] = -a1
        vals[S[ps + 2]] = v1 * dc / c - i0 * P[SHARE0] * dR_line
        vals[S[ps + 3]] = -P[SHARE0] * R_line
        if P[I_TAB] >= 0:
            vals[S[ps + 4]] = 1.0
        if P[I_RET] >= 0:
            vals[S[ps + 5]] = -1.0
    else:
        _, di_dv, di_dr = _port_current(P, vs, v1, P[SHARE0] * R_line)
    dv_prev = -v1 * dc / c
    dI_in = di_dv * dv_prev + di_dr * P[SHARE0] * dR_line
    v_prev, a_prev, a_j = v1, 0.0, a1
    sum_v2, sum_v_dv = P[W0] * v1 * v1, P[W0] * v1 * dv_prev
    for j in range(N):
        dI_out, v_next, dv_next, a_next = 0.0, 0.0, 0.0, 0.0
        if j < N - 1:
            a_next = a / P[W0 + j + 1]
            v_next = y[j + 1] * a_next
            dv_next = -v_next * dc / c
            I_out = (v_prev - v_next) * N / R_line
            dI_out = (dv_prev - dv_next) * N / R_line - I_out * dR_line / R_line
        g_ch = P[G0 + j]
        vals[S[sUL + j]] = (dI_in - dI_out - g_ch * dv_prev) * inv_C0
        d_in = di_dv * a_j if j == 0 else -(a_j * N / R_line)
        d_out = a_j * N / R_line if j < N - 1 else 0.0
        vals[S[sUU + j]] = (d_in - d_out - g_ch * a_j) * inv_C0
        if j > 0:
            vals[S[sUlo + j - 1]] = a_prev * N / R_line * inv_C0
        if j < N - 1:
            vals[S[sUup + j]] = a_next * N / R_line * inv_C0
            sum_v2 += P[W0 + j + 1] * v_next * v_next
            sum_v_dv += P[W0 + j + 1] * v_next * dv_next
        v_prev, dv_prev, dI_in, a_prev, a_j = v_next, dv_next, dI_out, a_j, a_next
    return sum_v2, sum_v_dv, a


# -- the membrane (blocks.membrane.MembraneBlock) -------------------------------------------------------
@njit(cache=True)
def _membrane_rows(P, B, y, lam, sum_v2, lam_p, f):
    """Force balance and flow rules into f; returns (F, s_e, s_el, sum s_k, viscous dissipation, w)."""
    m, N = P[M_MULT], P[N_SEG]
    iL, iX, K = int(P[I_L]), int(P[I_X]), int(P[K_BR])
    s_e = P[E_COEF] * _dcap(m, lam) * sum_v2 / N
    s_el = _stress(m, lam, P[MU_A], P[JM_A]) + P[TP_RATIO] * _stress(m, lam, P[MU_P], math.inf)
    c_dash = 12.0 if m == 2 else 4.0
    s_br, d_visc = 0.0, 0.0
    for k in range(K):
        mu, Jm, eta = B[k, 0], B[k, 1], B[k, 2]
        xi = y[iX + k] + P[LAM0]
        le = lam / xi
        dW_dI1e = _dW(_I1(m, le), mu, Jm)
        s_br += dW_dI1e * _dI1(m, le) / m / xi
        rate = xi * le * dW_dI1e * _dI1(m, le) / (c_dash * eta)
        f[iX + k] = rate
        d_visc += P[VOLUME] * c_dash * eta * (rate / xi) ** 2
    prescribed = P[PRESCRIBED] != 0.0
    s_load = 0.0
    if not prescribed:
        s_load = P[S_DEAD] + P[SIGMA_TRUE] * (1.0 + P[TP_RATIO]) / lam - P[K_SPRING_L0_FACE] * (lam - P[LAM_SPRING])
    F = s_load + s_e - s_el - s_br
    w = 0.0
    if prescribed:
        f[iL] = lam_p - lam
    elif P[HAS_INERTIA] != 0.0:
        iW = int(P[I_W])
        w = y[iW]
        f[iL] = w
        f[iW] = (F - P[C_D] * w) / P[INERTIA]
    elif P[DAMPED] != 0.0:
        f[iL] = F / P[C_D]
    else:
        f[iL] = F / P[MU_A]  # algebraic: the force balance in units of mu_a
    return F, s_e, s_el, s_br, d_visc, w


@njit(cache=True)
def _membrane_jacobian(P, B, y, lam, sum_v2, sum_v_dv, a, S, vals):
    """The membrane's entries: the force row (dense in the charges) and the flow rules."""
    m, N = P[M_MULT], int(P[N_SEG])
    iX, K = int(P[I_X]), int(P[K_BR])
    s_FX, s_XL, s_XX, s_FU = _slot_offsets(K, N)[:4]
    prescribed = P[PRESCRIBED] != 0.0
    e, de = P[E_COEF] * _dcap(m, lam), P[E_COEF] * _d2cap(m, lam)
    dF_dlam = de * sum_v2 / N + 2.0 * e * sum_v_dv / N
    dF_dlam -= _stiffness(m, lam, P[MU_A], P[JM_A]) + P[TP_RATIO] * _stiffness(m, lam, P[MU_P], math.inf)
    if not prescribed:
        dF_dlam += -P[SIGMA_TRUE] * (1.0 + P[TP_RATIO]) / (lam * lam) - P[K_SPRING_L0_FACE]
    c_dash = 12.0 if m == 2 else 4.0
    if prescribed:
        scale = 0.0
    elif P[HAS_INERTIA] != 0.0:
        scale = 1.0 / P[INERTIA]
    elif P[DAMPED] != 0.0:
        scale = 1.0 / P[C_D]
    else:
        scale = 1.0 / P[MU_A]
    for k in range(K):
        mu, Jm, eta = B[k, 0], B[k, 1], B[k, 2]
        xi = y[iX + k] + P[LAM0]
        le = lam / xi
        stiff = _stiffness(m, le, mu, Jm)
        dF_dlam -= stiff / (xi * xi)
        if not prescribed:
            vals[S[s_FX + k]] = (stiff * lam / xi**3 + _stress(m, le, mu, Jm) / (xi * xi)) * scale
        I1e, dI1e = _I1(m, le), _dI1(m, le)
        dW1 = _dW(I1e, mu, Jm)
        drive = le * dW1 * dI1e
        dD = dW1 * dI1e + le * (_d2W(I1e, mu, Jm) * dI1e * dI1e + dW1 * _d2I1(m, le))
        vals[S[s_XL + k]] = dD / (c_dash * eta)
        vals[S[s_XX + k]] = (drive - le * dD) / (c_dash * eta)
    if prescribed:
        vals[S[S_L_L]] = -1.0
        return
    for j in range(N):  # d s_e / d u_j = 2 e w_j v_j dv_j/du_j / N, with v_j = u_j a / w_j
        vals[S[s_FU + j]] = 2.0 * e * (y[j] * a / P[N_PARAMS + N + j]) * a / N * scale
    if P[HAS_INERTIA] != 0.0:
        vals[S[S_L_W]] = 1.0
        vals[S[S_W_L]] = dF_dlam * scale
        vals[S[S_W_W]] = -P[C_D] * scale
    else:
        vals[S[S_L_L]] = dF_dlam * scale


@njit(cache=True)
def _held_stretch_rate(P, B, y, lam, v1, vs_rate, f):
    """dlam/dt of a quasi-static film whose voltage an ideal source holds (blocks.membrane.stretch_rate):
    ``-(sum_k dF/dxi_k dxi_k/dt + 2 e v dv/dt) / (dF/dlam at fixed v)``; the flow rates are in ``f``."""
    m, iX, K = P[M_MULT], int(P[I_X]), int(P[K_BR])
    e = P[E_COEF] * _dcap(m, lam)
    dF_dlam = P[E_COEF] * _d2cap(m, lam) * v1 * v1
    dF_dlam -= _stiffness(m, lam, P[MU_A], P[JM_A]) + P[TP_RATIO] * _stiffness(m, lam, P[MU_P], math.inf)
    dF_dlam += -P[SIGMA_TRUE] * (1.0 + P[TP_RATIO]) / (lam * lam) - P[K_SPRING_L0_FACE]
    drive = 2.0 * e * v1 * vs_rate
    for k in range(K):
        mu, Jm = B[k, 0], B[k, 1]
        xi = y[iX + k] + P[LAM0]
        le = lam / xi
        stiff = _stiffness(m, le, mu, Jm)
        dF_dlam -= stiff / (xi * xi)
        drive += (stiff * lam / xi**3 + _stress(m, le, mu, Jm) / (xi * xi)) * f[iX + k]
    return -drive / dF_dlam


# -- the assembled system -------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _port_voltage(P, y):
    """v(tab) - v(ret) of a circuit's actuator port [V]."""
    v = y[int(P[I_TAB])] if P[I_TAB] >= 0 else 0.0
    return v - (y[int(P[I_RET])] if P[I_RET] >= 0 else 0.0)


@njit(cache=True)
def rows(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, f):
    """f(t, y) of ``M y' = f`` into ``f``: the rows of the line, the membrane and the ledger.

    ``vs`` source voltage [V] and ``vs_rate`` its rate [V/s] (read only by an ideal source's ledger);
    ``lam_p``, ``dlam_p`` prescribed stretch and rate (prescribed loads only); ``lam_max`` the electrode's
    remembered maximum stretch."""
    lam = y[int(P[I_L])] + P[LAM0]
    if P[PORT_EXT] != 0.0:  # the circuit drives the port: its voltage takes the source's place (and ledger)
        vs = _port_voltage(P, y)
    i0, v1, r1, sum_v2, d_el, d_bd = _line_rows(P, y, lam, lam_max, vs, f)
    F, s_e, s_el, s_br, d_visc, w = _membrane_rows(P, B, y, lam, sum_v2, lam_p, f)
    if P[LEDGER] != 0.0 and P[IDEAL] != 0.0:
        # the ideal port's current: d(C(lam) v_s)/dt with the stretch rate of the membrane's row
        m = P[M_MULT]
        if P[PRESCRIBED] != 0.0:
            lam_rate = dlam_p
        elif P[HAS_INERTIA] != 0.0 or P[DAMPED] != 0.0:
            lam_rate = f[int(P[I_L])]
        else:
            lam_rate = _held_stretch_rate(P, B, y, lam, v1, vs_rate, f)
        i0 = P[N_SEG] * P[C0_SEG] * (_dcap(m, lam) * lam_rate * vs + _cap(m, lam) * vs_rate) / P[C0_FACTOR]
        i0 = i0 * P[N_PARAMS + 1] + P[N_PARAMS] * v1  # (N = 1) the active area's charging, a channel's current
    if P[LEDGER] != 0.0:  # section 9: the rates of the energy quadratures (system.LEDGER order)
        q = int(P[I_Q])
        mV = P[M_MULT] * P[VOLUME]
        prescribed = P[PRESCRIBED] != 0.0
        f[q] = vs * i0
        f[q + 1] = (vs - v1 - r1 * i0) * i0
        f[q + 2] = d_el
        f[q + 3] = d_visc
        if P[HAS_INERTIA] != 0.0 and P[C_D] > 0.0:
            f[q + 4] = mV * P[C_D] * w * w
        elif P[DAMPED] != 0.0 and not prescribed:
            f[q + 4] = mV * F * F / P[C_D]
        else:
            f[q + 4] = 0.0
        f[q + 5] = -mV * (s_el + s_br - s_e) * dlam_p if prescribed else 0.0
        if P[I_BDQ] >= 0:  # the breakdown channels' dissipation (system.ledger_names)
            f[q + 6] = d_bd
        elif P[LEDGER] == 2.0:
            # int Q dv_s: the source energy by parts, [v_s Q] - int Q dv_s (docs/ledger.md). v_s i0 above carries
            # the port current's error (a derivative's: the feed drop's cancellation, IDA's BDF rate), which the
            # drive's bias and the reactive power cycled each period add up; the charge is a state, dv_s/dt exact
            charge = 0.0
            for j in range(int(P[N_SEG])):
                charge += y[j]
            f[q + 6] = P[C0_SEG] * charge * vs_rate


@njit(cache=True)
def residual(t, y, yp, mass, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, res):
    """IDA's residual ``M yp - f`` into ``res``."""
    rows(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, res)
    for i in range(len(res)):
        res[i] = mass[i] * yp[i] - res[i]


@njit(cache=True)
def jacobian(t, y, vs, lam_max, P, B, S, vals):
    """df/dy at the pattern slots ``S`` (see :func:`pack`) into ``vals`` (zeroed here)."""
    vals[:] = 0.0
    lam = y[int(P[I_L])] + P[LAM0]
    sum_v2, sum_v_dv, a = _line_jacobian(P, y, lam, lam_max, vs, S, vals)
    _membrane_jacobian(P, B, y, lam, sum_v2, sum_v_dv, a, S, vals)


@njit(cache=True)
def newton_matrix(t, y, vs, lam_max, P, B, S, rows, cols, keep, mass, cj, vals, JJ, dense):
    """IDA's Newton matrix ``cj M - df/dy`` into the n x n array ``JJ``: zeroed and complete (``dense``), or
    only the pattern entries with ``keep`` written and nothing else touched (band storage reads the band
    out of a full array that it never clears; STACK-NOTES 6)."""
    jacobian(t, y, vs, lam_max, P, B, S, vals)
    if dense:
        JJ[:, :] = 0.0
    for i in range(JJ.shape[0]):
        JJ[i, i] = cj * mass[i]
    for k in range(len(rows)):
        if keep[k]:
            if rows[k] == cols[k]:
                JJ[rows[k], rows[k]] -= vals[k]
            else:
                JJ[rows[k], cols[k]] = -vals[k]



# -- compiled IDA callbacks (dynsim.ida_direct, issue 12) -------------------------------------------------
# They live here, beside the functions they call: numba keys a cached function on its own file only, so a
# cfunc in another module would keep an inlined copy of an older kernel after this file changes. They are
# built on first use (:func:`ida_callbacks`), so importing the kernel compiles and loads nothing more.
#
# Everything scene-dependent reaches them through IDA's ``user_data``: a table of ``void*`` (slots ``T_*``)
# pointing at the arrays of :class:`dynsim.ida_direct._UserData`; one compiled cfunc serves every scene.

(T_DIMS, T_SCAL, T_CNT, T_P, T_B, T_MASS, T_S, T_ROWS, T_COLS, T_KEEP, T_VALS, T_PWL_T, T_PWL_V) = range(13)
N_TABLE = 13
# int64 sizes and codes
(D_N, D_NP, D_K, D_NS, D_NPAT, D_SLOT, D_BAND, D_MU, D_ML, D_SMU, D_LDIM, D_BSLOT, D_WAVE, D_NPWL,
 D_STEPS, D_RATE, D_IL, D_Q0, D_NROOT, D_ROOT) = range(20)
# D_Q0: the first ledger row whose Newton entries the dense Jacobian adds (:func:`ledger_newton_entries`), or -1
MAX_ROOTS = 4
N_DIMS = D_ROOT + MAX_ROOTS  # D_ROOT.. : the event codes, in the system's event order
# float64 scalars: the drive (blocks.drive.Waveform), the stretch inputs, the event constants
(S_BIAS, S_AMP, S_FREQ, S_START, S_RISE, S_DUTY, S_STEP_DUR, S_STEP_V, S_LAM_MAX, S_LAM0, S_LAM_P,
 S_LAST_T, S_JM, S_MULT, S_PERC_D, S_PERC_A0, S_PERC_FLOOR, S_PERC_MEM) = range(18)
# the pull-in event (blocks.membrane): its stretch and fold voltage, c0 and N, and the mechanics' constants in
# the form dynsim.mechanics combines them (mu_a, mu_p, t_p/(n H), s_dead, sigma_true, k_spring, k_spring L0,
# lam_spring, the face area, kappa_c eps, 2 m H**2)
(S_PI_LAM, S_PI_FOLD, S_PI_C0, S_PI_N, S_MU_A, S_MU_P, S_TP, S_SDEAD, S_SIGMA, S_KSPR, S_KL0, S_LAMSPR,
 S_FACE, S_KE, S_EDEN) = range(18, 33)
N_SCAL = 33
# int64 counters: residual and Jacobian calls, distinct residual times (step attempts), root calls
(C_RES, C_JAC, C_TDISTINCT, C_ROOT) = range(4)
N_CNT = 4
WAVE_CODES = {"dc": 0, "step": 1, "ramp": 1, "sine": 2, "square": 3, "staircase": 4, "pwl": 5}
ROOT_CODES = {"gent_lock": 0, "percolation_loss": 1, "pull_in": 2}


@njit(cache=True)
def _ramp01_c(x):
    return 0.0 if x <= 0.0 else 1.0 if x >= 1.0 else x


@njit(cache=True)
def _trapezoid_c(s, t):
    """blocks.drive.Waveform._trapezoid, the same expressions in the same order."""
    T = 1.0 / s[S_FREQ]
    tr = min(s[S_RISE], 0.25 * T)
    high = s[S_DUTY] * T
    if not t >= s[S_START]:
        return -1.0
    x = (t - s[S_START]) % T
    if x < tr:
        return -1.0 + 2.0 * x / tr
    if x < high:
        return 1.0
    if x < high + tr:
        return 1.0 - 2.0 * (x - high) / tr
    return -1.0


@njit(cache=True)
def waveform_value(kind, s, tp, vp, steps, t):
    """v_s(t) [V]: the compiled twin of ``blocks.drive.Waveform.__call__`` (``kind`` a WAVE_CODES value, the
    drive's numbers in ``s``, a pwl's corners in ``tp``, ``vp``); the same expressions in the same order, so
    the value is the same to the bit."""
    if kind == 0:
        shape = s[S_AMP]
    elif kind == 1:
        shape = s[S_AMP] * _ramp01_c((t - s[S_START]) / s[S_RISE])
    elif kind == 2:
        shape = s[S_AMP] * math.sin(2.0 * math.pi * s[S_FREQ] * t)
    elif kind == 3:
        shape = s[S_AMP] * _trapezoid_c(s, t)
    elif kind == 4:
        k = math.floor((t - s[S_START]) / s[S_STEP_DUR]) if t >= s[S_START] else -1
        k = min(k, steps - 1)
        frac = _ramp01_c((t - s[S_START] - max(k, 0) * s[S_STEP_DUR]) / s[S_RISE]) if k >= 0 else 0.0
        shape = s[S_STEP_V] * (max(k, 0) + frac) if k >= 0 else 0.0
    else:
        shape = np.interp(t, tp, vp)
    return s[S_BIAS] + shape


@njit(cache=True)
def waveform_rate(kind, s, tp, vp, steps, t):
    """dv_s/dt [V/s]: the compiled twin of ``blocks.drive.Waveform.rate`` (left limit at a corner)."""
    if kind == 0:
        return 0.0
    if kind == 1:
        return s[S_AMP] / s[S_RISE] if 0.0 < t - s[S_START] <= s[S_RISE] else 0.0
    if kind == 2:
        omega = 2.0 * math.pi * s[S_FREQ]
        return s[S_AMP] * omega * math.cos(omega * t)
    if kind == 3:
        if t <= s[S_START]:
            return 0.0
        T = 1.0 / s[S_FREQ]
        tr = min(s[S_RISE], 0.25 * T)
        high = s[S_DUTY] * T
        x = (t - s[S_START]) % T
        x = T if x == 0.0 else x
        if x <= tr:
            return 2.0 * s[S_AMP] / tr
        if high < x <= high + tr:
            return -2.0 * s[S_AMP] / tr
        return 0.0
    if kind == 4:
        if t <= s[S_START]:
            return 0.0
        x = t - s[S_START]
        k = math.ceil(x / s[S_STEP_DUR]) - 1
        return s[S_STEP_V] / s[S_RISE] if k < steps and x - k * s[S_STEP_DUR] <= s[S_RISE] else 0.0
    k = np.searchsorted(tp, t, side="left") - 1
    if k < 0 or k >= len(tp) - 1:
        return 0.0
    return (vp[k + 1] - vp[k]) / (tp[k + 1] - tp[k])


@njit(cache=True)
def event_value(code, s, lam):
    """g of one physical event at stretch ``lam`` (zero at the event), the compiled twin of the blocks'
    closures: ``gent_lock`` (blocks.membrane) and ``percolation_loss`` (blocks.electrode). Float exponents
    call ``pow`` as CPython does."""
    if code == 0:
        I1 = 2.0 * lam**2.0 + lam**-4.0 if s[S_MULT] == 2.0 else lam**2.0 + 1.0 + lam**-2.0
        return 1.0 - (I1 - 3.0) / s[S_JM] - 0.01
    lam_max = max(s[S_LAM_MAX], lam)
    A_rel = (lam**2.0 if s[S_MULT] == 2.0 else lam) / s[S_PERC_A0]
    X = s[S_PERC_D] / A_rel
    if s[S_PERC_MEM] != 0.0:
        X = X - (lam_max / lam if lam < lam_max else 1.0)
    else:
        X = X - 1.0
    return X / (s[S_PERC_D] - 1.0) - s[S_PERC_FLOOR]


@njit(cache=True)
def _nominal_stress_c(m, lam, mu, Jm):
    """constitutive.nominal_stress with kinematics.Mode's I1 and dI1: the same expressions in the same order."""
    I1 = 2.0 * lam**2.0 + lam**-4.0 if m == 2.0 else lam**2.0 + 1.0 + lam**-2.0
    dI1 = 4.0 * lam - 4.0 * lam**-5.0 if m == 2.0 else 2.0 * lam - 2.0 * lam**-3.0
    dW = 0.5 * mu + 0.0 * I1 if Jm == math.inf else 0.5 * mu / (1.0 - (I1 - 3.0) / Jm)
    return dW * dI1 / m


@njit(cache=True)
def _voltage_squared_c(s, lam):
    """Mechanics.voltage_squared: phi**2 [V^2] holding the relaxed film at lam (the same arithmetic)."""
    m = s[S_MULT]
    el = _nominal_stress_c(m, lam, s[S_MU_A], s[S_JM])
    if s[S_MU_P] > 0.0:
        el = el + s[S_TP] * _nominal_stress_c(m, lam, s[S_MU_P], math.inf)
    load = s[S_SDEAD] + s[S_SIGMA] * (1.0 + s[S_TP]) / lam
    if s[S_KSPR] > 0.0:
        load = load - s[S_KL0] * (lam - s[S_LAMSPR]) / s[S_FACE]
    dcap = 4.0 * lam**3.0 if m == 2.0 else 2.0 * lam
    return (el - load) / (s[S_KE] * dcap / s[S_EDEN])


@njit(cache=True)
def pull_in_value(s, u, lam):
    """g of the pull-in event (blocks.membrane): past the quasi-static fold with more voltage than a relaxed
    equilibrium there can hold; ``u`` the segment charges' states."""
    cap = lam**4.0 if s[S_MULT] == 2.0 else lam**2.0
    mean_v2 = np.dot(u, u) * (s[S_PI_C0] / cap) ** 2.0 / s[S_PI_N]
    return min(lam - s[S_PI_LAM], (mean_v2 - _voltage_squared_c(s, lam)) / s[S_PI_FOLD])


@njit(cache=True)
def newton_band(t, y, vs, lam_max, P, B, S, rows, cols, keep, mass, cj, vals, band, smu, ldim):
    """:func:`newton_matrix` of band storage written straight into SUNDIALS' band array
    (``A[i, j] = band[j * ldim + i - j + smu]``, zeroed by IDA before each call): the same entries as the
    full array that scikit-sundae copies the band out of, without its n x n memory."""
    jacobian(t, y, vs, lam_max, P, B, S, vals)
    for i in range(len(mass)):
        band[i * ldim + smu] = cj * mass[i]
    for k in range(len(rows)):
        if keep[k]:
            r, c = rows[k], cols[k]
            if r == c:
                band[c * ldim + smu] -= vals[k]
            else:
                band[c * ldim + r - c + smu] = -vals[k]


@njit(cache=True)
def ledger_newton_entries(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, q0, JJ, f0, f1, yh):
    """``-d f_q / d y_c`` of the ledger rows q >= q0 (the last rows) in every state column c < q0 into the
    Newton matrix ``JJ``, by forward differences of the compiled rows (steps 1e-7 of the state, at least
    1e-10: the stretch-like states are offsets from rest). Both solve paths call it (``solve._jacfn_factory`` and
    the compiled Jacobian callback), so their Newton matrices agree to the bit."""
    n = len(y)
    rows(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, f0)
    yh[:] = y
    for c in range(q0):
        yh[c] = y[c] + 1e-7 * max(abs(y[c]), 1e-3)
        rows(t, yh, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, f1)
        h = yh[c] - y[c]  # the step as represented
        for r in range(q0, n):
            JJ[r, c] = (f0[r] - f1[r]) / h
        yh[c] = y[c]


_CALLBACKS = None


def ida_callbacks():
    """(residual, Jacobian, root) as numba cfuncs with IDA's C signatures (SUNDIALS 7: ``IDAResFn``,
    ``IDALsJacFn``, ``IDARootFn``), compiled or loaded from numba's cache on the first call. Each returns -1
    (unrecoverable) when the compiled code raised and the residual returns 1 (recoverable) when a value is
    not finite: numba would otherwise print the exception and return 0, which IDA takes as success. A fresh
    cache entry is loaded without numba's first-dispatch cost (:func:`dynsim.native.cfunc`)."""
    global _CALLBACKS
    if _CALLBACKS is not None:
        return _CALLBACKS
    from numba import carray, types

    from .native import cfunc  # numba.cfunc(sig, cache=True), loaded from the cache without numba's refresh

    vp = types.voidptr
    nvec = types.CPointer(types.CPointer(vp))  # N_Vector / SUNMatrix as void***: content at [0]
    table = types.CPointer(vp)
    res_sig = types.int32(types.float64, nvec, nvec, nvec, table)
    jac_sig = types.int32(types.float64, types.float64, nvec, nvec, nvec, nvec, table, nvec, nvec, nvec)
    root_sig = types.int32(types.float64, nvec, nvec, types.CPointer(types.float64), table)

    @cfunc(res_sig)
    def residual_cb(t, yy, yp, rr, ud):
        dims = carray(ud[T_DIMS], N_DIMS, dtype=np.int64)
        scal = carray(ud[T_SCAL], N_SCAL, dtype=np.float64)
        cnt = carray(ud[T_CNT], N_CNT, dtype=np.int64)
        n, slot = dims[D_N], dims[D_SLOT]
        cnt[C_RES] += 1
        if t != scal[S_LAST_T]:
            scal[S_LAST_T] = t
            cnt[C_TDISTINCT] += 1
        y = carray(yy[0][slot], n, dtype=np.float64)
        ypa = carray(yp[0][slot], n, dtype=np.float64)
        res = carray(rr[0][slot], n, dtype=np.float64)
        P = carray(ud[T_P], dims[D_NP], dtype=np.float64)
        B = carray(ud[T_B], (dims[D_K], 3), dtype=np.float64)
        mass = carray(ud[T_MASS], n, dtype=np.float64)
        tp = carray(ud[T_PWL_T], dims[D_NPWL], dtype=np.float64)
        vp_ = carray(ud[T_PWL_V], dims[D_NPWL], dtype=np.float64)
        kind, steps = dims[D_WAVE], dims[D_STEPS]
        failed = False
        try:
            vs = waveform_value(kind, scal, tp, vp_, steps, t)
            rate = waveform_rate(kind, scal, tp, vp_, steps, t) if dims[D_RATE] != 0 else 0.0
            residual(t, y, ypa, mass, vs, rate, scal[S_LAM_P], 0.0, scal[S_LAM_MAX], P, B, res)
        except Exception:  # noqa: BLE001
            failed = True
        if failed:
            return -1
        for i in range(n):
            if not math.isfinite(res[i]):
                return 1  # a Newton iterate left the physical domain: IDA retries with a smaller step
        return 0

    @cfunc(jac_sig)
    def jacobian_cb(t, cj, yy, yp, rr, JJ, ud, tmp1, tmp2, tmp3):
        dims = carray(ud[T_DIMS], N_DIMS, dtype=np.int64)
        scal = carray(ud[T_SCAL], N_SCAL, dtype=np.float64)
        cnt = carray(ud[T_CNT], N_CNT, dtype=np.int64)
        n, slot, npat = dims[D_N], dims[D_SLOT], dims[D_NPAT]
        cnt[C_JAC] += 1
        y = carray(yy[0][slot], n, dtype=np.float64)
        P = carray(ud[T_P], dims[D_NP], dtype=np.float64)
        B = carray(ud[T_B], (dims[D_K], 3), dtype=np.float64)
        mass = carray(ud[T_MASS], n, dtype=np.float64)
        S = carray(ud[T_S], dims[D_NS], dtype=np.int64)
        rows_ = carray(ud[T_ROWS], npat, dtype=np.int64)
        cols_ = carray(ud[T_COLS], npat, dtype=np.int64)
        keep = carray(ud[T_KEEP], npat, dtype=np.bool_)
        vals = carray(ud[T_VALS], npat, dtype=np.float64)
        tp = carray(ud[T_PWL_T], dims[D_NPWL], dtype=np.float64)
        vp_ = carray(ud[T_PWL_V], dims[D_NPWL], dtype=np.float64)
        failed = False
        try:
            vs = waveform_value(dims[D_WAVE], scal, tp, vp_, dims[D_STEPS], t)
            if dims[D_BAND] == 0:
                # column-major data[j * n + i]: its transpose is the C-ordered JJ[i, j] the kernel writes
                A = carray(JJ[0][slot], (n, n), dtype=np.float64).T
                newton_matrix(t, y, vs, scal[S_LAM_MAX], P, B, S, rows_, cols_, keep, mass, cj, vals, A, True)
                if dims[D_Q0] >= 0:  # the ledger rows' entries (solve._jacfn_factory), on IDA's scratch vectors
                    f0 = carray(tmp1[0][slot], n, dtype=np.float64)
                    f1 = carray(tmp2[0][slot], n, dtype=np.float64)
                    yh = carray(tmp3[0][slot], n, dtype=np.float64)
                    rate = waveform_rate(dims[D_WAVE], scal, tp, vp_, dims[D_STEPS], t) if dims[D_RATE] != 0 else 0.0
                    ledger_newton_entries(t, y, vs, rate, scal[S_LAM_P], 0.0, scal[S_LAM_MAX], P, B, dims[D_Q0], A,
                                          f0, f1, yh)
            else:
                ldim = dims[D_LDIM]
                band = carray(JJ[0][dims[D_BSLOT]], n * ldim, dtype=np.float64)
                newton_band(t, y, vs, scal[S_LAM_MAX], P, B, S, rows_, cols_, keep, mass, cj, vals, band,
                            dims[D_SMU], ldim)
        except Exception:  # noqa: BLE001
            failed = True
        if failed:
            return -1
        return 0

    @cfunc(root_sig)
    def root_cb(t, yy, yp, gout, ud):
        dims = carray(ud[T_DIMS], N_DIMS, dtype=np.int64)
        scal = carray(ud[T_SCAL], N_SCAL, dtype=np.float64)
        cnt = carray(ud[T_CNT], N_CNT, dtype=np.int64)
        cnt[C_ROOT] += 1
        y = carray(yy[0][dims[D_SLOT]], dims[D_N], dtype=np.float64)
        lam = y[dims[D_IL]] + scal[S_LAM0]
        failed = False
        try:
            for r in range(dims[D_NROOT]):
                code = dims[D_ROOT + r]
                gout[r] = pull_in_value(scal, y[:int(scal[S_PI_N])], lam) if code == 2 else event_value(code, scal, lam)
        except Exception:  # noqa: BLE001
            failed = True
        if failed:
            return -1
        return 0

    _CALLBACKS = (residual_cb, jacobian_cb, root_cb)
    return _CALLBACKS


# -- loading: the dispatchers above load numba's cached code without its first-dispatch cost (dynsim.native)
from .native import install as _native_install  # noqa: E402  (after every dispatcher is defined)

_native_install(globals())
