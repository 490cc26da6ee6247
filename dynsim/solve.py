"""The one wrapper over ``sksundae.ida.IDA``: tolerances, storage, restarts, events and the failure policy.

- The integration restarts at every drive (and prescribed-stretch) breakpoint: IDA's error control assumes a
  smooth residual inside each segment.
- It steps with ``method='onestep'`` so that every accepted step is recorded (no interpolation error in
  the stored solution), the step count is known, and the electrode's remembered maximum stretch is updated
  after each accepted step.
- Tolerances come from accuracy targets on named outputs (``Tolerances``), per state.
- A failed step raises :class:`~dynsim.errors.SolverError` with the time, the state and a hint; nothing
  is returned truncated. Physical events (Gent lock, loss of percolation, pull-in) stop or are flagged as
  the scene says and are reported with time, stretch and voltage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from sksundae.ida import IDA

from .errors import SolverError
from .system import DeaSystem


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


@dataclass
class Solution:
    """Raw solution at the accepted steps plus solver statistics."""

    t: np.ndarray
    y: np.ndarray
    yp: np.ndarray
    lam_max: np.ndarray  # remembered maximum stretch at each step
    events: list[Event] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    stopped_early: bool = False


_EVENT_TEXT = {
    "gent_lock": "the film reached 99 % of its Gent lock (I1 - 3 = 0.99 Jm)",
    "percolation_loss": "the electrode lost percolation (sheet resistance 1e4 x its rest value)",
    "pull_in": "pull-in: past the electromechanical instability with no relaxed equilibrium to hold it",
}

_HINTS = {
    -1: "too much work: raise max_num_steps or check for a runaway (snap-through, lock)",
    -2: "tolerances too tight for double precision: loosen rtol or the absolute targets",
    -3: "repeated error-test failures: a discontinuity inside a segment, or the film ran away",
    -4: "repeated Newton failures: tolerances too tight for the problem's conditioning (loosen rtol or the "
        "atol targets), or the state left its physical domain",
}


def _jacfn_factory(system: DeaSystem, storage: str):
    rows, cols, mass = system.pat_rows, system.pat_cols, system.mass
    n = system.n
    diag = np.arange(n)
    if storage == "sparse":
        import scipy.sparse as sp

        pat = sp.coo_matrix((np.ones(len(rows) + n), (np.r_[rows, diag], np.r_[cols, diag])), shape=(n, n)).tocsc()
        pat.sum_duplicates()
        pat.sort_indices()
        # slot of each (row, col) in the CSC data vector
        lookup = {}
        for c in range(n):
            for k in range(pat.indptr[c], pat.indptr[c + 1]):
                lookup[(pat.indices[k], c)] = k
        slot = np.array([lookup[(r, c)] for r, c in zip(rows, cols)])
        dslot = np.array([lookup[(i, i)] for i in diag])
        nnz = pat.nnz

        def jac(t, y, yp, res, cj, JJ):
            JJ[:] = np.bincount(slot, weights=-system.jac_values(t, y), minlength=nnz)
            JJ[dslot] += cj * mass

        return jac, (pat != 0).astype(int)
    if storage == "band":
        band = system.K + 2
        keep = np.abs(rows - cols) <= band  # off-band entries (Maxwell row, stretch column) are dropped
        off = keep & (rows != cols)
        on = rows == cols

        def jac(t, y, yp, res, cj, JJ):
            # JJ is a full n x n array here: write only in-band entries, never zero it (STACK-NOTES 6)
            vals = system.jac_values(t, y)
            JJ[diag, diag] = cj * mass
            JJ[rows[off], cols[off]] = -vals[off]
            JJ[rows[on], rows[on]] -= vals[on]

        return jac, band

    def jac(t, y, yp, res, cj, JJ):  # dense
        JJ[:, :] = 0.0
        JJ[rows, cols] = -system.jac_values(t, y)
        JJ[diag, diag] += cj * mass

    return jac, None


def integrate(system: DeaSystem, t_end: float, tol: Tolerances, storage: str = "dense",
              event_policy: dict[str, str] | None = None, pull_in_stretch: float | None = None,
              max_order: int = 5, max_step: float = 0.0, first_step: float = 0.0, voltage_of=None) -> Solution:
    """Integrate ``system`` from rest to ``t_end`` [s].

    Parameters
    ----------
    system : DeaSystem
    t_end : float
        End time [s].
    tol : Tolerances
        ``rtol`` and per-state ``atol``.
    storage : {'dense', 'band', 'sparse'}
        Jacobian storage and linear solver (the plan chooses).
    event_policy : dict
        ``{event name: 'stop' | 'flag' | 'off'}``; unnamed events stop.
    pull_in_stretch : float or None
        The quasi-static EMI stretch that the pull-in event watches (None: no pull-in event).
    """
    policy = dict(event_policy or {})
    names, g, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    mass = system.mass

    def resfn(t, y, yp, res):
        res[:] = mass * yp - system.rhs(t, y)

    jacfn, extra = _jacfn_factory(system, storage)
    options = dict(rtol=tol.rtol, atol=tol.atol, jacfn=jacfn, max_order=max_order, max_num_steps=100000,
                   max_step=max_step, first_step=first_step, algebraic_idx=system.algebraic_idx or None)
    if storage == "sparse":
        options.update(linsolver="sparse", sparsity=extra)
    elif storage == "band":
        options.update(linsolver="band", lband=extra, uband=extra)
    if names:
        def eventsfn(t, y, yp, ev):
            ev[:] = g(t, y)

        eventsfn.terminal = [False] * len(names)
        eventsfn.direction = dirs
        options.update(eventsfn=eventsfn, num_events=len(names))

    y, yp = system.initial_state()
    ts, ys, yps, lmax = [0.0], [y.copy()], [yp.copy()], [system.lam_max]
    events: list[Event] = []
    stats = dict(steps=0, residual_evaluations=0, jacobian_evaluations=0, segments=0, restarts=0)
    edges = [0.0, *system.breakpoints(t_end), t_end]
    stopped = False
    wall0 = time.perf_counter()
    solver = IDA(resfn, **options)
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a <= 0.0:
            continue
        stats["segments"] += 1
        if a > 0.0:
            stats["restarts"] += 1
            yp = system.rhs(a, y) * mass  # consistent derivative after the corner
            ts.append(a)  # the corner again, with its right-hand derivative (resampling splits here)
            ys.append(y.copy())
            yps.append(yp.copy())
            lmax.append(system.lam_max)
        solver.init_step(a, y, yp)
        seen = 0
        t = a
        nfev = njev = 0
        while t < b:
            res = solver.step(b, method="onestep", tstop=b)
            if not res.success:
                raise _failure(system, res, float(res.t) if np.ndim(res.t) == 0 else t, y, voltage_of)
            t, y, yp = float(res.t), res.y, res.yp
            nfev, njev = res.nfev, res.njev
            stats["steps"] += 1
            lam = y[system.iL] + system.lam0
            system.lam_max = max(system.lam_max, lam)
            ts.append(t)
            ys.append(y.copy())
            yps.append(yp.copy())
            lmax.append(system.lam_max)
            if res.status == 2 and res.i_events is not None:
                for row in res.i_events[seen:]:
                    for k in np.nonzero(row)[0]:
                        act = policy.get(names[k], "stop")
                        v = voltage_of(t, y) if voltage_of else float("nan")
                        events.append(Event(names[k], t, lam, v, act, _EVENT_TEXT[names[k]]))
                        stopped = stopped or act == "stop"
                seen = len(res.i_events)
            if stopped:
                break
        stats["residual_evaluations"] += nfev
        stats["jacobian_evaluations"] += njev
        if stopped:
            break
    stats["wall_time_s"] = time.perf_counter() - wall0
    ys_arr = np.array(ys)
    if not np.all(np.isfinite(ys_arr)):
        bad = int(np.argmax(~np.all(np.isfinite(ys_arr), axis=1)))
        raise SolverError("the solution became non-finite", ts[bad], {"stretch": float(ys_arr[bad - 1, system.iL] + system.lam0)},
                          "the state left its physical domain; tighten rtol or check the events")
    return Solution(np.array(ts), ys_arr, np.array(yps), np.array(lmax), events, stats, stopped)


def _failure(system: DeaSystem, res, t: float, y: np.ndarray, voltage_of) -> SolverError:
    state = {"stretch": float(y[system.iL] + system.lam0)}
    if voltage_of is not None:
        state["terminal_voltage_V"] = float(voltage_of(t, y))
    hint = _HINTS.get(int(res.status), "see the SUNDIALS message")
    return SolverError(f"IDA failed: {res.message} (status {res.status})", t, state, hint)
