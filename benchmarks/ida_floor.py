"""IDA's own floor: the bundled SUNDIALS IDA (the library dynsim's compiled path drives, through the bindings
:func:`dynsim.ida_direct.load` checks) on a trivial residual of a given size and Jacobian structure.

The residual is linear and nearly free, ``F_i = y'_i + a (y_i - sin(w t)) + e sum_{0 < |j - i| <= b} (y_i - y_j)``
(each state follows a sine, coupled to its neighbours within the half-bandwidth ``b``), with its exact Newton
matrix written into IDA's dense or band storage by numba cfuncs. What a step costs here is what IDA itself
costs for that size and storage (its vector operations, the error test, the LU factorisation and solves):
the floor a model's compiled callbacks add to.
"""

from __future__ import annotations

import ctypes
import time
from ctypes import byref, c_double, c_long, c_void_p

import numpy as np
from numba import carray, cfunc, types

from dynsim import ida_direct as D

# parameter slots
P_N, P_B, P_A, P_E, P_W, P_SLOT, P_BSLOT, P_LDIM, P_SMU, P_DENSE = range(10)

_vp = types.voidptr
_nvec = types.CPointer(types.CPointer(_vp))
_par = types.CPointer(types.float64)


@cfunc(types.int32(types.float64, _nvec, _nvec, _nvec, _par), cache=True)
def _residual(t, yy, yp, rr, p):
    n, b, slot = int(p[P_N]), int(p[P_B]), int(p[P_SLOT])
    a, e, s = p[P_A], p[P_E], np.sin(p[P_W] * t)
    y = carray(yy[0][slot], n, dtype=np.float64)
    ypa = carray(yp[0][slot], n, dtype=np.float64)
    res = carray(rr[0][slot], n, dtype=np.float64)
    for i in range(n):
        c = 0.0
        for j in range(max(0, i - b), min(n, i + b + 1)):
            c += y[i] - y[j]
        res[i] = ypa[i] + a * (y[i] - s) + e * c
    return 0


@cfunc(types.int32(types.float64, types.float64, _nvec, _nvec, _nvec, _nvec, _par, _nvec, _nvec, _nvec),
       cache=True)
def _jacobian(t, cj, yy, yp, rr, JJ, p, t1, t2, t3):
    n, b = int(p[P_N]), int(p[P_B])
    a, e = p[P_A], p[P_E]
    if p[P_DENSE] != 0.0:
        A = carray(JJ[0][int(p[P_SLOT])], (n, n), dtype=np.float64).T  # column-major
        for i in range(n):
            lo, hi = max(0, i - b), min(n, i + b + 1)
            for j in range(lo, hi):
                A[i, j] = -e
            A[i, i] = cj + a + e * (hi - lo - 1)
    else:
        ldim, smu = int(p[P_LDIM]), int(p[P_SMU])
        band = carray(JJ[0][int(p[P_BSLOT])], n * ldim, dtype=np.float64)
        for i in range(n):
            lo, hi = max(0, i - b), min(n, i + b + 1)
            for j in range(lo, hi):
                band[j * ldim + i - j + smu] = -e
            band[i * ldim + smu] = cj + a + e * (hi - lo - 1)
    return 0


def solve(n: int, band: int | None, t_end: float, f: float = 200.0, rtol: float = 1e-6, atol: float = 1e-8,
          a: float | None = None, e: float = 1.0) -> dict:
    """Integrate the trivial system of ``n`` states (``band``: the half-bandwidth of band storage; None: dense
    storage, coupling within 3) to ``t_end`` in one IDASolve (IDA_NORMAL, stop time ``t_end``): wall time [s]
    of the solve alone and of the whole call (set-up and free included), IDA's counters, the end time and state
    (:func:`exact` gives it)."""
    lib = D.load()
    b = 3 if band is None else band
    a = 20.0 * 2 * np.pi * f if a is None else a
    p = np.zeros(10)
    p[P_N], p[P_B], p[P_A], p[P_E], p[P_W] = n, b, a, e, 2 * np.pi * f
    p[P_SLOT], p[P_BSLOT], p[P_DENSE] = lib.data_slot, lib.band_slot, float(band is None)
    ctx, mem = c_void_p(), c_void_p()
    t0 = time.perf_counter()
    lib.SUNContext_Create(D.SUN_COMM_NULL, byref(ctx))
    yy, yp, av = (lib.N_VNew_Serial(n, ctx) for _ in range(3))

    def view(v):
        return np.ctypeslib.as_array(ctypes.cast(lib.N_VGetArrayPointer(v), ctypes.POINTER(c_double)), (n,))

    view(yy)[:] = 0.0
    view(yp)[:] = a * np.sin(0.0)  # consistent: F = y' + a (y - sin 0) = 0
    view(av)[:] = atol
    if band is None:
        A = lib.SUNDenseMatrix(n, n, ctx)
        LS = lib.SUNLinSol_Dense(yy, A, ctx)
    else:
        A = lib.SUNBandMatrix(n, band, band, ctx)
        LS = lib.SUNLinSol_Band(yy, A, ctx)
        p[P_LDIM], p[P_SMU] = lib.SUNBandMatrix_LDim(A), lib.SUNBandMatrix_StoredUpperBandwidth(A)
    mem = c_void_p(lib.IDACreate(ctx))
    lib.IDASetUserData(mem, p.ctypes.data)
    lib.IDAInit(mem, _residual.address, 0.0, yy, yp)
    lib.IDASVtolerances(mem, rtol, av)
    lib.IDASetLinearSolver(mem, LS, A)
    lib.IDASetJacFn(mem, _jacobian.address)
    lib.IDASetMaxNumSteps(mem, 10**7)
    lib.IDASetStopTime(mem, t_end)
    tret = c_double()
    t1 = time.perf_counter()
    flag = lib.IDASolve(mem, t_end, byref(tret), yy, yp, D.IDA_NORMAL)
    t2 = time.perf_counter()
    if flag < 0:
        raise RuntimeError(f"IDASolve failed: {flag}")
    out = {"t_end": tret.value, "y_end": view(yy).copy()}
    for name in ("NumSteps", "NumResEvals", "NumJacEvals"):
        v = c_long()
        getattr(lib, f"IDAGet{name}")(mem, byref(v))
        out[name] = v.value
    lib.IDAFree(byref(mem))
    lib.SUNLinSolFree(LS)
    lib.SUNMatDestroy(A)
    for v in (yy, yp, av):
        lib.N_VDestroy(v)
    lib.SUNContext_Free(byref(ctx))
    t3 = time.perf_counter()
    return {"solve_s": t2 - t1, "call_s": t3 - t0, "steps": out["NumSteps"], "residuals": out["NumResEvals"],
            "jacobians": out["NumJacEvals"], "t_end": out["t_end"], "y_end": out["y_end"]}


def exact(t: float, a: float, w: float) -> float:
    """The trivial system's solution from rest (every state alike, so the coupling vanishes):
    ``y' = -a (y - sin(w t))``, ``y(0) = 0``."""
    return a / (a * a + w * w) * (a * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-a * t))
