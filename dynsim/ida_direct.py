"""A compiled solve path: the SUNDIALS IDA that scikit-sundae's wheel bundles, driven directly (issue 12).

scikit-sundae calls a Python function for every residual, Jacobian and root evaluation and returns to Python
at every output time: about 6 us of every 9 us IDA step on the benchmark scene (STACK-NOTES 15). Here the
same IDA (the same library file) runs with numba ``@cfunc`` callbacks over :mod:`dynsim.kernel`
(:func:`dynsim.kernel.ida_callbacks`) and a compiled ``nogil`` output loop, so a segment never returns to
Python. The options, the restarts and the callbacks' arithmetic are those of :func:`dynsim.solve.integrate`,
so the trajectory is the same to the bit (``tests/test_ida_direct.py`` demands it).

- The libraries: ``scikit_sundae.libs/libsundials_core-<hash>.so*`` and ``libsundials_ida-<hash>.so*``
  beside the ``sksundae`` package (the ida library carries its own serial vector and dense and band
  solvers). Their names carry build hashes and the wheel ships no headers, so every prototype below is
  declared by hand against the SUNDIALS 7 headers, and :func:`load` checks the version (7.x), the index width
  and the in-memory layout of a vector and of the dense and band matrices, refusing (:class:`DirectUnavailable`)
  on any mismatch. :func:`available` says whether the path can be used and why not.
- Tested with scikit-sundae 1.2.0 (SUNDIALS 7.9.0, 32-bit ``sunindextype``): pin ``scikit-sundae>=1.2,<1.3``.
- :func:`available_for` says which systems the path supports (the drive waveforms with a compiled twin, no
  prescribed history, no electrode-memory stepping, compiled events only); everything else runs on
  scikit-sundae.
"""

from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
import time
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_long, c_void_p

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from . import kernel as K
from .errors import SolverError

IDA_NORMAL = 1
IDA_SUCCESS, IDA_TSTOP_RETURN, IDA_ROOT_RETURN = 0, 1, 2
SUN_COMM_NULL = 0  # SUNComm is an int in a build without MPI
MAX_NUM_STEPS = 100000  # solve.integrate's value
# scikit-sundae's defaults, which solve.integrate keeps
MAX_NONLIN_ITERS, MAX_CONV_FAILS = 4, 10

_HINTS = {
    -1: "too much work: raise max_num_steps or check for a runaway (snap-through, lock)",
    -2: "tolerances too tight for double precision: loosen rtol or the absolute targets",
    -3: "repeated error-test failures: a discontinuity inside a segment, or the film ran away",
    -4: "repeated Newton failures: tolerances too tight for the problem's conditioning (loosen rtol or the "
        "atol targets), or the state left its physical domain",
    -6: "the Newton matrix failed (an exception inside the compiled Jacobian, or a singular matrix)",
    -8: "the residual failed unrecoverably (an exception inside the compiled residual)",
    -9: "the residual kept returning non-finite values: the state left its physical domain",
    -10: "the root function failed (an exception inside the compiled event function)",
    -12: "the residual failed at the start: the initial state is outside the physical domain",
}


class DirectUnavailable(ImportError):
    """The bundled SUNDIALS cannot be driven directly (missing, another version or another layout)."""


class Verdict:
    """Whether something is possible (truth value) and why not (``reason``, empty when it is)."""

    def __init__(self, ok: bool, reason: str = ""):
        self.ok, self.reason = bool(ok), reason

    def __bool__(self) -> bool:
        return self.ok

    def __repr__(self) -> str:
        return f"Verdict({self.ok}, {self.reason!r})"


# -- the libraries -----------------------------------------------------------------------------------------
def _libs_dir() -> str:
    spec = importlib.util.find_spec("sksundae")
    if spec is None or not spec.submodule_search_locations:
        raise DirectUnavailable("scikit-sundae is not installed")
    pkg = list(spec.submodule_search_locations)[0]
    d = os.path.join(os.path.dirname(pkg), "scikit_sundae.libs")
    if not os.path.isdir(d):  # a source build links a system SUNDIALS: no bundled copy to drive
        raise DirectUnavailable(f"no bundled SUNDIALS libraries at {d} (scikit-sundae not installed from a wheel)")
    return d


def _one(d: str, stem: str) -> str:
    hits = sorted(glob.glob(os.path.join(d, f"lib{stem}-*.so*")))
    if len(hits) != 1:
        raise DirectUnavailable(f"expected exactly one lib{stem}-<hash>.so* in {d}, found {len(hits)}: {hits}")
    return hits[0]


class _Lib:
    """The ctypes prototypes (SUNDIALS 7 headers: sundials_context.h, sundials_version.h, ida.h, ida_ls.h,
    nvector_serial.h, sunmatrix_dense.h, sunmatrix_band.h, sunlinsol_dense.h, sunlinsol_band.h)."""

    def __init__(self):
        d = _libs_dir()
        self.paths = (_one(d, "sundials_core"), _one(d, "sundials_ida"))
        # RTLD_LOCAL: the ida library's vector and solver symbols also exist in the separate libraries that
        # sksundae's own module links; each handle resolves its own copy, and the two paths never mix objects
        core = ctypes.CDLL(self.paths[0], mode=os.RTLD_LOCAL)
        ida = ctypes.CDLL(self.paths[1], mode=os.RTLD_LOCAL)
        self.core, self.ida = core, ida
        self.version = self._version()
        if not self.version.startswith("7."):
            raise DirectUnavailable(f"bundled SUNDIALS is {self.version}; these bindings are for 7.x")
        try:
            from sksundae._cy_common import config
            int_type, real_type = config["SUNDIALS_INT_TYPE"], config["SUNDIALS_FLOAT_TYPE"]
        except Exception as exc:  # noqa: BLE001
            raise DirectUnavailable(f"cannot read scikit-sundae's build configuration: {exc}") from None
        if real_type != "double":
            raise DirectUnavailable(f"sunrealtype is {real_type!r}, not 'double'")
        widths = {"int": ctypes.c_int32, "int32_t": ctypes.c_int32, "int64_t": ctypes.c_int64,
                  "long int": ctypes.c_int64, "long": ctypes.c_int64}
        if int_type not in widths:
            raise DirectUnavailable(f"sunindextype is {int_type!r}, not a 32- or 64-bit integer")
        self.index = ix = widths[int_type]
        P, R = c_void_p, c_double
        f = self._fn
        f(core, "SUNContext_Create", c_int, c_int, POINTER(c_void_p))
        f(core, "SUNContext_Free", c_int, POINTER(c_void_p))
        f(core, "SUNContext_ClearErrHandlers", c_int, P)
        f(core, "N_VDestroy", None, P)
        f(core, "N_VGetArrayPointer", c_void_p, P)
        f(core, "N_VSetArrayPointer", None, c_void_p, P)
        f(core, "N_VGetLength", ix, P)
        f(core, "SUNMatDestroy", None, P)
        f(core, "SUNLinSolFree", c_int, P)
        f(ida, "N_VNew_Serial", P, ix, P)
        f(ida, "N_VMake_Serial", P, ix, c_void_p, P)
        f(ida, "SUNDenseMatrix", P, ix, ix, P)
        f(ida, "SUNDenseMatrix_Data", c_void_p, P)
        f(ida, "SUNBandMatrix", P, ix, ix, ix, P)
        f(ida, "SUNBandMatrix_Data", c_void_p, P)
        f(ida, "SUNBandMatrix_LDim", ix, P)
        f(ida, "SUNBandMatrix_StoredUpperBandwidth", ix, P)
        f(ida, "SUNLinSol_Dense", P, P, P, P)
        f(ida, "SUNLinSol_Band", P, P, P, P)
        f(ida, "IDACreate", P, P)
        f(ida, "IDAFree", None, POINTER(c_void_p))
        f(ida, "IDAInit", c_int, P, c_void_p, R, P, P)
        f(ida, "IDAReInit", c_int, P, R, P, P)
        f(ida, "IDASVtolerances", c_int, P, R, P)
        f(ida, "IDASetUserData", c_int, P, c_void_p)
        f(ida, "IDASetLinearSolver", c_int, P, P, P)
        f(ida, "IDASetJacFn", c_int, P, c_void_p)
        f(ida, "IDASetMaxNonlinIters", c_int, P, c_int)
        f(ida, "IDASetMaxConvFails", c_int, P, c_int)
        f(ida, "IDARootInit", c_int, P, c_int, c_void_p)
        f(ida, "IDASetRootDirection", c_int, P, POINTER(c_int))
        f(ida, "IDAGetRootInfo", c_int, P, POINTER(c_int))
        f(ida, "IDASetId", c_int, P, P)
        f(ida, "IDASetInitStep", c_int, P, R)
        f(ida, "IDASetMinStep", c_int, P, R)
        f(ida, "IDASetMaxStep", c_int, P, R)
        f(ida, "IDASetMaxOrd", c_int, P, c_int)
        f(ida, "IDASetMaxNumSteps", c_int, P, c_long)
        f(ida, "IDASetStopTime", c_int, P, R)
        f(ida, "IDAClearStopTime", c_int, P)
        f(ida, "IDASolve", c_int, P, R, POINTER(c_double), P, P, c_int)
        f(ida, "IDAGetReturnFlagName", c_char_p, c_long)
        for name in ("NumSteps", "NumResEvals", "NumJacEvals"):
            f(ida, f"IDAGet{name}", c_int, P, POINTER(c_long))
        self.data_slot, self.band_slot = self._probe_layout()
        # addresses for the compiled driver (a ctypes object in compiled code would defeat numba's cache)
        self.fn = np.array([ctypes.cast(self.IDASolve, c_void_p).value,
                            ctypes.cast(self.N_VSetArrayPointer, c_void_p).value], dtype=np.int64)

    def _fn(self, lib, name, restype, *argtypes):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, list(argtypes)
        setattr(self, name, fn)

    def _version(self) -> str:
        fn = self.core.SUNDIALSGetVersion
        fn.restype, fn.argtypes = c_int, [c_char_p, c_int]
        buf = ctypes.create_string_buffer(64)
        if fn(buf, 64) != 0:
            raise DirectUnavailable("SUNDIALSGetVersion failed")
        return buf.value.decode()

    def _probe_layout(self) -> tuple[int, int]:
        """Word of ``data`` in the serial vector and dense matrix contents (``{length, own_data, data}``,
        ``{M, N, data, ...}``: 1 with 32-bit indices, 2 with 64-bit) and in the band content (after six
        indices: 3 or 6), checked against the libraries' own accessors: the callbacks read them directly."""
        slot = 1 if self.index is ctypes.c_int32 else 2
        ctx = c_void_p()
        if self.SUNContext_Create(SUN_COMM_NULL, byref(ctx)) != 0:
            raise DirectUnavailable("SUNContext_Create failed")
        try:
            words = lambda obj: ctypes.cast(ctypes.cast(obj, POINTER(c_void_p))[0], POINTER(c_void_p))  # noqa: E731
            v = self.N_VNew_Serial(7, ctx)
            ints = ctypes.cast(ctypes.cast(v, POINTER(c_void_p))[0], POINTER(self.index))
            vec_ok = words(v)[slot] == self.N_VGetArrayPointer(v) and ints[0] == 7 and self.N_VGetLength(v) == 7
            A = self.SUNDenseMatrix(3, 5, ctx)
            dense_ok = words(A)[slot] == self.SUNDenseMatrix_Data(A)
            Bm = self.SUNBandMatrix(9, 2, 1, ctx)
            band_ok = (words(Bm)[3 * slot] == self.SUNBandMatrix_Data(Bm)
                       and self.SUNBandMatrix_StoredUpperBandwidth(Bm) == 3 and self.SUNBandMatrix_LDim(Bm) == 5)
            self.SUNMatDestroy(Bm)
            self.SUNMatDestroy(A)
            self.N_VDestroy(v)
        finally:
            self.SUNContext_Free(byref(ctx))
        bad = [what for what, ok in (("serial N_Vector", vec_ok), ("dense SUNMatrix", dense_ok),
                                     ("band SUNMatrix", band_ok)) if not ok]
        if bad:
            raise DirectUnavailable(f"the {', '.join(bad)} layout of SUNDIALS {self.version} is not the one these "
                                    f"bindings read (sunindextype {self.index.__name__})")
        return slot, 3 * slot


_LIB: _Lib | None = None
_LIB_ERROR: str | None = None


def load() -> _Lib:
    """The checked bindings (loaded once). Raises DirectUnavailable naming what did not match."""
    global _LIB, _LIB_ERROR
    if _LIB is None:
        if _LIB_ERROR is not None:
            raise DirectUnavailable(_LIB_ERROR)
        try:
            _LIB = _Lib()
        except (DirectUnavailable, OSError, AttributeError) as exc:
            _LIB_ERROR = f"{type(exc).__name__}: {exc}"
            raise DirectUnavailable(_LIB_ERROR) from None
    return _LIB


def available() -> Verdict:
    """Whether the bundled IDA can be driven directly; the reason when it cannot."""
    try:
        load()
    except DirectUnavailable as exc:
        return Verdict(False, str(exc))
    return Verdict(True)


def available_for(system, event_policy: dict | None = None, pull_in_stretch: float | None = None) -> Verdict:
    """Whether :func:`integrate_direct` can run ``system`` with these events; the reason when it cannot (the
    caller then uses scikit-sundae)."""
    lib = available()
    if not lib:
        return lib
    w = system.waveform.drive.waveform
    if w not in K.WAVE_CODES:
        return Verdict(False, f"drive.waveform = {w!r} has no compiled twin")
    if system.prescribed and len(system._lam_t) > 1:
        return Verdict(False, "a prescribed stretch history is not compiled (a clamp is)")
    if system.needs_step_hook:
        return Verdict(False, "the electrode's remembered maximum stretch needs a per-step update")
    names = _event_names(system, event_policy, pull_in_stretch)
    missing = [nm for nm in names if nm not in K.ROOT_CODES]
    if missing:
        return Verdict(False, f"events without a compiled function: {missing}")
    if len(names) > K.MAX_ROOTS:
        return Verdict(False, f"{len(names)} events, at most {K.MAX_ROOTS} compiled")
    return Verdict(True)


def _event_names(system, event_policy, pull_in_stretch) -> list[str]:
    off = {k for k, v in (event_policy or {}).items() if v == "off"}
    return system.event_functions(pull_in_stretch, off)[0]


# -- calls through addresses from compiled code --------------------------------------------------------------
# a C function called through an int64 address (pointers travel as int64, the same registers in the x86-64
# and AArch64 C ABIs): nothing process-specific ends up in the machine code, so the driver caches
_LL = {types.int32: ir.IntType(32), types.int64: ir.IntType(64), types.float64: ir.DoubleType(),
       types.void: ir.VoidType()}


def _call_codegen(restype, argtypes):
    fnty = ir.FunctionType(_LL[restype], [_LL[a] for a in argtypes])

    def codegen(context, builder, signature, args):
        addr = context.cast(builder, args[0], signature.args[0], types.int64)
        fn = builder.inttoptr(addr, fnty.as_pointer())
        cast = [context.cast(builder, v, have, want) for v, have, want in zip(args[1:], signature.args[1:], argtypes)]
        out = builder.call(fn, cast)
        return context.get_dummy_value() if restype is types.void else out

    return codegen


_SOLVE_ARGS = (types.int64, types.float64, types.int64, types.int64, types.int64, types.int32)


@intrinsic
def _ida_solve(typingctx, addr, mem, tout, tret, yret, ypret, itask):
    """int IDASolve(void* mem, sunrealtype tout, sunrealtype* tret, N_Vector yret, N_Vector ypret, int itask)"""
    sig = types.int32(types.int64, *_SOLVE_ARGS)
    return sig, _call_codegen(types.int32, _SOLVE_ARGS)


@intrinsic
def _set_array_pointer(typingctx, addr, data, v):
    """void N_VSetArrayPointer(sunrealtype* data, N_Vector v)"""
    sig = types.void(types.int64, types.int64, types.int64)
    return sig, _call_codegen(types.void, (types.int64, types.int64))


@njit(cache=True, nogil=True)
def _drive_outputs(fn, mem, tout, k, Y, YP, vy, vyp, tret):
    """IDASolve NORMAL to each ``tout[k:]``, the result written straight into rows ``k..`` of ``Y``, ``YP``
    (the output vectors' data pointers are moved onto each row). Returns (next row, last flag): it stops
    after the last output, at a stop time, at a root (the row holds the root state) and at a failure."""
    n = Y.shape[1]
    flag = 0
    while k < len(tout):
        _set_array_pointer(fn[1], Y.ctypes.data + 8 * n * k, vy)
        _set_array_pointer(fn[1], YP.ctypes.data + 8 * n * k, vyp)
        flag = _ida_solve(fn[0], mem, tout[k], tret.ctypes.data, vy, vyp, 1)
        if flag < 0 or flag == 2:
            return k, flag
        k += 1
        if flag == 1:
            break
    return k, flag


# -- the user-data table -----------------------------------------------------------------------------------
class _UserData:
    """The ``void*`` table IDA hands to the callbacks; owns every array it points at."""

    def __init__(self, system, lib: _Lib, band: int | None, events: list[str]):
        s = system
        n = s.n
        self.dims = d = np.zeros(K.N_DIMS, np.int64)
        self.scal = sc = np.zeros(K.N_SCAL)
        self.cnt = np.zeros(K.N_CNT, np.int64)
        self.P = np.ascontiguousarray(s._P, np.float64)
        self.B = np.ascontiguousarray(s._B, np.float64).reshape(s.K, 3)
        self.mass = np.ascontiguousarray(s.mass, np.float64)
        self.S = np.ascontiguousarray(s._S, np.int64)
        self.rows = np.ascontiguousarray(s.pat_rows, np.int64)
        self.cols = np.ascontiguousarray(s.pat_cols, np.int64)
        keep = np.abs(self.rows - self.cols) <= band if band is not None else np.ones(len(self.rows), bool)
        self.keep = np.ascontiguousarray(keep, np.bool_)
        self.vals = np.zeros(len(self.rows))
        d[K.D_N], d[K.D_NP], d[K.D_K], d[K.D_NS], d[K.D_NPAT] = n, len(self.P), s.K, len(self.S), len(self.rows)
        d[K.D_SLOT], d[K.D_BSLOT], d[K.D_IL] = lib.data_slot, lib.band_slot, s.iL
        dr = s.waveform.drive
        d[K.D_WAVE] = K.WAVE_CODES[dr.waveform]
        d[K.D_RATE] = s.ideal_source and s.ledger  # the only reader of dv_s/dt (DeaSystem._time_inputs)
        sc[K.S_BIAS] = dr.bias_V
        for slot, key in ((K.S_AMP, "amplitude_V"), (K.S_FREQ, "frequency_Hz"), (K.S_START, "start_s"),
                          (K.S_RISE, "rise_s"), (K.S_DUTY, "duty"), (K.S_STEP_DUR, "step_duration_s"),
                          (K.S_STEP_V, "step_V")):
            value = getattr(dr, key, None)
            sc[slot] = value if value is not None else np.nan
        d[K.D_STEPS] = dr.steps if dr.waveform == "staircase" else 0
        if dr.waveform == "pwl":
            self.pwl_t, self.pwl_v = (np.ascontiguousarray(a, np.float64) for a in (s.waveform._pwl_t, s.waveform._pwl_v))
        else:
            self.pwl_t, self.pwl_v = np.zeros(1), np.zeros(1)
        d[K.D_NPWL] = len(self.pwl_t)
        sc[K.S_LAM_MAX], sc[K.S_LAM0] = s.lam_max, s.lam0
        sc[K.S_LAM_P] = float(s.prescribed_stretch(0.0)[0][0]) if s.prescribed else 0.0  # a clamp: constant
        sc[K.S_LAST_T] = np.nan
        mech, sheet = s.mech, s.sheet
        sc[K.S_JM], sc[K.S_MULT] = mech.Jm_a, mech.mode.multiplicity
        if sheet.law == "percolation":
            sc[K.S_PERC_D], sc[K.S_PERC_A0] = sheet.D, mech.mode.area_stretch(sheet.lam_dep)
            sc[K.S_PERC_FLOOR] = 1e-4 ** (1.0 / sheet.t)  # blocks.electrode: R_sq risen 1e4 x
            sc[K.S_PERC_MEM] = bool(sheet.memory)
        d[K.D_NROOT] = len(events)
        for r, name in enumerate(events):
            d[K.D_ROOT + r] = K.ROOT_CODES[name]
        arrays = [None] * K.N_TABLE
        arrays[K.T_DIMS], arrays[K.T_SCAL], arrays[K.T_CNT] = self.dims, self.scal, self.cnt
        arrays[K.T_P], arrays[K.T_B], arrays[K.T_MASS], arrays[K.T_S] = self.P, self.B, self.mass, self.S
        arrays[K.T_ROWS], arrays[K.T_COLS], arrays[K.T_KEEP], arrays[K.T_VALS] = self.rows, self.cols, self.keep, self.vals
        arrays[K.T_PWL_T], arrays[K.T_PWL_V] = self.pwl_t, self.pwl_v
        self.table = (c_void_p * K.N_TABLE)(*[a.ctypes.data for a in arrays])

    @property
    def address(self) -> int:
        return ctypes.addressof(self.table)


# -- one solver ----------------------------------------------------------------------------------------------
class _Solver:
    """IDA with the options solve.integrate gives scikit-sundae, in the same call order; frees everything."""

    def __init__(self, system, tol, storage, max_order, max_step, first_step, events, directions):
        self.lib = lib = load()
        self.n = n = system.n
        band = system.K + 2 if storage == "band" else None
        self.ud = _UserData(system, lib, band, events)
        self.ctx, self.mem = c_void_p(), c_void_p()
        self.vectors, self.A, self.LS = [], None, None
        ok = False
        try:
            self._check(lib.SUNContext_Create(SUN_COMM_NULL, byref(self.ctx)), "SUNContext_Create")
            lib.SUNContext_ClearErrHandlers(self.ctx)  # silent: failures are reported as SolverError
            ctx = self.ctx
            self.yy, self.yp, self.atol, self.id = (self._vector(lib.N_VNew_Serial(n, ctx)) for _ in range(4))
            self._out = np.zeros((2, n))  # the output vectors' first data (SUNDIALS never frees it)
            self.vy = self._vector(lib.N_VMake_Serial(n, self._out[0].ctypes.data, ctx))
            self.vyp = self._vector(lib.N_VMake_Serial(n, self._out[1].ctypes.data, ctx))
            self._view(self.atol)[:] = tol.atol
            idv = self._view(self.id)
            idv[:] = 1.0
            idv[list(system.algebraic_idx)] = 0.0
            if band is None:
                self.A = lib.SUNDenseMatrix(n, n, ctx)
                self.LS = lib.SUNLinSol_Dense(self.yy, self.A, ctx)
            else:
                self.A = lib.SUNBandMatrix(n, band, band, ctx)
                self.LS = lib.SUNLinSol_Band(self.yy, self.A, ctx)
                d = self.ud.dims
                d[K.D_BAND], d[K.D_MU], d[K.D_ML] = 1, band, band
                d[K.D_SMU], d[K.D_LDIM] = lib.SUNBandMatrix_StoredUpperBandwidth(self.A), lib.SUNBandMatrix_LDim(self.A)
            if not self.A or not self.LS:
                raise MemoryError("SUNDIALS could not allocate the Newton matrix or its solver")
            self.mem = c_void_p(lib.IDACreate(ctx))
            if not self.mem:
                raise MemoryError("IDACreate returned NULL")
            self.res_cb, self.jac_cb, self.root_cb = K.ida_callbacks()
            self.tol, self.directions = tol, directions
            self.options = (max_order, max_step, first_step)
            self._initialised = False
            ok = True
        finally:
            if not ok:
                self.free()

    def _vector(self, v):
        if not v:
            raise MemoryError("N_VNew_Serial returned NULL")
        self.vectors.append(v)
        return v

    def _view(self, v) -> np.ndarray:
        return np.ctypeslib.as_array(ctypes.cast(self.lib.N_VGetArrayPointer(v), POINTER(c_double)), (self.n,))

    @staticmethod
    def _check(flag: int, what: str) -> None:
        if flag < 0:
            raise RuntimeError(f"{what} failed with flag {flag}")

    def start(self, t0: float, y0: np.ndarray, yp0: np.ndarray) -> None:
        """IDAInit and the options the first time (scikit-sundae's order), IDAReInit afterwards."""
        lib, m = self.lib, self.mem
        self._view(self.yy)[:], self._view(self.yp)[:] = y0, yp0
        if self._initialised:
            self._check(lib.IDAReInit(m, t0, self.yy, self.yp), "IDAReInit")
            return
        self._check(lib.IDASetUserData(m, self.ud.address), "IDASetUserData")
        self._check(lib.IDAInit(m, self.res_cb.address, t0, self.yy, self.yp), "IDAInit")
        self._check(lib.IDASVtolerances(m, self.tol.rtol, self.atol), "IDASVtolerances")
        self._check(lib.IDASetLinearSolver(m, self.LS, self.A), "IDASetLinearSolver")
        self._check(lib.IDASetJacFn(m, self.jac_cb.address), "IDASetJacFn")
        self._check(lib.IDASetMaxNonlinIters(m, MAX_NONLIN_ITERS), "IDASetMaxNonlinIters")
        self._check(lib.IDASetMaxConvFails(m, MAX_CONV_FAILS), "IDASetMaxConvFails")
        if self.directions:
            nr = len(self.directions)
            self._check(lib.IDARootInit(m, nr, self.root_cb.address), "IDARootInit")
            self._rootdir = (c_int * nr)(*self.directions)
            self._check(lib.IDASetRootDirection(m, self._rootdir), "IDASetRootDirection")
        self._check(lib.IDASetId(m, self.id), "IDASetId")
        max_order, max_step, first_step = self.options
        self._check(lib.IDASetInitStep(m, first_step), "IDASetInitStep")
        self._check(lib.IDASetMinStep(m, 0.0), "IDASetMinStep")
        self._check(lib.IDASetMaxStep(m, max_step), "IDASetMaxStep")
        self._check(lib.IDASetMaxOrd(m, max_order), "IDASetMaxOrd")
        self._check(lib.IDASetMaxNumSteps(m, self.max_num_steps), "IDASetMaxNumSteps")
        self._initialised = True

    max_num_steps = MAX_NUM_STEPS

    def root_info(self) -> list[int]:
        out = (c_int * len(self.directions))()
        self._check(self.lib.IDAGetRootInfo(self.mem, out), "IDAGetRootInfo")
        return list(out)

    def counter(self, name: str) -> int:
        v = c_long()
        self._check(getattr(self.lib, f"IDAGet{name}")(self.mem, byref(v)), f"IDAGet{name}")
        return v.value

    def free(self) -> None:
        lib = self.lib
        if self.mem:
            lib.IDAFree(byref(self.mem))
            self.mem = c_void_p()
        if self.LS:
            lib.SUNLinSolFree(self.LS)
            self.LS = None
        if self.A:
            lib.SUNMatDestroy(self.A)
            self.A = None
        for v in self.vectors:
            lib.N_VDestroy(v)
        self.vectors = []
        if self.ctx:
            lib.SUNContext_Free(byref(self.ctx))
            self.ctx = c_void_p()


# -- the entry point ---------------------------------------------------------------------------------------
def integrate_direct(system, t_end: float, tol, storage: str = "dense", max_order: int = 5,
                     max_step: float = 0.0, first_step: float = 0.0, output_times: np.ndarray | None = None,
                     y0: np.ndarray | None = None, yp0: np.ndarray | None = None,
                     event_policy: dict[str, str] | None = None, pull_in_stretch: float | None = None,
                     voltage_of=None, max_num_steps: int = MAX_NUM_STEPS):
    """Integrate ``system`` from t = 0 to ``t_end`` [s] on the bundled IDA with compiled callbacks: the
    trajectory that :func:`dynsim.solve.integrate` computes through scikit-sundae, to the bit.

    Parameters
    ----------
    system : DeaSystem
        A system that :func:`available_for` accepts (else ValueError with its reason).
    t_end : float
        End time [s].
    tol : dynsim.solve.Tolerances
        ``rtol`` and per-state ``atol``.
    storage : {'dense', 'band'}
        As in :func:`dynsim.solve.integrate` (band keeps the entries within ``K + 2`` of the diagonal).
    max_order, max_step, first_step
        IDA's maximum BDF order, maximum step [s] and first step [s] (0: IDA's choice).
    output_times : array or None
        Times [s] of the returned rows (default: 1001 uniform samples); segment ends and events are added.
    y0, yp0 : array or None
        The start at t = 0 (default: :meth:`DeaSystem.initial_state`); without ``yp0`` the derivative is
        ``system.rhs(0, y0) * mass``, as solve.integrate makes it.
    event_policy : dict
        ``{event name: 'stop' | 'flag' | 'off'}``; unnamed events stop.
    pull_in_stretch : float or None
        The stretch the pull-in event watches (no compiled pull-in yet: not None is refused).
    voltage_of : callable or None
        ``(t, y) -> terminal voltage [V]``, for the state in a SolverError.
    max_num_steps : int
        IDA's step limit per segment.

    Returns
    -------
    t : (m,) array [s]
    Y, YP : (m, n) arrays
        The states and their derivatives at ``t``: the start, then per segment the outputs inside it and its
        end (at a 'stop' event the last row is the state at the event).
    stats : dict
        ``steps``, ``residual_evaluations``, ``jacobian_evaluations`` (IDA's counters summed over the
        segments), ``step_attempts`` (distinct residual times), ``segments``, ``restarts``,
        ``wall_time_s``, ``stopped`` (a 'stop' event ended the run) and ``events``: one ``(name, t [s], y)``
        per event met, in order.

    Raises
    ------
    SolverError
        IDA failed (with the time, the stretch and a hint), or the solution became non-finite.
    """
    verdict = available_for(system, event_policy, pull_in_stretch)
    if not verdict:
        raise ValueError(f"the compiled IDA path cannot run this system: {verdict.reason}")
    policy = dict(event_policy or {})
    names, _, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    stops = [policy.get(nm, "stop") == "stop" for nm in names]
    mass = system.mass
    if y0 is None:
        y, yp = system.initial_state()
    else:
        y = np.array(y0, float)
        yp = system.rhs(0.0, y) * mass if yp0 is None else np.array(yp0, float)
    edges = [0.0, *system.breakpoints(t_end), t_end]
    outs = np.linspace(0.0, t_end, 1001) if output_times is None else np.asarray(output_times, float)
    spans = [(a, b, np.array([a, *outs[(outs > a) & (outs < b)], b])) for a, b in zip(edges[:-1], edges[1:])
             if b - a > 0.0]
    rows = 1 + sum(len(tspan) - 1 for _, _, tspan in spans)
    T, Y, YP = np.empty(rows), np.empty((rows, system.n)), np.empty((rows, system.n))
    T[0], Y[0], YP[0] = 0.0, y, yp
    stats = dict(steps=0, residual_evaluations=0, jacobian_evaluations=0, integration_intervals=0, restarts=0)
    events: list[tuple[str, float, np.ndarray]] = []
    stopped = False
    wall0 = time.perf_counter()
    solver = _Solver(system, tol, storage, max_order, max_step, first_step, names, dirs)
    solver.max_num_steps = max_num_steps
    tret = np.zeros(1)
    row = 0  # the last row written
    try:
        lib, mem = solver.lib, solver.mem.value
        for a, b, tspan in spans:
            stats["integration_intervals"] += 1
            if a > 0.0:
                stats["restarts"] += 1
                y = Y[row]
                yp = system.rhs(a, y) * mass  # consistent derivative after the corner (solve.integrate)
            solver.start(a, y, yp)
            solver._check(lib.IDASetStopTime(solver.mem, b), "IDASetStopTime")
            # rows row+1 .. row+len(tspan)-1 hold tspan[1:]: a window whose row 0 is the segment's start
            window_t, window_y, window_yp = tspan, Y[row:row + len(tspan)], YP[row:row + len(tspan)]
            k = 1
            while True:
                k, flag = _drive_outputs(lib.fn, mem, window_t, k, window_y, window_yp, solver.vy,
                                         solver.vyp, tret)
                if flag < 0:
                    raise _failure(system, solver, flag, float(tret[0]), window_y[k], voltage_of)
                if flag != IDA_ROOT_RETURN:
                    break
                fired = [r for r, hit in enumerate(solver.root_info()) if hit]
                events += [(names[r], float(tret[0]), window_y[k].copy()) for r in fired]
                if any(stops[r] for r in fired):  # the row holds the state at the event: keep it, end here
                    T[row + k] = tret[0]
                    k += 1
                    stopped = True
                    break
            last = k - 1 if stopped else k  # rows before it hold the output times (IDA returns them exactly)
            T[row + 1:row + last] = tspan[1:last]
            lib.IDAClearStopTime(solver.mem)
            stats["steps"] += solver.counter("NumSteps")
            stats["residual_evaluations"] += solver.counter("NumResEvals")
            stats["jacobian_evaluations"] += solver.counter("NumJacEvals")
            row += k - 1
            if stopped:
                break
    finally:
        step_attempts = int(solver.ud.cnt[K.C_TDISTINCT])
        solver.free()
    stats.update(wall_time_s=time.perf_counter() - wall0, step_attempts=step_attempts, stopped=stopped,
                 events=events)
    T, Y, YP = T[:row + 1], Y[:row + 1], YP[:row + 1]
    if not np.isfinite(Y.sum()) and not np.all(np.isfinite(Y)):
        bad = int(np.argmax(~np.all(np.isfinite(Y), axis=1)))
        raise SolverError("the solution became non-finite", float(T[bad]),
                          {"stretch": float(Y[max(bad - 1, 0), system.iL] + system.lam0)},
                          "the state left its physical domain; tighten rtol or check the events")
    return T, Y, YP, stats


def _failure(system, solver: _Solver, flag: int, t: float, y: np.ndarray, voltage_of) -> SolverError:
    name = solver.lib.IDAGetReturnFlagName(flag)
    name = name.decode() if name else f"flag {flag}"
    state = {"stretch": float(y[system.iL] + system.lam0)}
    if voltage_of is not None:
        state["terminal_voltage_V"] = float(voltage_of(t, y))
    return SolverError(f"IDA failed: {name} (status {flag})", t, state, _HINTS.get(flag, "see the SUNDIALS message"))
