"""The one wrapper over ``sksundae.ida.IDA``: tolerances, storage, restarts, events and the failure policy.

- The integration restarts at every drive (and prescribed-stretch) breakpoint: IDA's error control assumes a
  smooth residual inside each segment.
- The solution is returned at the output times, interpolated by IDA itself (its interpolant has the order
  of its steps; a cubic Hermite through the steps was 10x less accurate in the current, and storing the
  steps for a quintic Hermite of ours was slower through scikit-sundae). When the electrode
  remembers its maximum stretch, the integration steps one internal step at a time in Python so that the
  memory is updated after each accepted step (and the steps are counted); otherwise IDA's own loop runs.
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

from . import kernel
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
    """IDA's Jacobian callback (compiled assembly of ``cj M - df/dy``) and the band half-width (or None).
    Band storage keeps the tridiagonal line and the mechanical block and drops the off-band entries (the
    Maxwell row and the stretch column): an approximate Newton matrix, the residual stays exact."""
    rows, cols, mass = system.pat_rows, system.pat_cols, system.mass
    band = system.K + 2 if storage == "band" else None
    keep = np.abs(rows - cols) <= band if band else np.ones(len(rows), dtype=bool)
    vals = np.empty(len(rows))
    dense = band is None
    P, B, S, waveform, electrode = system._P, system._B, system._S, system.waveform, system.electrode

    def jac(t, y, yp, res, cj, JJ):
        kernel.newton_matrix(t, y, waveform(t), electrode.lam_max, P, B, S, rows, cols, keep, mass, cj, vals,
                             JJ, dense)

    return jac, band


def integrate(system: DeaSystem, t_end: float, tol: Tolerances, storage: str = "dense",
              event_policy: dict[str, str] | None = None, pull_in_stretch: float | None = None,
              max_order: int = 5, max_step: float = 0.0, first_step: float = 0.0, voltage_of=None,
              output_times: np.ndarray | None = None, y0: np.ndarray | None = None) -> Solution:
    """Integrate ``system`` from rest to ``t_end`` [s].

    Parameters
    ----------
    system : DeaSystem
    t_end : float
        End time [s].
    tol : Tolerances
        ``rtol`` and per-state ``atol``.
    storage : {'dense', 'band'}
        Jacobian storage and linear solver (the plan chooses). Band keeps the tridiagonal line and the
        mechanical block and drops the Maxwell row and stretch column beyond the band (an approximate
        Newton matrix; the residual is exact). scikit-sundae's sparse solver (SuperLU_MT) fills the arrow
        structure in completely and runs out of memory from N of about 500, so it is not offered.
    event_policy : dict
        ``{event name: 'stop' | 'flag' | 'off'}``; unnamed events stop.
    pull_in_stretch : float or None
        The quasi-static EMI stretch that the pull-in event watches (None: no pull-in event).
    output_times : array or None
        Times [s] at which the solution is returned, interpolated by IDA itself (its interpolant has the
        order of its steps). Segment edges and event times are added. Default: 1001 uniform samples.
    y0 : array or None
        Start state at t = 0 (default: the film at rest, uncharged). Its derivative is made consistent; the
        electrode's remembered maximum stretch is kept as the system holds it.
    """
    policy = dict(event_policy or {})
    names, g, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    mass = system.mass

    residual = system.residual_function()
    last_t = [np.nan, 0]  # distinct residual times = step attempts (scikit-sundae exposes no step counter)

    def resfn(t, y, yp, res):
        if t != last_t[0]:
            last_t[0] = t
            last_t[1] += 1
        residual(t, y, yp, res)

    jacfn, extra = _jacfn_factory(system, storage)
    options = dict(rtol=tol.rtol, atol=tol.atol, jacfn=jacfn, max_order=max_order, max_num_steps=100000,
                   max_step=max_step, first_step=first_step, algebraic_idx=system.algebraic_idx or None)
    if storage == "band":
        options.update(linsolver="band", lband=extra, uband=extra)
    stops = [policy.get(nm, "stop") == "stop" for nm in names]
    if names:
        def eventsfn(t, y, yp, ev):
            ev[:] = g(t, y)

        # the batch path lets IDA stop at 'stop' events; the stepwise path checks every root itself
        eventsfn.terminal = [stop and not system.needs_step_hook for stop in stops]
        eventsfn.direction = dirs
        options.update(eventsfn=eventsfn, num_events=len(names))

    if y0 is None:
        y, yp = system.initial_state()
    else:
        y = np.array(y0, float)
        yp = system.rhs(0.0, y) * mass
    ts, ys, yps, lmax = [], [], [], []  # per segment; the first one includes the start
    events: list[Event] = []
    stats = dict(steps=None, residual_evaluations=0, jacobian_evaluations=0, segments=0, restarts=0)
    edges = [0.0, *system.breakpoints(t_end), t_end]
    outs = np.linspace(0.0, t_end, 1001) if output_times is None else np.asarray(output_times, float)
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
        tspan = np.array([a, *outs[(outs > a) & (outs < b)], b])
        if system.needs_step_hook:
            seg, seg_events, nfev, njev, steps = _segment_stepwise(solver, system, tspan, y, yp, stops, voltage_of,
                                                                   with_start=not ts)
            stats["steps"] = (stats["steps"] or 0) + steps
        else:
            seg, seg_events, nfev, njev = _segment_batch(solver, system, tspan, y, yp, voltage_of, with_start=not ts)
        seg_t, seg_y, seg_yp, seg_lm = seg
        ts.append(seg_t)
        ys.append(seg_y)
        yps.append(seg_yp)
        lmax.append(seg_lm)
        stats["residual_evaluations"] += nfev
        stats["jacobian_evaluations"] += njev
        y, yp = seg_y[-1], seg_yp[-1]
        for k, t_ev, y_ev in seg_events:
            act = policy.get(names[k], "stop")
            v = voltage_of(t_ev, y_ev) if voltage_of else float("nan")
            events.append(Event(names[k], float(t_ev), float(y_ev[system.iL] + system.lam0), float(v), act,
                                _EVENT_TEXT[names[k]]))
            stopped = stopped or act == "stop"
        if stopped:
            break
    stats["wall_time_s"] = time.perf_counter() - wall0
    stats["step_attempts"] = last_t[1]
    # one segment (the common case) is returned as IDA wrote it: at N = 4096 a copy is 130 MB of fresh pages
    ys_arr, ts_arr, yps_arr, lmax_arr = (parts[0] if len(parts) == 1 else np.concatenate(parts)
                                         for parts in (ys, ts, yps, lmax))
    if not np.isfinite(ys_arr.sum()) and not np.all(np.isfinite(ys_arr)):  # the sum: no array-sized temporary
        bad = int(np.argmax(~np.all(np.isfinite(ys_arr), axis=1)))
        raise SolverError("the solution became non-finite", float(ts_arr[bad]),
                          {"stretch": float(ys_arr[max(bad - 1, 0), system.iL] + system.lam0)},
                          "the state left its physical domain; tighten rtol or check the events")
    return Solution(ts_arr, ys_arr, yps_arr, lmax_arr, events, stats, stopped)


def _segment_stepwise(solver, system: DeaSystem, tspan: np.ndarray, y, yp, stops: list[bool], voltage_of,
                      with_start: bool):
    """One internal step at a time over tspan[0]..tspan[-1], updating the remembered maximum stretch after
    each, returning IDA-interpolated states at the output times within each step, and stopping at the first
    root of an event whose policy is 'stop'."""
    a, b = tspan[0], tspan[-1]
    solver.init_step(a, y, yp)
    out, events, seen, t, steps, j = [], [], 0, a, 0, 1  # steps: accepted internal steps
    if with_start:
        out.append((a, np.array(y, float), np.array(yp, float), system.lam_max))
    nfev = njev = 0
    while t < b:
        lam_max_before = system.lam_max
        res = solver.step(b, method="onestep", tstop=b)
        if not res.success:
            raise _failure(system, res, float(res.t) if np.ndim(res.t) == 0 else t, y, voltage_of)
        # after an interpolated output IDA's one-step mode first returns the current internal time again
        steps += float(res.t) > t
        t, y = float(res.t), res.y
        nfev, njev = res.nfev, res.njev
        # outputs inside this step: IDA's own interpolation (the solver may look back within its last step)
        while j < len(tspan) - 1 and tspan[j] <= t:
            o = solver.step(float(tspan[j]), method="normal", tstop=b)
            out.append((float(o.t), o.y.copy(), o.yp.copy(), max(lam_max_before, o.y[system.iL] + system.lam0)))
            j += 1
        system.lam_max = max(system.lam_max, y[system.iL] + system.lam0)
        if res.status == 2 and res.i_events is not None:
            fired = [k for row in res.i_events[seen:] for k in np.nonzero(row)[0]]
            seen = len(res.i_events)
            events += [(k, t, y.copy()) for k in fired]
            if any(stops[k] for k in fired):
                break
    if not out or out[-1][0] < t:
        out.append((t, y.copy(), res.yp.copy(), system.lam_max))
    seg = (np.array([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out]),
           np.array([o[3] for o in out]))
    return seg, events, nfev, njev, steps


def _segment_batch(solver, system: DeaSystem, tspan: np.ndarray, y, yp, voltage_of, with_start: bool):
    """The whole segment in one call (IDA's loop in C, outputs interpolated by IDA at tspan); IDA itself
    stops at terminal ('stop') events and appends the event state."""
    if len(tspan) == 2:
        # scikit-sundae's solve() returns every internal step for a two-point span: step to the end instead
        solver.init_step(tspan[0], y, yp)
        res = solver.step(float(tspan[1]), method="normal", tstop=float(tspan[1]))
        if not res.success:
            raise _failure(system, res, float(res.t), res.y, voltage_of)
        ts_, ys_, yps_ = np.array([float(res.t)]), res.y[None, :], res.yp[None, :]
        if with_start:
            ts_, ys_, yps_ = np.append(tspan[0], ts_), np.vstack([y, ys_]), np.vstack([yp, yps_])
    else:
        res = solver.solve(tspan, y, yp)
        if not res.success:
            raise _failure(system, res, float(res.t[-1]), res.y[-1], voltage_of)
        k0 = 0 if with_start else 1  # IDA's first row is the start
        ts_, ys_, yps_ = res.t[k0:], res.y[k0:], res.yp[k0:]
    out = (ts_, ys_, yps_, np.full(len(ts_), system.lam_max))
    events = []
    if res.i_events is not None:
        for row, t_ev, y_ev in zip(res.i_events, res.t_events, res.y_events):
            events += [(k, float(t_ev), y_ev) for k in np.nonzero(row)[0]]
    return out, events, res.nfev, res.njev


def _failure(system: DeaSystem, res, t: float, y: np.ndarray, voltage_of) -> SolverError:
    state = {"stretch": float(y[system.iL] + system.lam0)}
    if voltage_of is not None:
        state["terminal_voltage_V"] = float(voltage_of(t, y))
    hint = _HINTS.get(int(res.status), "see the SUNDIALS message")
    return SolverError(f"IDA failed: {res.message} (status {res.status})", t, state, hint)
