"""The one wrapper over ``sksundae.ida.IDA``: tolerances, storage, restarts, outputs, events, memory and the
failure policy.

- The integration restarts at every drive (and prescribed-stretch) breakpoint: IDA's error control assumes a
  smooth residual inside each integration interval. Every interval edge is an output row. The breakpoints
  are generated lazily and the intervals taken one at a time (:func:`interval_edges`): no list of them.
- Outputs, by default, are IDA's own accepted steps (its y there, and of its y' only the rates the outputs
  read: :func:`row_rates`, not a row of n derivatives), thinned uniformly in step index to
  at most ``max_outputs`` rows: IDA's steps are dense where the solution changes fast, so the rows resolve
  ringing, edges and a run that stops early. The start, every edge, every event and the stop are always
  rows. Given ``output_times``, the solution is returned there instead, interpolated by IDA itself (its
  interpolant has the order of its steps; a cubic Hermite through the steps was 10x less accurate in the
  current). An output time within rounding of an interval edge is the edge row (IDA refuses an output
  that close to its start: IDA_TOO_CLOSE).
- The step grid, and an electrode that remembers its maximum stretch, step one internal step at a time in
  Python (the memory is updated after each accepted step; the steps are counted); otherwise IDA's own loop
  runs in C.
- Tolerances come from accuracy targets on named outputs (``Tolerances``), per state.
- Before anything is allocated, the run's memory is estimated on its solve path (the stored rows and the
  Newton matrix: scikit-sundae's dense n x n Jacobian buffer, or the compiled path's band storage,
  :func:`newton_matrix_bytes`) and a run above ``memory_limit_bytes`` is refused with a SceneError naming
  the key that drives it.
- A failed step raises :class:`~dynsim.errors.SolverError` with the time, the state and a hint for every
  IDA return flag; a non-finite drive voltage is named as the cause. Nothing is returned truncated.
  Physical events (Gent lock, loss of percolation, pull-in) stop or are flagged as the scene says, are
  reported once per crossing with time, stretch and voltage, and are checked on the start state too.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import kernel
from .circuit import mna
from .errors import SceneError, SolverError
from .system import DeaSystem

#: Default of ``analysis.memory_limit_bytes``: 2 GiB.
DEFAULT_MEMORY_LIMIT_BYTES = 2.0 * 2**30
#: More restart edges than this is more than any run can take: each restarts IDA at order 1 and is a row
#: (measured 2-3 ms per interval of a square wave: 1e5 edges are minutes).
MAX_BREAKPOINTS = 10**5
#: Two times closer than this, relative to max(|t|, t_end), are the same time: IDA's root finding does not
#: resolve them (its tolerance is ~100 ulp), and it refuses an output within ~4 ulp of its start.
SAME_TIME = 1e3 * np.finfo(float).eps
# Bytes per stored row and state: y (8) held while integrating and once more when the rows are joined (the
# compiled step grid merges them in place in its buffer); per row: the time, the remembered stretch and
# the kept rates (RATE_*), twice; per row and segment: the per-segment arrays of
# ``TransientResult.segment_voltages_V`` (charge, voltage, fractions).
_BYTES_PER_ROW_STATE = 16
_BYTES_PER_ROW = 16 * (2 + 2)
_BYTES_PER_ROW_SEGMENT = 24
#: The derivatives a row keeps of IDA's y' (the outputs need no more of it; y' of every state was half of
#: a run's rows, 66 MB at N = 4096 with 2001 rows): column RATE_STRETCH is dlam/dt (the stretch rate of a
#: film whose stretch is algebraic), RATE_CHARGE is sum_j du_j/dt (the terminal current as the rate of the
#: total charge, C0 sum_j du_j/dt: dynsim/result.py).
RATE_STRETCH, RATE_CHARGE = 0, 1
N_RATES = 2


@dataclass
class Tolerances:
    """Per-state tolerances from accuracy targets (absolute floors in the outputs' units)."""

    rtol: float
    atol: np.ndarray


@dataclass
class Event:
    """A physical event met during a run."""

    name: str
    time_s: float
    stretch: float
    voltage_V: float
    action: str  # "stop" or "flag"
    message: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@njit(cache=True, nogil=True)
def row_rates(yp, il: int, u0: int, u1: int, out) -> None:
    """The rates a row keeps (``RATE_*``) of IDA's derivative ``yp`` [1/s, V/s] into ``out``: ``yp[il]`` and
    ``sum(yp[u0:u1])``, summed in order. Every solve path reduces its rows with this one function, so the
    paths' rates are equal to the bit where their y' is."""
    out[RATE_STRETCH] = yp[il]
    s = 0.0
    for j in range(u0, u1):
        s += yp[j]
    out[RATE_CHARGE] = s


@njit(cache=True, nogil=True)
def _block_rates(YP, il: int, u0: int, u1: int, out) -> None:
    for k in range(YP.shape[0]):
        row_rates(YP[k], il, u0, u1, out[k])


def rates_of(system: DeaSystem, yp: np.ndarray) -> np.ndarray:
    """The kept rates (:func:`row_rates`) of one derivative row ``yp`` (shape (n,): returns (N_RATES,)) or of
    rows (shape (k, n): returns (k, N_RATES))."""
    YP = np.ascontiguousarray(np.atleast_2d(np.asarray(yp, float)))
    out = np.empty((YP.shape[0], N_RATES))
    _block_rates(YP, system.iL, system.sU.start, system.sU.stop, out)
    return out[0] if np.ndim(yp) == 1 else out


@dataclass
class Solution:
    """The solution at the output rows (IDA's steps or the requested times) plus solver statistics."""

    t: np.ndarray
    y: np.ndarray
    rates: np.ndarray  # (rows, N_RATES): the derivatives each row keeps of IDA's y' (RATE_*: row_rates)
    lam_max: np.ndarray  # remembered maximum stretch at each row
    events: list[Event] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    stopped_early: bool = False
    switch_log: dict = field(default_factory=dict)  # {switch: [(time_s, on), ...]} of a drive circuit
    breakdown: dict | None = None  # spikes, fractions [(time_s, segment, active fraction)], population

_EVENT_TEXT = {
    "gent_lock": "the film reached 99 % of its Gent lock (I1 - 3 = 0.99 Jm)",
    "percolation_loss": "the electrode lost percolation (sheet resistance 1e4 x its rest value)",
    "pull_in": "pull-in: past the electromechanical instability with no relaxed equilibrium to hold it",
}

# Every IDA return flag (SUNDIALS 7.9 as shipped in scikit-sundae 1.2: include/ida/ida.h, names checked
# with the library's IDAGetReturnFlagName; -60 is the library's "tout too close to t0" of IDASolve, which
# scikit-sundae's message table lacks) -> (name, meaning, hint).
_CONV_HINT = ("tolerances too tight for the problem's conditioning (loosen rtol or the atol targets), or the "
              "state left its physical domain (check the events)")
IDA_FLAGS: dict[int, tuple[str, str, str]] = {
    -1: ("IDA_TOO_MUCH_WORK", "the maximum number of steps was taken before the next output",
         "too much work: a runaway (snap-through, lock), a drive much faster than the run (many periods), "
         "or analysis.max_step_s too small"),
    -2: ("IDA_TOO_MUCH_ACC", "the requested accuracy is below double precision",
         "loosen rtol or the absolute targets"),
    -3: ("IDA_ERR_FAIL", "the error test failed repeatedly or the step reached its minimum",
         "a discontinuity inside an integration interval, or the film ran away"),
    -4: ("IDA_CONV_FAIL", "Newton's iteration failed repeatedly or the step reached its minimum", _CONV_HINT),
    -5: ("IDA_LINIT_FAIL", "the linear solver's initialisation failed", "out of memory? lower analysis.segments"),
    -6: ("IDA_LSETUP_FAIL", "the Newton matrix could not be factored",
         "a singular Newton matrix: the state left its physical domain"),
    -7: ("IDA_LSOLVE_FAIL", "the linear solve failed unrecoverably", "the state left its physical domain"),
    -8: ("IDA_RES_FAIL", "the residual failed unrecoverably", "a non-finite residual: check the drive and the start"),
    -9: ("IDA_REP_RES_ERR", "repeated recoverable residual errors", "check the drive and the start state"),
    -10: ("IDA_RTFUNC_FAIL", "an event function failed", "the state left the events' domain"),
    -11: ("IDA_CONSTR_FAIL", "the inequality constraints could not be met", "the state left its physical domain"),
    -12: ("IDA_FIRST_RES_FAIL", "the residual failed at its first call",
          "check the start state and the drive at t = 0"),
    -13: ("IDA_LINESEARCH_FAIL", "the line search of the initial condition failed", "check the start state"),
    -14: ("IDA_NO_RECOVERY", "a recoverable residual or linear-solver error could not be recovered",
          "the state left its physical domain"),
    -15: ("IDA_NLS_INIT_FAIL", "the nonlinear solver's initialisation failed", "out of memory?"),
    -16: ("IDA_NLS_SETUP_FAIL", "the nonlinear solver's setup failed", _CONV_HINT),
    -17: ("IDA_NLS_FAIL", "the nonlinear solver failed", _CONV_HINT),
    -20: ("IDA_MEM_NULL", "IDA's memory is missing", "an internal error of dynsim: please report it"),
    -21: ("IDA_MEM_FAIL", "a memory allocation failed", "lower analysis.segments or analysis.output_points"),
    -22: ("IDA_ILL_INPUT", "an input to IDA is illegal",
          "an internal error of dynsim (an output time behind the solver, a non-positive tolerance): please report it"),
    -23: ("IDA_NO_MALLOC", "IDA was not initialised", "an internal error of dynsim: please report it"),
    -24: ("IDA_BAD_EWT", "an error weight is not positive", "a state became non-finite: check the drive and the start"),
    -25: ("IDA_BAD_K", "a derivative order out of range", "an internal error of dynsim: please report it"),
    -26: ("IDA_BAD_T", "an output time outside the last step", "an internal error of dynsim: please report it"),
    -27: ("IDA_BAD_DKY", "the output vector is missing", "an internal error of dynsim: please report it"),
    -28: ("IDA_VECTOROP_ERR", "a vector operation failed", "out of memory?"),
    -29: ("IDA_CONTEXT_ERR", "the SUNDIALS context failed", "an internal error of dynsim: please report it"),
    -60: ("IDA_TOO_CLOSE", "an output time within rounding of the start",
          "an internal error of dynsim (output times are kept clear of interval edges): please report it"),
    -99: ("IDA_UNRECOGNIZED_ERROR", "an unrecognised error inside IDA", "see the SUNDIALS message above"),
}


class _IdaFailure(Exception):
    """An IDA flag that scikit-sundae could not report (it raises ``KeyError(flag)`` for a flag missing from
    its message table, ``RuntimeError`` from its set-up calls)."""

    def __init__(self, flag: int | None, message: str, t: float | None = None, y: np.ndarray | None = None):
        super().__init__(message)
        self.flag, self.t, self.y = flag, t, y

    @classmethod
    def of(cls, res) -> "_IdaFailure":
        """From a failed scikit-sundae result (its time and state are the last ones IDA reached)."""
        t = np.atleast_1d(res.t)[-1]
        y = res.y if np.ndim(res.y) == 1 else res.y[-1]
        return cls(int(res.status), res.message, float(t), np.array(y, float))


def _ida(call, *args, **kwargs):
    """Call a scikit-sundae IDA method; its KeyError or RuntimeError becomes :class:`_IdaFailure`."""
    try:
        return call(*args, **kwargs)
    except KeyError as exc:
        flag = exc.args[0] if exc.args and isinstance(exc.args[0], (int, np.integer)) else None
        if flag is None:
            raise  # not scikit-sundae's flag look-up: a user function's own KeyError
        raise _IdaFailure(int(flag), IDA_FLAGS.get(int(flag), ("", "unknown flag", ""))[1]) from None
    except RuntimeError as exc:
        if not str(exc).startswith("IDA"):
            raise
        raise _IdaFailure(None, str(exc)) from None


# -- memory ---------------------------------------------------------------------------------------------
def breakpoint_count(system: DeaSystem, t_end: float) -> tuple[int, str, object]:
    """An upper bound of the number of restart edges in (0, t_end), computed without generating them, the
    scene key that sets it and that key's value. It counts what :meth:`DeaSystem.iter_breakpoints` yields
    (tests/test_solve.py checks the two against each other for every waveform)."""
    d, load = system.scene.drive, system.scene.load
    counts = {("drive.start_s", d.start_s): 0, ("drive.frequency_Hz", d.frequency_Hz): 0,
              ("drive.steps", d.steps): 0, ("drive.times_s", len(d.times_s)): 0, ("load.times_s", len(load.times_s)): 0}
    if d.waveform in ("step", "ramp"):
        counts[("drive.start_s", d.start_s)] = 2
    elif d.waveform == "square" and t_end > d.start_s:
        counts[("drive.frequency_Hz", d.frequency_Hz)] = 4 * math.ceil((t_end - d.start_s) * d.frequency_Hz)
    elif d.waveform == "staircase":
        counts[("drive.steps", d.steps)] = 2 * d.steps
    elif d.waveform == "pwl":
        counts[("drive.times_s", len(d.times_s))] = len(d.times_s)
    if system.prescribed and load.kind == "prescribed":
        counts[("load.times_s", len(load.times_s))] = len(load.times_s)
    key, value = max(counts, key=counts.get)
    return sum(counts.values()), key, value




def newton_matrix_bytes(n: int, storage: str, band: int, compiled: bool) -> float:
    """Bytes of the Newton matrix of an ``n``-state system with half-bandwidth ``band`` on a solve path.

    scikit-sundae (``compiled`` False) hands ``jacfn`` a dense n x n array on every path, band included
    (measured: the whole array is resident after the first Jacobian; the dense path adds its
    SUNDenseMatrix: 2 x 8 n**2). Its band path keeps the analytic band at every size: without ``jacfn`` IDA's
    difference-quotient band groups the stretch's column (which every charge row sees) with band columns and
    misattributes its coupling, and the reference scene at 2100 states failed with too much work (the memory
    guard refuses the n x n array above ``analysis.memory_limit_bytes`` instead). The compiled path (:mod:`dynsim.ida_direct`) writes SUNDIALS' own matrix: 8 n**2
    dense; on the band path a SUNBandMatrix of n columns of ``smu + ml + 1`` entries (its LU needs the upper
    bandwidth ``smu = mu + ml``) plus a pointer per column, O(n band), and no n x n buffer at all."""
    band_bytes = 8.0 * n * (min(n - 1, 2 * band) + band + 2) if storage == "band" else 0.0
    dense_bytes = 8.0 * n * n
    if compiled:
        return dense_bytes if storage == "dense" else band_bytes
    if storage == "band":
        return band_bytes + dense_bytes
    return 2.0 * dense_bytes


def memory_estimate(system: DeaSystem, storage: str, rows: int, compiled: bool = False) -> dict[str, float]:
    """Bytes a run holds at its peak, by item: the Newton matrix (:func:`newton_matrix_bytes`, on the compiled
    path or scikit-sundae's) and the stored rows (see ``_BYTES_PER_ROW_*``; every interval edge is a row).
    The breakpoints themselves cost nothing: they are generated lazily."""
    n, N = system.n, system.N
    return {"jacobian": newton_matrix_bytes(n, storage, system.newton_band, compiled),
            "outputs": float(rows) * (_BYTES_PER_ROW_STATE * n + _BYTES_PER_ROW + _BYTES_PER_ROW_SEGMENT * N)}


def check_memory(system: DeaSystem, storage: str, rows: int, edges: int, limit_bytes: float,
                 keys: dict[str, tuple[str, object]], compiled: bool = False) -> dict[str, float]:
    """Refuse (SceneError) a run whose estimated memory exceeds ``limit_bytes``, naming the key of the largest
    item (``keys``: 'outputs' and 'edges' -> (key, value); rows that are mostly the ``edges`` restart edges name
    the edges' key); return the estimate."""
    est = memory_estimate(system, storage, rows, compiled)
    total = sum(est.values())
    if total > limit_bytes:
        item = max(est, key=est.get)
        if item == "outputs" and edges > rows / 2:  # the rows are mostly edges
            item = "edges"
        key, value = {"jacobian": ("analysis.segments", system.N), **keys}[item]
        parts = ", ".join(f"{k} {v / 2**30:.3g} GiB" for k, v in est.items())
        raise SceneError(key, value, f"a size whose estimated memory fits analysis.memory_limit_bytes = "
                                     f"{limit_bytes:.4g} (estimated {total / 2**30:.3g} GiB: {parts}; {rows} rows of "
                                     f"{system.n} states, {edges} restart edges); make it smaller or raise "
                                     f"analysis.memory_limit_bytes")
    return est


def _refuse_oversized(system: DeaSystem, t_end: float, storage: str, max_outputs: int, output_times,
                      limit_bytes: float, compiled: bool = False) -> int:
    """Before anything is allocated: refuse more restart edges than a run can take (bounded by
    :func:`breakpoint_count` first, then counted one by one from the lazy stream, never listed) and a run
    whose estimated memory on its path (``compiled``: :mod:`dynsim.ida_direct`, else scikit-sundae) exceeds
    ``limit_bytes``. Returns the number of interval edges, 0 and t_end included."""
    n_max, edge_key, edge_value = breakpoint_count(system, t_end)
    if n_max > MAX_BREAKPOINTS:
        raise SceneError(edge_key, edge_value, f"at most {MAX_BREAKPOINTS} restart edges before t_end = {t_end:g} s "
                                               f"(each restarts IDA and is an output row); this makes {n_max}: "
                                               f"fewer periods or stairs, or a shorter analysis.t_end_s")
    n_edges = 2 + sum(1 for _ in system.iter_breakpoints(t_end))
    requested = max_outputs if output_times is None else len(output_times)
    rows_key = ("analysis.output_points", max_outputs) if output_times is None else ("output_times", f"{requested} times")
    check_memory(system, storage, requested + n_edges, n_edges - 2, limit_bytes,
                 {"outputs": rows_key, "edges": (edge_key, edge_value)}, compiled)
    return n_edges


def interval_edges(system: DeaSystem, t_end: float) -> Iterator[float]:
    """The edges of the integration intervals, lazily and in time order: 0, every restart time, ``t_end``."""
    return itertools.chain((0.0,), system.iter_breakpoints(t_end), (t_end,))


# -- the Newton matrix ------------------------------------------------------------------------------------
def _jacfn_factory(system: DeaSystem, storage: str):
    """IDA's Jacobian callback (compiled assembly of ``cj M - df/dy``) and the band half-width (or None).
    Band storage keeps the entries within ``system.newton_band`` of the diagonal (the compiled path's too:
    the two trajectories stay the same to the bit) and drops the others (the Maxwell row, the stretch
    column, the branches' coupling: :data:`dynsim.system.NEWTON_HALF_BANDWIDTH`): an approximate Newton
    matrix, the residual stays exact.

    The kernel leaves the ledger rows out (they never feed back), but the source power ``v_s i0`` has the
    sensitivity ``v_s / (R_s + r_1)`` to the tab charge: without it IDA's Newton iterates of the ledger lag
    one iteration behind the charges, which at a low feed resistance makes the ledger's corrections large
    against its tolerance (IDA thrashed: 5x the steps, a Jacobian per step) and leaves the ledger that
    iteration behind. The dense path therefore adds the ledger rows' entries, by compiled finite differences
    of the rows (one evaluation per state and Jacobian); on the band path they lie outside the band."""
    rows, cols, mass = system.pat_rows, system.pat_cols, system.mass
    band = system.newton_band if storage == "band" else None
    keep = np.abs(rows - cols) <= band if band else np.ones(len(rows), dtype=bool)
    vals = np.empty(len(rows))
    dense = band is None
    P, B, S, waveform, electrode = system._P, system._B, system._S, system.waveform, system.electrode
    # (an ideal source has no feed resistance for the ledger to lag through: its entries are left out)
    ledger_rows = dense and system.ledger and not system.ideal_source
    # the ledger (and the breakdown quadratures after it) come last in the layout
    assert not system.ledger or system.sQ.stop == system.sB.start and system.sB.stop == system.n
    f0, f1, yh = np.empty(system.n), np.empty(system.n), np.empty(system.n)

    circ = system.circuit
    if circ is not None:  # the circuit's entries (dense: circuits are small, the port couples them to u_1)
        assert dense, "a drive circuit needs dense storage"
        c_vals = np.zeros(len(circ.pat_rows))
        c_args = (circ.E, circ.par, circ.gmem, circ.gamma_flat, circ.pat_rows, circ.pat_cols, c_vals)

    def jac(t, y, yp, res, cj, JJ):
        if not ledger_rows:
            kernel.newton_matrix(t, y, waveform(t), electrode.lam_max, P, B, S, rows, cols, keep, mass, cj, vals,
                                 JJ, dense)
        else:
            inputs = system._time_inputs(t)  # (v_s, prescribed stretch and rate): a pwl or user drive costs us
            kernel.newton_matrix(t, y, inputs[0], electrode.lam_max, P, B, S, rows, cols, keep, mass, cj, vals,
                                 JJ, dense)
            with np.errstate(all="ignore"):  # a non-finite state is IDA's to report, not a warning here
                kernel.ledger_newton_entries(t, y, *inputs, electrode.lam_max, P, B, system.sQ.start, JJ, f0, f1, yh)
        if circ is not None:
            mna.subtract_jacobian(y, circ.source_values(t), system.sw, *c_args, JJ)

    return jac, band


# -- output rows ------------------------------------------------------------------------------------------
class _Rows:
    """The output rows of a run, in time order: blocks (t, y, rates, lam_max) as IDA wrote them (the rates:
    :func:`row_rates` of IDA's y'), and IDA's steps offered one at a time, thinned uniformly in step index to
    at most ``limit`` of them, holding no more than that: a step is kept if its index is a multiple of the
    stride; with ``limit`` held, the earliest held step on an odd multiple of the stride goes (the run's
    older part thins first, to twice the stride), and once none is left the stride doubles. The steps kept
    are ``stride`` or ``2 stride`` apart. A step is offered with IDA's whole y', reduced (``system``'s
    :func:`rates_of`) only if it is kept."""

    def __init__(self, limit: int, system: DeaSystem | None = None):
        self.system = system
        self.parts: list[tuple] = []  # (t[k], y[k, n], rates[k, N_RATES], lam_max[k], step index or -1)
        self.between: list[tuple] = []  # rows that fall between earlier rows (flagged events of IDA's loop)
        self.limit, self.stride, self.count, self.free = max(int(limit), 0), 1, 0, 0
        self.cursor = 0  # the parts before it hold no step on an odd multiple of the stride

    @property
    def last_t(self) -> float:
        return float(self.parts[-1][0][-1]) if self.parts else -math.inf

    @staticmethod
    def _row(t, y, rates, lam_max, index: int = -1) -> tuple:
        return (np.array([t]), np.array(y, float)[None, :], np.array(rates, float)[None, :], np.array([lam_max]),
                index)

    def add(self, t, y, rates, lam_max) -> None:
        """A row that is always kept (start, edge, event, stop, requested time); a repeated time is kept once."""
        if t > self.last_t:
            self.parts.append(self._row(t, y, rates, lam_max))

    def add_block(self, t, y, rates, lam_max) -> None:
        """Rows as IDA wrote them; a block that starts at the last row's time replaces that row (a single one)
        or drops its own first row."""
        if self.parts and len(t) and t[0] <= self.last_t:
            if len(self.parts[-1][0]) == 1 and self.parts[-1][4] < 0:
                self.parts.pop()
                self.cursor = min(self.cursor, len(self.parts))
            else:
                t, y, rates, lam_max = t[1:], y[1:], rates[1:], lam_max[1:]
        if len(t):
            self.parts.append((t, y, rates, lam_max, -1))

    def add_between(self, t, y, rates, lam_max) -> None:
        self.between.append(self._row(t, y, rates, lam_max))

    def offer(self, t, y, yp, lam_max) -> None:
        """An accepted internal step (IDA's y and y'): kept if its index falls on the stride, in the place of
        the earliest held step on an odd multiple of the stride when ``limit`` are held (:meth:`_odd_row`)."""
        self.count += 1
        if not self.limit or self.count % self.stride or t <= self.last_t:
            return
        if self.free == self.limit:
            k = self._odd_row()
            if k is None:
                return
            self.parts.pop(k)
            self.free -= 1
        self.parts.append(self._row(t, y, rates_of(self.system, yp), lam_max, self.count))
        self.free += 1

    def _odd_row(self) -> int | None:
        """The position of the earliest held step whose index is an odd multiple of the stride, the stride
        doubled while there is none; None where that is the step being offered."""
        while True:
            s = self.stride
            for k in range(self.cursor, len(self.parts)):
                index = self.parts[k][4]
                if index >= 0 and (index // s) % 2 == 1:
                    self.cursor = k
                    return k
            if (self.count // s) % 2 == 1:
                self.cursor = len(self.parts)
                return None
            self.stride, self.cursor = 2 * s, 0

    def arrays(self):
        """(t, y, rates, lam_max) of every row in time order."""
        parts = self.parts + self.between
        if len(parts) == 1:  # one block (the common uniform case) as IDA wrote it: no copy
            return parts[0][:4]
        joined = [np.concatenate([p[k] for p in parts]) for k in range(4)]
        if self.between:
            order = np.argsort(joined[0], kind="stable")
            joined = [a[order] for a in joined]
        return tuple(joined)


def _output_times(times, t_end: float) -> np.ndarray:
    """Requested output times inside (0, t_end), increasing, each once."""
    times = np.unique(np.asarray(times, float))
    return times[(times > 0.0) & (times < t_end)]


def _inside(times: np.ndarray, a: float, b: float, t_end: float) -> np.ndarray:
    """The increasing ``times`` inside the interval (a, b), without those within rounding of its edges (the
    edge is a row itself; IDA refuses an output that close to its start)."""
    inside = times[np.searchsorted(times, a, side="right"):np.searchsorted(times, b, side="left")]
    gap = np.minimum(inside - a, b - inside)
    return inside[gap > SAME_TIME * np.maximum(np.abs(inside), t_end)]


# -- events ---------------------------------------------------------------------------------------------
class _EventLog:
    """The physical events of a run: read from scikit-sundae's root list (cumulative over the solver's
    life: only new roots are read), reported once per crossing (IDA may find a root again right after a
    restart at an edge, within rounding of the first), and checked on the start state."""

    def __init__(self, system: DeaSystem, names, g, dirs, policy: dict, voltage_of, t_end: float):
        self.system, self.names, self.g, self.dirs = system, names, g, dirs
        self.policy, self.voltage_of, self.t_end = policy, voltage_of, t_end
        self.events: list[Event] = []
        self.seen = 0
        self.last: dict[str, float] = {}
        self.stopped = False

    def _report(self, k: int, t: float, y: np.ndarray) -> bool:
        """Record event k at (t, y) unless it repeats the last report of k; True if it was recorded."""
        name = self.names[k]
        if name in self.last and abs(t - self.last[name]) <= SAME_TIME * max(abs(t), self.t_end):
            return False
        self.last[name] = t
        act = self.policy.get(name, "stop")
        v = self.voltage_of(t, y) if self.voltage_of else float("nan")
        self.events.append(Event(name, float(t), float(y[self.system.iL] + self.system.lam0), float(v), act,
                                 _EVENT_TEXT[name]))
        self.stopped = self.stopped or act == "stop"
        return True

    def check_start(self, t: float, y: np.ndarray) -> None:
        """Events whose function is already at or past zero (in its direction) at the start: IDA only finds
        crossings, so a film that starts past the lock would never be flagged."""
        if not self.names:
            return
        for k, (gk, d) in enumerate(zip(self.g(t, y), self.dirs)):
            if d != 0 and d * gk >= 0.0:
                self._report(k, t, y)

    def take(self, res) -> list[tuple]:
        """The new, distinct roots in ``res`` as rows (t, y, yp)."""
        if res.i_events is None or len(res.i_events) <= self.seen:
            return []
        rows = []
        for j in range(self.seen, len(res.i_events)):
            t_ev, y_ev = float(res.t_events[j]), res.y_events[j]
            if any([self._report(k, t_ev, y_ev) for k in np.nonzero(res.i_events[j])[0]]):
                rows.append((t_ev, y_ev, res.yp_events[j]))
        self.seen = len(res.i_events)
        return rows


# -- the run --------------------------------------------------------------------------------------------
def integrate(system: DeaSystem, t_end: float, tol: Tolerances, storage: str = "dense",
              event_policy: dict[str, str] | None = None, pull_in_stretch: float | None = None,
              max_order: int = 5, max_step: float = 0.0, first_step: float = 0.0, voltage_of=None,
              output_times: np.ndarray | None = None, y0: np.ndarray | None = None, max_outputs: int = 1000,
              memory_limit_bytes: float = DEFAULT_MEMORY_LIMIT_BYTES, max_num_steps: int = 100000) -> Solution:
    """Integrate ``system`` from its start state to ``t_end`` [s].

    Parameters
    ----------
    system : DeaSystem
    t_end : float
        End time [s].
    tol : Tolerances
        ``rtol`` and per-state ``atol``.
    storage : {'dense', 'band'}
        Jacobian storage and linear solver (the plan chooses). Band keeps the entries within
        ``system.newton_band`` of the diagonal (:data:`dynsim.system.NEWTON_HALF_BANDWIDTH`: the tridiagonal
        line, stretch and rate) and drops the Maxwell row, the stretch column and the branches' coupling (an approximate Newton matrix; the residual is exact). scikit-sundae's sparse solver (SuperLU_MT) fills the arrow
        structure in completely and runs out of memory from N of about 500, so it is not offered.
    event_policy : dict
        ``{event name: 'stop' | 'flag' | 'off'}``; unnamed events stop.
    pull_in_stretch : float or None
        The quasi-static EMI stretch that the pull-in event watches (None: no pull-in event).
    output_times : array or None
        Times [s] at which the solution is returned, interpolated by IDA itself. Interval edges and event
        times are added; times within rounding of an edge are the edge. None: IDA's accepted steps, thinned
        uniformly in step index to at most ``max_outputs`` rows besides the start, the edges, the events and
        the stop.
    y0 : array or None
        Start state at t = 0 (default: the film at rest, uncharged). Its derivative is made consistent; the
        electrode's remembered maximum stretch is kept as the system holds it.
    max_outputs : int
        Largest number of rows of the step grid (``analysis.output_points``).
    memory_limit_bytes : float
        A run whose estimated memory exceeds this is refused (SceneError) before anything is allocated.
    max_num_steps : int
        Most internal steps IDA may take within one budget window (:func:`budget_window`): more is too much
        work, on every output grid alike.
    """
    policy = dict(event_policy or {})
    names, g, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    stepping = output_times is None or system.needs_step_hook

    n_edges = _refuse_oversized(system, t_end, storage, max_outputs, output_times, memory_limit_bytes)
    outs = None if output_times is None else _output_times(output_times, t_end)

    residual = system.residual_function()
    last_t = [0.0, 0]  # last residual time, distinct residual times (= step attempts; no step counter exposed)

    def resfn(t, y, yp, res):
        if t != last_t[0]:
            last_t[0] = t
            last_t[1] += 1
        residual(t, y, yp, res)

    jacfn, extra = _jacfn_factory(system, storage)  # the analytic band at every size (newton_matrix_bytes)
    window = budget_window(t_end, max_outputs)
    # IDA fails when max_num_steps steps have not reached the next output: one more is "more than the budget"
    options = dict(rtol=tol.rtol, atol=tol.atol, jacfn=jacfn, max_order=max_order, max_num_steps=max_num_steps + 1,
                   max_step=max_step, first_step=first_step, algebraic_idx=system.algebraic_idx or None)
    if storage == "band":
        options.update(linsolver="band", lband=extra, uband=extra)
    stops = [policy.get(nm, "stop") == "stop" for nm in names]
    if names:
        def eventsfn(t, y, yp, ev):
            ev[:] = g(t, y)

        # IDA's own loop stops at 'stop' events; the stepping loop checks every root itself
        eventsfn.terminal = [stop and not stepping for stop in stops]
        eventsfn.direction = dirs
        options.update(eventsfn=eventsfn, num_events=len(names))

    if y0 is None:
        y, yp = system.initial_state()
    else:
        y = np.array(y0, float)
        yp = system.consistent_derivative(0.0, y)  # the algebraic states' rates too (dynsim.initial)
    log = _EventLog(system, names, g, dirs, policy, voltage_of, t_end)
    rows = _Rows(max_outputs - n_edges if output_times is None else 0, system)
    rows.add(0.0, y, rates_of(system, yp), system.lam_max)
    log.check_start(0.0, y)
    stats = dict(steps=None, residual_evaluations=0, jacobian_evaluations=0, integration_intervals=0, restarts=0)
    from sksundae.ida import IDA  # lazy: it imports scipy.optimize and scipy.sparse, ~0.4 s (issue 12 item 5)

    wall0 = time.perf_counter()
    solver = None if log.stopped else IDA(resfn, **options)
    for a, b in itertools.pairwise(interval_edges(system, t_end)):  # lazily: no list of every edge
        if log.stopped:
            break
        if b <= a:  # t_end <= 0 (the restart times are increasing, inside (0, t_end))
            continue
        stats["integration_intervals"] += 1
        if a > 0.0:
            stats["restarts"] += 1
            yp = system.consistent_derivative(a, y)  # after the corner, the algebraic states' rates too
        inside = np.zeros(0) if outs is None else _inside(outs, a, b, t_end)
        try:
            if stepping:
                y, yp, nfev, njev, steps = _interval_stepping(solver, system, a, b, y, yp, inside, rows, log,
                                                              keep_steps=outs is None,
                                                              max_steps=(max_num_steps, window))
                stats["steps"] = (stats["steps"] or 0) + steps
            else:
                y, yp, nfev, njev = _interval_batch(solver, system, a, b, y, yp, inside, rows, log, window)
        except _IdaFailure as exc:
            t_fail, y_fail = (exc.t, exc.y) if exc.t is not None else (a, y)
            raise _failure(system, exc.flag, str(exc), t_fail, y_fail, voltage_of, (a, b, last_t[0])) from None
        stats["residual_evaluations"] += nfev
        stats["jacobian_evaluations"] += njev
    stats["wall_time_s"] = time.perf_counter() - wall0
    stats["step_attempts"] = last_t[1]
    ts_arr, ys_arr, rates_arr, lmax_arr = rows.arrays()
    stats["output_rows"] = len(ts_arr)
    if not np.isfinite(ys_arr.sum()) and not np.all(np.isfinite(ys_arr)):  # the sum: no array-sized temporary
        bad = int(np.argmax(~np.all(np.isfinite(ys_arr), axis=1)))
        good = max(bad - 1, 0)
        raise SolverError("the solution became non-finite", float(ts_arr[bad]),
                          {"stretch": float(ys_arr[good, system.iL] + system.lam0)},
                          _drive_hint(system, (float(ts_arr[good]), float(ts_arr[bad]), last_t[0]))
                          or "the state left its physical domain; tighten rtol or check the events")
    return Solution(ts_arr, ys_arr, rates_arr, lmax_arr, log.events, stats, log.stopped)


def _interval_stepping(solver, system: DeaSystem, a: float, b: float, y, yp, outs: np.ndarray, rows: _Rows,
                       log: _EventLog, keep_steps: bool, max_steps: tuple[float, float]):
    """One internal step at a time over [a, b]: the remembered maximum stretch is updated after each step,
    the steps are offered to ``rows`` (``keep_steps``) or the output times ``outs`` inside each step are
    interpolated by IDA, every new event is a row, and the first event whose policy is 'stop' ends the run.
    More than ``max_steps[0]`` steps within any span of ``max_steps[1]`` seconds is too much work
    (:func:`budget_window`), and a step that no longer advances the time is a failure. Returns the state at
    the end, the counters and the number of accepted steps."""
    _ida(solver.init_step, a, y, yp)
    t, steps, j, res, repeats = a, 0, 0, None, 0
    limit, window = max_steps
    recent = deque(maxlen=limit + 1)  # the times of the last limit + 1 steps
    hook = system.needs_step_hook
    while t < b:
        lam_max_before = system.lam_max
        res = _ida(solver.step, b, method="onestep", tstop=b)
        if not res.success:
            raise _IdaFailure.of(res)
        t_new, y = float(res.t), res.y
        # outputs inside this step: IDA's own interpolation (the solver may look back within its last step)
        while j < len(outs) and outs[j] <= t_new:
            o = _ida(solver.step, float(outs[j]), method="normal", tstop=b)
            rows.add(float(o.t), o.y, rates_of(system, o.yp), max(lam_max_before, o.y[system.iL] + system.lam0))
            j += 1
        if hook:
            system.lam_max = max(system.lam_max, y[system.iL] + system.lam0)
        if res.status == 2:  # a root: IDA returns the state interpolated there (the step itself comes next)
            for t_ev, y_ev, yp_ev in log.take(res):
                rows.add(t_ev, y_ev, rates_of(system, yp_ev), system.lam_max)
            if log.stopped:
                return y, res.yp, res.nfev, res.njev, steps
            continue
        if t_new <= t:  # after an interpolated output IDA's one-step mode returns its internal time again
            repeats += 1
            if repeats > 2:  # h below the rounding of t: IDA "succeeds" without moving (a non-finite residual ahead)
                raise _IdaFailure(-3, "the step size fell below the rounding of the time", t, np.array(y, float))
            continue
        repeats = 0
        steps += 1
        recent.append(t_new)
        if len(recent) > limit and t_new - recent[0] < window:
            raise _IdaFailure(-1, IDA_FLAGS[-1][1], t, np.array(y, float))
        t = t_new
        if t >= b:
            rows.add(b, y, rates_of(system, res.yp), system.lam_max)
        elif keep_steps:
            rows.offer(t, y, res.yp, system.lam_max)
    return y, res.yp, res.nfev, res.njev, steps


def budget_window(t_end: float, max_outputs: int) -> float:
    """The span [s] within which at most ``max_num_steps`` steps may be taken: one output interval of the
    uniform grid, ``t_end / (output_points - 1)``, on every grid. The step grid counts the steps in every
    such span itself; IDA counts per call, so :func:`budget_times` splits longer output intervals. (A budget
    for the whole run would let a hopeless run take 1e8 steps before it fails; one per output interval would
    make the failure depend on the grid.)"""
    return t_end / max(max_outputs - 1, 1)


def budget_times(a: float, b: float, outs: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """IDA's output times over [a, b]: ``a``, ``outs``, ``b`` and, in every gap longer than ``window``, evenly
    spaced extra times that are not rows (IDA's own step budget counts per call: :func:`budget_window`).
    Returns the times and a mask of the rows."""
    tspan = np.array([a, *outs, b], float)
    gaps = np.diff(tspan)
    parts = np.maximum(np.ceil(gaps / window * (1.0 - 1e-12)), 1.0).astype(np.int64)
    if np.all(parts == 1):
        return tspan, np.ones(len(tspan), bool)
    times, rows = [tspan[0]], [True]
    for lo, hi, k in zip(tspan[:-1], tspan[1:], parts):
        times.extend(lo + (hi - lo) * np.arange(1, k) / k)
        rows.extend([False] * (k - 1))
        times.append(hi)
        rows.append(True)
    return np.array(times), np.array(rows)


def _interval_batch(solver, system: DeaSystem, a: float, b: float, y, yp, outs: np.ndarray, rows: _Rows,
                    log: _EventLog, window: float):
    """The whole interval in one call (IDA's loop in C, outputs interpolated by IDA at ``outs``); IDA
    itself stops at terminal ('stop') events and appends the event state. Gaps longer than the budget
    ``window`` [s] get extra output times that are not rows (:func:`budget_times`)."""
    tspan, is_row = budget_times(a, b, outs, window)
    if len(tspan) == 2:
        # scikit-sundae's solve() returns every internal step for a two-point span: step to the end instead
        # (IDA returns at every root on the way, flagged ones included)
        _ida(solver.init_step, a, y, yp)
        while True:
            res = _ida(solver.step, float(b), method="normal", tstop=float(b))
            if not res.success:
                raise _IdaFailure.of(res)
            for t_ev, y_ev, yp_ev in log.take(res):
                rows.add(t_ev, y_ev, rates_of(system, yp_ev), system.lam_max)
            if res.status != 2 or log.stopped:
                break
        rows.add(float(res.t), res.y, rates_of(system, res.yp), system.lam_max)
        return res.y, res.yp, res.nfev, res.njev
    res = _ida(solver.solve, tspan, y, yp)
    if not res.success:
        raise _IdaFailure.of(res)
    ts_, ys_, yps_ = res.t, res.y, res.yp  # IDA's first row is the start: it replaces the start row
    keep = is_row[:len(ts_)].copy()
    keep[-1] = True  # the end, or a stop event's state
    if not keep.all():
        ts_, ys_, yps_ = ts_[keep], ys_[keep], yps_[keep]
    event_rows = log.take(res)
    # the rows keep their rates of y' (RATE_*), not y' itself
    rows.add_block(ts_, ys_, rates_of(system, yps_), np.full(len(ts_), system.lam_max))
    for t_ev, y_ev, yp_ev in event_rows:  # flagged events between outputs (a stop event is IDA's last row)
        if t_ev not in ts_:
            rows.add_between(t_ev, y_ev, rates_of(system, yp_ev), system.lam_max)
    return ys_[-1], yps_[-1].copy(), res.nfev, res.njev  # a copy: IDA's y' rows are not kept alive


# -- failures -------------------------------------------------------------------------------------------
def _drive_hint(system: DeaSystem, window: tuple) -> str:
    """A hint naming the drive when its voltage is not finite at the failure: at the times in ``window``,
    across the span they cover, at the start and at the breakpoints."""
    lo, hi = min(window), max(window)
    probes = [*window, 0.0, *np.linspace(lo, hi, 65), *itertools.islice(system.iter_breakpoints(hi), 10000)]
    for t in sorted(probes):  # the earliest bad time is named
        try:
            v = system.waveform(float(t))
        except Exception as exc:  # a user function that raises is named as the cause, not hidden
            return f"the drive failed at t = {t:.6g} s ({type(exc).__name__}: {exc}): check drive.function"
        if not math.isfinite(v):
            key = "drive.function" if system.scene.drive.waveform == "function" else "drive"
            return (f"the drive's source voltage is not finite (v_s = {v} V at t = {t:.6g} s): check {key}, "
                    f"not the tolerances")
    return ""


def _failure(system: DeaSystem, flag: int | None, message: str, t: float, y: np.ndarray, voltage_of,
             window: tuple) -> SolverError:
    state = {"stretch": float(y[system.iL] + system.lam0)}
    if voltage_of is not None:
        with np.errstate(all="ignore"):
            state["terminal_voltage_V"] = float(voltage_of(t, y))
    name, meaning, hint = IDA_FLAGS.get(flag, ("", message, "see the SUNDIALS message"))
    hint = _drive_hint(system, (t, *window)) or hint
    what = f"{name} ({flag}): {meaning}" if name else message
    return SolverError(f"IDA failed: {what}", t, state, hint)


# -- loading: the dispatchers above load numba's cached code without its first-dispatch cost (dynsim.native)
from .native import install as _native_install  # noqa: E402  (after every dispatcher is defined)

_native_install(globals())
