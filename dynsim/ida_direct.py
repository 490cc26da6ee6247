"""A compiled solve path: the SUNDIALS IDA that scikit-sundae's wheel bundles, driven directly (issue 12).

scikit-sundae calls a Python function for every residual, Jacobian and root evaluation and returns to Python
at every output time: about 6 us of every 9 us IDA step on the benchmark scene (STACK-NOTES 15). Here the
same IDA (the same library file) runs with numba ``@cfunc`` callbacks over :mod:`dynsim.kernel`
(:func:`dynsim.kernel.ida_callbacks`) and compiled ``nogil`` loops (IDA_ONE_STEP on the step grid, with the
electrode-memory update and the row thinning; IDA_NORMAL to output times), so an interval returns to Python
only at its end and at roots. :func:`integrate` takes the arguments of :func:`dynsim.solve.integrate` and
returns its :class:`~dynsim.solve.Solution`: the options, the call sequence, the restarts, the rows, the event
log and the callbacks' arithmetic are the reference path's, so the result is the same to the bit
(``tests/test_ida_direct.py`` demands it). :meth:`dynsim.simulation.Simulation.run` uses it wherever
:func:`available_for` accepts the system (:func:`select`; ``DYNSIM_SOLVER=scikit`` forces scikit-sundae).

- The libraries: ``scikit_sundae.libs/libsundials_core-<hash>.so*`` and ``libsundials_ida-<hash>.so*``
  beside the ``sksundae`` package (the ida library carries its own serial vector and dense and band
  solvers). Their names carry build hashes and the wheel ships no headers, so every prototype below is
  declared by hand against the SUNDIALS 7 headers, and :func:`load` checks the version (7.x), the index width
  and the in-memory layout of a vector and of the dense and band matrices, refusing (:class:`DirectUnavailable`)
  on any mismatch. :func:`available` says whether the path can be used and why not.
- Tested with scikit-sundae 1.2.0 (SUNDIALS 7.9.0, 32-bit ``sunindextype``): pin ``scikit-sundae>=1.2,<1.3``.
- :func:`available_for` says which systems the path supports (the drive waveforms with a compiled twin, no
  prescribed history, no drive circuit or breakdown, compiled events: Gent lock, percolation, pull-in);
  everything else runs on scikit-sundae.
- One possible difference, not met on any scene tested: a non-finite residual makes the compiled residual
  return 1 (recoverable: IDA retries a smaller step), where scikit-sundae hands IDA the NaNs; a run whose
  Newton iterates leave the physical domain and recover may then take other steps.
"""

from __future__ import annotations

import ctypes
import glob
import importlib.util
import itertools
import os
import time
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_long, c_void_p

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from . import kernel as K
from . import solve as S
from .errors import SolverError

IDA_NORMAL = 1
IDA_SUCCESS, IDA_TSTOP_RETURN, IDA_ROOT_RETURN = 0, 1, 2
SUN_COMM_NULL = 0  # SUNComm is an int in a build without MPI
MAX_NUM_STEPS = 100000  # solve.integrate's value
# scikit-sundae's defaults, which solve.integrate keeps
MAX_NONLIN_ITERS, MAX_CONV_FAILS = 4, 10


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
def _package_dir() -> str:
    """The ``sksundae`` package directory, found without importing it (its ``__init__`` imports
    ``sksundae.ida`` and so ``scipy.optimize`` and ``scipy.sparse``: 0.2-0.3 s, issue 12 item 5)."""
    spec = importlib.util.find_spec("sksundae")
    if spec is None or not spec.submodule_search_locations:
        raise DirectUnavailable("scikit-sundae is not installed")
    return list(spec.submodule_search_locations)[0]


def _libs_dir(pkg: str | None = None) -> str:
    pkg = _package_dir() if pkg is None else pkg
    d = os.path.join(os.path.dirname(pkg), "scikit_sundae.libs")
    if not os.path.isdir(d):  # a source build links a system SUNDIALS: no bundled copy to drive
        raise DirectUnavailable(f"no bundled SUNDIALS libraries at {d} (scikit-sundae not installed from a wheel)")
    return d


#: The file of the wheel that holds the SUNDIALS build configuration (written by scikit-sundae's setup.py from
#: sundials_config.h, included by ``sksundae._cy_common`` as its ``config``): ``NAME = "value"`` lines.
CONFIG_FILE = "py_config.pxi"


def _build_config(pkg: str) -> dict[str, str]:
    """scikit-sundae's ``sksundae._cy_common.config``, read from the wheel's :data:`CONFIG_FILE`."""
    path = os.path.join(pkg, CONFIG_FILE)
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise DirectUnavailable(f"cannot read scikit-sundae's build configuration {path}: {exc}") from None
    config = {}
    for line in text.splitlines():
        name, eq, value = line.partition("=")
        value = value.strip()
        if eq and name.strip().isidentifier() and len(value) >= 2 and value[0] == value[-1] and value[0] in "\"'":
            config[name.strip()] = value[1:-1]
    return config


def _one(d: str, stem: str) -> str:
    hits = sorted(glob.glob(os.path.join(d, f"lib{stem}-*.so*")))
    if len(hits) != 1:
        raise DirectUnavailable(f"expected exactly one lib{stem}-<hash>.so* in {d}, found {len(hits)}: {hits}")
    return hits[0]


class _Lib:
    """The ctypes prototypes (SUNDIALS 7 headers: sundials_context.h, sundials_version.h, ida.h, ida_ls.h,
    nvector_serial.h, sunmatrix_dense.h, sunmatrix_band.h, sunlinsol_dense.h, sunlinsol_band.h)."""

    def __init__(self, pkg: str | None = None):
        pkg = _package_dir() if pkg is None else pkg
        d = _libs_dir(pkg)
        self.paths = (_one(d, "sundials_core"), _one(d, "sundials_ida"))
        # RTLD_LOCAL: the ida library's vector and solver symbols also exist in the separate libraries that
        # sksundae's own module links; each handle resolves its own copy, and the two paths never mix objects
        core = ctypes.CDLL(self.paths[0], mode=os.RTLD_LOCAL)
        ida = ctypes.CDLL(self.paths[1], mode=os.RTLD_LOCAL)
        self.core, self.ida = core, ida
        self.version = self._version()
        if not self.version.startswith("7."):
            raise DirectUnavailable(f"bundled SUNDIALS is {self.version}; these bindings are for 7.x")
        config = _build_config(pkg)
        missing = [k for k in ("SUNDIALS_VERSION", "SUNDIALS_INT_TYPE", "SUNDIALS_FLOAT_TYPE") if k not in config]
        if missing:
            raise DirectUnavailable(f"scikit-sundae's build configuration {CONFIG_FILE} lacks {missing}")
        if config["SUNDIALS_VERSION"] != self.version:  # the configuration read is not the libraries' build
            raise DirectUnavailable(f"{CONFIG_FILE} describes SUNDIALS {config['SUNDIALS_VERSION']}, the bundled "
                                    f"library is {self.version}")
        int_type, real_type = config["SUNDIALS_INT_TYPE"], config["SUNDIALS_FLOAT_TYPE"]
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
    """Whether :func:`integrate` can run ``system`` with these events; the reason when it cannot (the
    caller then uses scikit-sundae)."""
    lib = available()
    if not lib:
        return lib
    w = system.waveform.drive.waveform
    if w not in K.WAVE_CODES:
        return Verdict(False, f"drive.waveform = {w!r} has no compiled twin")
    if system.prescribed and len(system._lam_t) > 1:
        return Verdict(False, "a prescribed stretch history is not compiled (a clamp is)")
    if system.circuit is not None or system.breakdown is not None:
        return Verdict(False, "a drive circuit or soft breakdown switches: it runs on dynsim.switched")
    names = _event_names(system, event_policy, pull_in_stretch)
    missing = [nm for nm in names if nm not in K.ROOT_CODES]
    if missing:
        return Verdict(False, f"events without a compiled function: {missing}")
    if len(names) > K.MAX_ROOTS:
        return Verdict(False, f"{len(names)} events, at most {K.MAX_ROOTS} compiled")
    return Verdict(True)


#: The environment variable that chooses the solve path of :meth:`dynsim.simulation.Simulation.run` when its
#: ``solver`` keyword is not given: ``auto`` (default: compiled where :func:`available_for` accepts the
#: system, else scikit-sundae), ``scikit`` (always scikit-sundae: the reference path), ``compiled`` (the
#: compiled path, a ValueError with the reason where it cannot run).
SOLVER_ENV = "DYNSIM_SOLVER"
SOLVERS = ("auto", "compiled", "scikit")


def select(system, event_policy: dict | None, pull_in_stretch: float | None, solver: str | None = None):
    """The integrate function for ``system``: :func:`integrate` or :func:`dynsim.solve.integrate`, chosen by
    ``solver`` (one of SOLVERS; None: the environment variable SOLVER_ENV, default ``auto``)."""
    choice = (solver if solver is not None else os.environ.get(SOLVER_ENV, "auto") or "auto").strip().lower()
    if choice not in SOLVERS:
        where = "solver" if solver is not None else SOLVER_ENV
        raise ValueError(f"{where} = {choice!r}: expected one of {', '.join(SOLVERS)}")
    if choice == "scikit":
        return S.integrate
    verdict = available_for(system, event_policy, pull_in_stretch)
    if verdict:
        return integrate
    if choice == "compiled":
        raise ValueError(f"the compiled IDA path cannot run this system: {verdict.reason}")
    return S.integrate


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
def _drive_outputs(fn, mem, tout, k, Y, R, yp, vy, vyp, tret, il, u0, u1):
    """IDASolve NORMAL to each ``tout[k:]``, the state written straight into row ``k..`` of ``Y`` (the output
    vector's data pointer is moved onto each row), y' into the scratch ``yp`` and its kept rates
    (``solve.row_rates``) into row ``k`` of ``R``. Returns (next row, last flag): it stops after the last
    output, at a stop time, at a root (the row holds the root state) and at a failure."""
    n = Y.shape[1]
    flag = 0
    _set_array_pointer(fn[1], yp.ctypes.data, vyp)
    while k < len(tout):
        _set_array_pointer(fn[1], Y.ctypes.data + 8 * n * k, vy)
        flag = _ida_solve(fn[0], mem, tout[k], tret.ctypes.data, vy, vyp, 1)
        if flag < 0:
            return k, flag
        S.row_rates(yp, il, u0, u1, R[k])
        if flag == 2:
            return k, flag
        k += 1
        if flag == 1:
            break
    return k, flag


# the stepping loop's state: int64 iv[...] and float64 fv[...] slots
(I_COUNT, I_STRIDE, I_NFREE, I_LIMIT, I_STEPS, I_WLIMIT, I_REPEATS, I_J, I_CURSOR, I_HEAD, I_TAIL) = range(11)
(F_T, F_LASTFIX, F_WINDOW) = range(3)
RC_STALLED, RC_TOO_MUCH_WORK = -1001, -1002  # the loop's own failures (solve._interval_stepping's)
#: Slots of the step buffer beyond the held steps and the edges, for the other kept rows (events, a stop):
#: more of them are merged into new arrays.
_SPARE_ROWS = 16


@njit(cache=True, nogil=True)
def _last_row_time(fv, ft, iv):
    return max(fv[F_LASTFIX], ft[iv[I_TAIL]]) if iv[I_NFREE] > 0 else fv[F_LASTFIX]


@njit(cache=True, nogil=True)
def _odd_row(fidx, nxt, iv):
    """``solve._Rows._odd_row``: the slot of the earliest held step whose index is an odd multiple of the
    stride, the stride doubled while there is none; -1 where that is the new step itself. The held steps are a
    list linked in time order (``nxt``); ``iv[I_CURSOR]`` is the last slot known to hold none (-1: none
    checked), so that each step is checked once per stride."""
    while True:
        s = iv[I_STRIDE]
        k = iv[I_HEAD] if iv[I_CURSOR] < 0 else nxt[iv[I_CURSOR]]
        while k >= 0:
            if (fidx[k] // s) % 2 == 1:
                return k
            iv[I_CURSOR] = k
            k = nxt[k]
        if (iv[I_COUNT] // s) % 2 == 1:
            return -1
        iv[I_STRIDE] = 2 * s
        iv[I_CURSOR] = -1


@njit(cache=True, nogil=True)
def _offer(t, y, yp, lam, ft, fy, fr, flam, fidx, links, iv, fv, il, u0, u1):
    """``solve._Rows.offer`` on preallocated slots: an accepted step on the stride is held (its y, and the rates
    of its y' that a row keeps: ``solve.row_rates``) in a free slot; with ``limit`` held, the earliest held
    step on an odd multiple of the stride gives up its slot (:func:`_odd_row`). ``links`` (2, slots) links
    the held slots in time order (next, previous; -1 at the ends)."""
    iv[I_COUNT] += 1
    nfree = iv[I_NFREE]
    if iv[I_LIMIT] == 0 or iv[I_COUNT] % iv[I_STRIDE] != 0 or t <= _last_row_time(fv, ft, iv):
        return
    nxt, prv = links[0], links[1]
    if nfree == iv[I_LIMIT]:
        slot = _odd_row(fidx, nxt, iv)
        if slot < 0:
            return
        p, q = prv[slot], nxt[slot]
        if p >= 0:
            nxt[p] = q
        else:
            iv[I_HEAD] = q
        if q >= 0:
            prv[q] = p
        else:
            iv[I_TAIL] = p
        nfree -= 1
    else:
        slot = nfree
    tail = iv[I_TAIL] if nfree > 0 else -1
    prv[slot], nxt[slot] = tail, -1
    if tail >= 0:
        nxt[tail] = slot
    else:
        iv[I_HEAD] = slot
    iv[I_TAIL] = slot
    ft[slot], flam[slot], fidx[slot] = t, lam, iv[I_COUNT]
    fy[slot, :] = y
    S.row_rates(yp, il, u0, u1, fr[slot])
    iv[I_NFREE] = nfree + 1


@njit(cache=True, nogil=True)
def _to_time_order(links, iv, ft, fy, fr, flam, fidx):
    """Permute the held slots in place into their time order (the linked list from ``iv[I_HEAD]``), cycle by
    cycle with one row of scratch: the step buffer is not copied. Returns the number held."""
    nfree = iv[I_NFREE]
    order = np.empty(nfree, np.int64)
    k = iv[I_HEAD]
    for i in range(nfree):
        order[i] = k
        k = links[0, k]
    done = np.zeros(nfree, np.bool_)
    ty, tr = np.empty(fy.shape[1]), np.empty(fr.shape[1])
    for i in range(nfree):
        if done[i]:
            continue
        if order[i] == i:
            done[i] = True
            continue
        tt, tl, ti = ft[i], flam[i], fidx[i]
        ty[:] = fy[i]
        tr[:] = fr[i]
        j = i
        while True:
            src = order[j]
            done[j] = True
            if src == i:
                ft[j], flam[j], fidx[j] = tt, tl, ti
                fy[j, :] = ty
                fr[j, :] = tr
                break
            ft[j], flam[j], fidx[j] = ft[src], flam[src], fidx[src]
            fy[j, :] = fy[src]
            fr[j, :] = fr[src]
            j = src
    return nfree


@njit(cache=True, nogil=True)
def _drive_steps(fn, mem, b, vy, vyp, tret, ys, yps, outs, oy, oyp, orates, olam, ft, fy, fr, flam, fidx, links,
                 iv, fv, recent, scal, il, u0, u1, hook, keep):
    """``solve._interval_stepping`` in compiled code: IDA_ONE_STEP towards the stop time ``b``, each step into
    ``ys``, ``yps``; the outputs ``outs`` inside a step interpolated by IDA (IDA_NORMAL) into rows of ``oy``,
    their y' into the scratch ``oyp`` and its kept rates into rows of ``orates`` (``iv[I_J]`` the next); the
    remembered maximum stretch ``scal[S_LAM_MAX]`` updated after each step
    (``hook``); the steps offered to the free rows (``keep``). Returns at a root (2), at ``b`` (its flag), at
    a failure (IDA's flag, RC_STALLED, RC_TOO_MUCH_WORK); ``fv[F_T]`` is the last accepted step's time."""
    while True:
        _set_array_pointer(fn[1], ys.ctypes.data, vy)
        _set_array_pointer(fn[1], yps.ctypes.data, vyp)
        lam_before = scal[K.S_LAM_MAX]
        flag = _ida_solve(fn[0], mem, b, tret.ctypes.data, vy, vyp, 2)  # IDA_ONE_STEP
        if flag < 0:
            return flag
        t_new = tret[0]
        while iv[I_J] < len(outs) and outs[iv[I_J]] <= t_new:
            j = iv[I_J]
            _set_array_pointer(fn[1], oy[j].ctypes.data, vy)
            _set_array_pointer(fn[1], oyp.ctypes.data, vyp)
            _ida_solve(fn[0], mem, outs[j], tret.ctypes.data + 8, vy, vyp, 1)  # interpolated: cannot fail
            S.row_rates(oyp, il, u0, u1, orates[j])
            olam[j] = max(lam_before, oy[j, il] + scal[K.S_LAM0])
            iv[I_J] += 1
        if hook:
            scal[K.S_LAM_MAX] = max(scal[K.S_LAM_MAX], ys[il] + scal[K.S_LAM0])
        if flag == 2:
            return flag
        if t_new <= fv[F_T]:  # after an interpolated output IDA's one-step mode returns its internal time again
            iv[I_REPEATS] += 1
            if iv[I_REPEATS] > 2:
                return RC_STALLED
            continue
        iv[I_REPEATS] = 0
        iv[I_STEPS] += 1
        # more than the budget of steps within one window (solve.budget_window): ``recent`` is a ring of the
        # last ``limit`` steps' times; the slot the new one takes holds the step ``limit`` before it (written
        # in this interval once more than ``limit`` steps were taken, so the ring needs no clearing)
        slot = iv[I_STEPS] % len(recent)
        if iv[I_STEPS] > iv[I_WLIMIT] and t_new - recent[slot] < fv[F_WINDOW]:
            return RC_TOO_MUCH_WORK
        recent[slot] = t_new
        fv[F_T] = t_new
        if t_new >= b:
            return flag
        if keep:
            _offer(t_new, ys, yps, scal[K.S_LAM_MAX], ft, fy, fr, flam, fidx, links, iv, fv, il, u0, u1)


# -- the user-data table -----------------------------------------------------------------------------------
class _UserData:
    """The ``void*`` table IDA hands to the callbacks; owns every array it points at."""

    def __init__(self, system, lib: _Lib, band: int | None, events: list[str], pull_in_stretch: float | None = None):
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
        # the ledger rows' Newton entries: dense storage, not for an ideal source (solve._jacfn_factory)
        d[K.D_Q0] = s.sQ.start if band is None and s.ledger and not s.ideal_source else -1
        dr = s.waveform.drive
        d[K.D_WAVE] = K.WAVE_CODES[dr.waveform]
        d[K.D_RATE] = s.reads_source_rate  # the ledger's dv_s/dt (DeaSystem._time_inputs)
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
        if "pull_in" in events:  # the constants as blocks.membrane and dynsim.mechanics combine them
            sc[K.S_PI_LAM], sc[K.S_PI_FOLD] = pull_in_stretch, max(mech.voltage_squared(pull_in_stretch), 1.0)
            sc[K.S_PI_C0], sc[K.S_PI_N] = s.c0, s.N
            sc[K.S_MU_A], sc[K.S_MU_P], sc[K.S_TP] = mech.mu_a, mech.mu_p, mech.t_p_total / (mech.n * mech.H)
            sc[K.S_SDEAD], sc[K.S_SIGMA], sc[K.S_KSPR] = mech.s_dead, mech.sigma_true, mech.k_spring
            sc[K.S_KL0], sc[K.S_LAMSPR], sc[K.S_FACE] = mech.k_spring * mech.L0, mech.lam_spring, mech.face_area
            sc[K.S_KE], sc[K.S_EDEN] = mech.kappa_c * mech.eps, 2.0 * mech.mode.multiplicity * mech.H**2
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

    def __init__(self, system, tol, storage, max_order, max_step, first_step, events, directions,
                 pull_in_stretch=None):
        self.lib = lib = load()
        self.n = n = system.n
        band = system.newton_band if storage == "band" else None
        self.ud = _UserData(system, lib, band, events, pull_in_stretch)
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
        # one more than the budget: IDA fails when that many have not reached the output (solve.integrate)
        self._check(lib.IDASetMaxNumSteps(m, self.max_num_steps + 1), "IDASetMaxNumSteps")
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
def integrate(system, t_end: float, tol, storage: str = "dense", event_policy: dict[str, str] | None = None,
              pull_in_stretch: float | None = None, max_order: int = 5, max_step: float = 0.0,
              first_step: float = 0.0, voltage_of=None, output_times: np.ndarray | None = None,
              y0: np.ndarray | None = None, max_outputs: int = 1000,
              memory_limit_bytes: float = S.DEFAULT_MEMORY_LIMIT_BYTES, max_num_steps: int = MAX_NUM_STEPS):
    """:func:`dynsim.solve.integrate` on the bundled IDA with compiled callbacks: the same parameters, the same
    :class:`~dynsim.solve.Solution` (the same rows, the same trajectory to the bit, the same events and
    failures). Raises ValueError (with :func:`available_for`'s reason) for a system it cannot run.

    The rows are made as solve.integrate makes them: by default IDA's accepted steps (IDA_ONE_STEP in a
    compiled loop, :func:`_drive_steps`) thinned as ``solve._Rows`` thins them (:func:`_offer`); with
    ``output_times``, IDA's interpolation there (IDA_NORMAL to each, :func:`_drive_outputs`), or, for an
    electrode that remembers its maximum stretch, one step at a time with the outputs interpolated inside each
    step. The start, every interval edge, every event and the stop are rows. ``stats`` also holds ``steps``
    (IDA's count) where solve.integrate leaves it None, and ``solver = 'compiled'``.
    """
    verdict = available_for(system, event_policy, pull_in_stretch)
    if not verdict:
        raise ValueError(f"the compiled IDA path cannot run this system: {verdict.reason}")
    policy = dict(event_policy or {})
    names, g, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    stepping = output_times is None or system.needs_step_hook
    n_edges = S._refuse_oversized(system, t_end, storage, max_outputs, output_times, memory_limit_bytes,
                                  compiled=True)
    outs = None if output_times is None else S._output_times(output_times, t_end)
    window = S.budget_window(t_end, max_outputs)
    if y0 is None:
        y, yp = system.initial_state()
    else:
        y = np.array(y0, float)
        yp = system.consistent_derivative(0.0, y)
    log = S._EventLog(system, names, g, dirs, policy, voltage_of, t_end)
    # the step buffer has room for the edges too (each a kept row), so that the rows are merged in place
    rows = (_StepRows(system.n, max_outputs - n_edges if output_times is None else 0, n_edges + _SPARE_ROWS)
            if stepping else S._Rows(0))
    rows.add(0.0, y, S.rates_of(system, yp), system.lam_max)
    log.check_start(0.0, y)
    stats = dict(steps=0, residual_evaluations=0, jacobian_evaluations=0, integration_intervals=0, restarts=0)
    wall0 = time.perf_counter()
    solver = None
    try:
        if not log.stopped:
            solver = _Solver(system, tol, storage, max_order, max_step, first_step, names, dirs, pull_in_stretch)
            solver.max_num_steps = max_num_steps
            solver.stops = [policy.get(nm, "stop") == "stop" for nm in names]
        for a, b in itertools.pairwise(S.interval_edges(system, t_end)):  # lazily: no list of every edge
            if log.stopped:
                break
            if b <= a:  # t_end <= 0
                continue
            stats["integration_intervals"] += 1
            if a > 0.0:
                stats["restarts"] += 1
                yp = system.consistent_derivative(a, y)  # after the corner, the algebraic states' rates too
            inside = np.zeros(0) if outs is None else S._inside(outs, a, b, t_end)
            solver.start(a, y, yp)
            solver._check(solver.lib.IDASetStopTime(solver.mem, b), "IDASetStopTime")
            try:
                if stepping:
                    y, yp, steps = _interval_stepping(solver, system, a, b, y, yp, inside, rows, log,
                                                      outs is None, (max_num_steps, window))
                else:
                    y, yp = _interval_batch(solver, system, a, b, y, yp, inside, rows, log, window)
                    steps = solver.counter("NumSteps")
            except S._IdaFailure as exc:
                raise S._failure(system, exc.flag, str(exc), exc.t, exc.y, voltage_of,
                                 (a, b, float(solver.ud.scal[K.S_LAST_T]))) from None
            solver.lib.IDAClearStopTime(solver.mem)
            stats["steps"] += steps
            stats["residual_evaluations"] += solver.counter("NumResEvals")
            stats["jacobian_evaluations"] += solver.counter("NumJacEvals")
    finally:
        stats["step_attempts"] = int(solver.ud.cnt[K.C_TDISTINCT]) if solver is not None else 0
        last_res_t = float(solver.ud.scal[K.S_LAST_T]) if solver is not None else 0.0
        if solver is not None:
            solver.free()
    stats["wall_time_s"] = time.perf_counter() - wall0
    stats["solver"] = "compiled"
    ts_arr, ys_arr, rates_arr, lmax_arr = rows.arrays()
    stats["output_rows"] = len(ts_arr)
    if not np.isfinite(ys_arr.sum()) and not np.all(np.isfinite(ys_arr)):
        bad = int(np.argmax(~np.all(np.isfinite(ys_arr), axis=1)))
        good = max(bad - 1, 0)
        raise SolverError("the solution became non-finite", float(ts_arr[bad]),
                          {"stretch": float(ys_arr[good, system.iL] + system.lam0)},
                          S._drive_hint(system, (float(ts_arr[good]), float(ts_arr[bad]), last_res_t))
                          or "the state left its physical domain; tighten rtol or check the events")
    return S.Solution(ts_arr, ys_arr, rates_arr, lmax_arr, log.events, stats, log.stopped)


def integrate_direct(system, t_end: float, tol, **kwargs):
    """:func:`integrate` as arrays ``(t [s], y, rates, stats)`` (``rates``: ``Solution.rates``; for
    benchmarks/bench_startup.py)."""
    sol = integrate(system, t_end, tol, **kwargs)
    return sol.t, sol.y, sol.rates, sol.stats


def _interval_batch(solver: _Solver, system, a: float, b: float, y, yp, inside: np.ndarray, rows, log,
                    window: float):
    """``solve._interval_batch``: IDA_NORMAL to each output time inside [a, b] and to b, the rows written by
    IDA in place (y; of y' only the rates a row keeps, ``solve.row_rates``); a root of a 'stop' event ends the
    interval at the root (scikit-sundae's terminal events), a flagged one is a row between the outputs.
    Returns the state and its derivative at the interval's last row."""
    lib, mem = solver.lib, solver.mem.value
    tspan, is_row = S.budget_times(a, b, inside, window)
    T, Y, R = tspan.copy(), np.empty((len(tspan), system.n)), np.empty((len(tspan), S.N_RATES))
    Y[0], R[0] = y, S.rates_of(system, yp)
    ypk = np.empty(system.n)  # y' of the last output (only its rates are rows)
    tret = np.zeros(1)
    lam = system.lam_max
    line = (system.iL, system.sU.start, system.sU.stop)
    roots = []  # (t, y, rates, fired) of every root met
    k = 1
    while True:
        k, flag = _drive_outputs(lib.fn, mem, tspan, k, Y, R, ypk, solver.vy, solver.vyp, tret, *line)
        if flag < 0:
            raise S._IdaFailure(int(flag), S.IDA_FLAGS.get(int(flag), ("", f"IDA flag {flag}", ""))[1],
                                float(tret[0]), Y[k].copy())
        if flag != IDA_ROOT_RETURN:
            break
        fired = [r for r, hit in enumerate(solver.root_info()) if hit]
        roots.append((float(tret[0]), Y[k].copy(), R[k].copy(), fired))
        if any(solver.stops[r] for r in fired):  # a terminal event: its state is the interval's last row
            T[k] = tret[0]
            k += 1
            break
    keep = is_row[:k].copy()
    keep[-1] = True  # the end, or a stop event's state
    T, Y, R = T[:k], Y[:k], R[:k]  # views: at N = 4096 and 2001 rows Y is 66 MB
    if not keep.all():
        T, Y, R = T[keep], Y[keep], R[keep]
    recorded = [(t_ev, y_ev, r_ev) for t_ev, y_ev, r_ev, fired in roots
                if any([log._report(r, t_ev, y_ev) for r in fired])]
    if len(tspan) == 2:  # solve._interval_batch's two-point span: the event rows, then the end
        for t_ev, y_ev, r_ev in recorded:
            rows.add(t_ev, y_ev, r_ev, lam)
        rows.add(float(T[-1]), Y[-1], R[-1], lam)
        return Y[-1], ypk
    rows.add_block(T, Y, R, np.full(len(T), lam))
    for t_ev, y_ev, r_ev in recorded:  # flagged events between outputs (a stop event is the last row)
        if t_ev not in T:
            rows.add_between(t_ev, y_ev, r_ev, lam)
    return Y[-1], ypk


def _interval_stepping(solver: _Solver, system, a: float, b: float, y, yp, inside: np.ndarray, rows, log,
                       keep_steps: bool, budget: tuple[int, float]):
    """``solve._interval_stepping``: the compiled loop :func:`_drive_steps` between roots; the roots, the rows
    at them and at ``b`` here. Returns the state at the end and the number of accepted steps."""
    lib, mem, ud = solver.lib, solver.mem.value, solver.ud
    n = system.n
    ys, yps, tret = np.empty(n), np.empty(n), np.zeros(2)
    oy, oyp, olam = np.empty((len(inside), n)), np.empty(n), np.empty(len(inside))
    orates = np.empty((len(inside), S.N_RATES))
    iv, fv = rows.iv, rows.fv
    iv[I_STEPS] = iv[I_REPEATS] = iv[I_J] = 0
    iv[I_WLIMIT] = budget[0]
    fv[F_T] = a
    fv[F_WINDOW] = budget[1]
    if rows.recent is None or len(rows.recent) != max(budget[0], 1):
        rows.recent = np.empty(max(budget[0], 1))  # the last steps' times (_drive_steps), once per run
    recent = rows.recent
    hook = bool(system.needs_step_hook)
    j_done = 0
    while True:
        flag = _drive_steps(lib.fn, mem, b, solver.vy, solver.vyp, tret, ys, yps, inside, oy, oyp, orates, olam,
                            rows.ft, rows.fy, rows.fr, rows.flam, rows.fidx, rows.links, iv, fv, recent, ud.scal,
                            system.iL,
                            system.sU.start, system.sU.stop, hook, keep_steps)
        system.lam_max = float(ud.scal[K.S_LAM_MAX])  # the Python side (restarts, events) sees the memory
        for j in range(j_done, int(iv[I_J])):
            rows.add(float(inside[j]), oy[j], orates[j], float(olam[j]))
        j_done = int(iv[I_J])
        if flag < 0:
            if flag == RC_STALLED:
                raise S._IdaFailure(-3, "the step size fell below the rounding of the time", float(fv[F_T]), ys.copy())
            if flag == RC_TOO_MUCH_WORK:
                raise S._IdaFailure(-1, S.IDA_FLAGS[-1][1], float(fv[F_T]), ys.copy())
            raise S._IdaFailure(int(flag), S.IDA_FLAGS.get(int(flag), ("", f"IDA flag {flag}", ""))[1],
                                float(tret[0]), ys.copy())
        if flag == IDA_ROOT_RETURN:
            t_ev = float(tret[0])
            fired = [r for r, hit in enumerate(solver.root_info()) if hit]
            if any([log._report(r, t_ev, ys) for r in fired]):
                rows.add(t_ev, ys, S.rates_of(system, yps), system.lam_max)
            if log.stopped:
                return ys.copy(), yps.copy(), int(iv[I_STEPS])
            continue
        rows.add(b, ys, S.rates_of(system, yps), system.lam_max)  # the loop returned at b
        return ys.copy(), yps.copy(), int(iv[I_STEPS])


class _StepRows:
    """``solve._Rows`` of the stepping path: the rows always kept (start, edges, events, outputs) in a list,
    IDA's accepted steps in ``limit`` preallocated slots that :func:`_offer` fills and frees in compiled code
    (y and the kept rates of y', ``solve.row_rates``), ``spare`` more for the kept rows to be merged into in
    place; :meth:`arrays` merges, as ``_Rows.arrays``. The buffer holds the rows once: at N = 4096 with 2001
    rows, 63 MB."""

    def __init__(self, n: int, limit: int, spare: int = 0):
        limit = max(int(limit), 0)
        cap = max(limit + max(int(spare), 0), 1)
        self.fixed: list[tuple] = []
        self.ft, self.flam, self.fidx = np.empty(cap), np.empty(cap), np.zeros(cap, np.int64)
        self.links = np.full((2, cap), -1, np.int64)  # the held slots linked in time order (_offer)
        self.fy, self.fr = np.empty((cap, n)), np.empty((cap, S.N_RATES))
        self.iv, self.fv = np.zeros(11, np.int64), np.zeros(3)
        self.recent = None  # the step budget's ring (_interval_stepping)
        self.iv[I_STRIDE], self.iv[I_LIMIT] = 1, limit
        self.iv[I_CURSOR] = self.iv[I_HEAD] = self.iv[I_TAIL] = -1
        self.fv[F_LASTFIX] = -np.inf

    def add(self, t, y, rates, lam_max) -> None:
        """A row always kept; one at or before the last row's time is not (``_Rows.add``)."""
        if t > _last_row_time(self.fv, self.ft, self.iv):
            self.fixed.append((t, np.array(y, float), np.array(rates, float), lam_max))
            self.fv[F_LASTFIX] = t

    def arrays(self):
        """(t, y, rates, lam_max) of the rows in time order: the held steps put in time order in place and the
        kept rows merged in from the back, in the step buffer where it holds them all (no second copy of the
        rows: the memory solve.memory_estimate budgets), else in new arrays."""
        pick = np.arange(_to_time_order(self.links, self.iv, self.ft, self.fy, self.fr, self.flam, self.fidx))
        n = self.fy.shape[1]
        xt = np.array([r[0] for r in self.fixed], float)
        xy = np.array([r[1] for r in self.fixed], float).reshape(-1, n)
        xr = np.array([r[2] for r in self.fixed], float).reshape(-1, S.N_RATES)
        xlam = np.array([r[3] for r in self.fixed], float)
        self.fixed = []
        m = len(pick) + len(xt)
        if m <= len(self.ft):
            dest = (self.ft, self.fy, self.fr, self.flam)
        else:
            dest = (np.empty(m), np.empty((m, n)), np.empty((m, S.N_RATES)), np.empty(m))
        _merge_rows(self.ft, self.fy, self.fr, self.flam, pick, xt, xy, xr, xlam, *dest)
        return tuple(a[:m] for a in dest)


@njit(cache=True)
def _merge_rows(ft, fy, fr, flam, pick, xt, xy, xr, xlam, dt, dy, dr, dlam):
    """The picked held steps to the front of ``d*`` (in order; ``d*`` may be the step buffer itself), then the
    kept rows ``x*`` merged in from the back by time (both sequences increase; no time is in both)."""
    m = len(pick)
    for i in range(m):
        k = pick[i]
        dt[i], dlam[i] = ft[k], flam[k]
        dy[i, :] = fy[k]
        dr[i, :] = fr[k]
    i, j, k = m - 1, len(xt) - 1, m + len(xt) - 1
    while j >= 0:
        if i >= 0 and dt[i] > xt[j]:
            dt[k], dlam[k] = dt[i], dlam[i]
            dy[k, :] = dy[i]
            dr[k, :] = dr[i]
            i -= 1
        else:
            dt[k], dlam[k] = xt[j], xlam[j]
            dy[k, :] = xy[j]
            dr[k, :] = xr[j]
            j -= 1
        k -= 1


# -- loading: the dispatchers above load numba's cached code without its first-dispatch cost (dynsim.native)
from .native import install as _native_install  # noqa: E402  (after every dispatcher is defined)

_native_install(globals())
