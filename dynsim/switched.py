"""The transient of an actuator driven by a switched circuit: one DAE, restarted at every switching instant.

The actuator (membrane, electrode line) and its drive circuit (:mod:`dynsim.circuit`) are one system
(:class:`~dynsim.system.DeaSystem` with ``circuit``): the circuit's modified nodal rows and the actuator's rows
share the state vector, the actuator being the circuit's port element (docs/circuits.md section 7). The
controllers (:class:`~dynsim.circuit.controllers.ControllerRuntime`) are state machines on IDA's roots; at each
transition, each timer and each source corner the integration stops, the algebraic unknowns are solved again
for the new switch states at unchanged differential states, the immediate guards are settled on that state,
``y'`` is made consistent and IDA restarts. The physical events (Gent lock, percolation, pull-in) are roots
of the same solver after the controllers' slots, with the scene's stop / flag / off policy.

Each segment between restarts is integrated in local time ``t - t0``: a first step after a restart can be far
below the resolution of the absolute time (a 50 ns on-phase at t = 0.5 s).
"""

from __future__ import annotations

import math
import time

import numpy as np
from sksundae.ida import IDA

from .blocks.drive import NextBreakpoint
from .circuit import mna
from .circuit.controllers import ControllerRuntime
from .circuit.standalone import Scales, implied_controllers
from .circuit.mna import FixedCapacitor
from .errors import SolverError
from .solve import (DEFAULT_MEMORY_LIMIT_BYTES, IDA_FLAGS, Event, Solution, Tolerances, _EVENT_TEXT, _failure, _ida,
                    _IdaFailure, _jacfn_factory, _refuse_oversized, _Rows, rates_of)
from .system import DeaSystem


def circuit_tolerances(system: DeaSystem, tol: Tolerances, rtol: float, t_end: float) -> Tolerances:
    """``tol`` with the charges, the ledger and the circuit's unknowns scaled by the circuit's own voltage,
    current and energy (:meth:`dynsim.circuit.standalone.Scales.estimate`, the actuator as its rest
    capacitance behind its line resistance): the ``[drive]`` section the plan reads is not the drive."""
    C_tot = system.C0 * system.N
    R_sq0, _ = system.sheet(system.lam0, system.lam0)
    R_line0 = float(system.line.line_resistance(R_sq0, 0.0, system.lam0)[0])
    sc = Scales.estimate(system.circuit.circuit, FixedCapacitor(C_tot, R_line0), t_end)
    per_unit = {"V": sc.voltage_V, "A": sc.current_A, "J": sc.energy_J}
    atol = np.array(tol.atol, float)
    c = system.circuit
    for k, unit in enumerate(c.layout.units):
        atol[c.offset + k] = rtol * per_unit[unit]
    atol[system.sU] = rtol * sc.voltage_V
    atol[system.sQ] = 0.01 * rtol * sc.energy_J
    return Tolerances(rtol, atol)


def _settled(system: DeaSystem, rt: ControllerRuntime | None, t: float, y: np.ndarray) -> np.ndarray:
    """Consistent algebraic unknowns (actuator and circuit) for the current switches, then the immediate guards
    that hold on them, until no machine moves."""
    for _ in range(4 * ControllerRuntime.MAX_CHAIN):
        y, ok = system.consistent(t, y)
        if not ok:
            big = int(np.argmax(np.abs(y)))
            raise SolverError("no consistent state after a switching instant: Newton did not converge on the "
                              "algebraic rows", t, {system.layout.names[big]: float(y[big]),
                                                    **(rt.states() if rt else {})},
                              "a switch that opens an inductor's only path, or a diode too sharp for its circuit")
        if rt is None or not rt.settle(t, y):
            return y
    raise SolverError("the controllers do not settle at a switching instant", t, rt.states(),
                      "two machines undo each other's transitions: check their guards")


def integrate_switched(system: DeaSystem, t_end: float, tol: Tolerances, storage: str = "dense",
                       event_policy: dict | None = None,
                       pull_in_stretch: float | None = None, max_order: int = 5, max_step: float = 0.0,
                       first_step: float = 0.0, voltage_of=None, output_times: np.ndarray | None = None,
                       y0: np.ndarray | None = None, max_outputs: int = 1000, max_transitions: int = 1_000_000,
                       stop_when=None, max_num_steps: int = 100000,
                       memory_limit_bytes: float | None = None, breakdown=None) -> Solution:
    """Integrate ``system`` (with a drive circuit) from its start state to ``t_end`` [s].

    The arguments are those of :func:`dynsim.solve.integrate`; in addition ``max_transitions`` (more controller
    transitions than this: a chattering controller, SolverError) and ``stop_when(transition) -> bool`` (end the
    run after that transition, e.g. the first current zero). The rows are IDA's accepted steps thinned to
    ``max_outputs`` (or IDA's interpolation at ``output_times``), plus the start, every switching instant (its
    state after the switching), every physical event and the stop. The solution's ``stats`` carry
    ``transitions`` and ``switch_log`` (``{switch: [(time_s, on), ...]}``)."""
    if storage != "dense":
        raise ValueError("switched systems (a drive circuit, breakdown channels) are solved with dense storage")
    # before anything is allocated (the switching rows are not known in advance: the estimate is a floor)
    _refuse_oversized(system, t_end, storage, max_outputs, output_times,
                      DEFAULT_MEMORY_LIMIT_BYTES if memory_limit_bytes is None else memory_limit_bytes)
    asm = system.circuit
    rt = None
    if asm is not None:
        rt = ControllerRuntime(list(asm.circuit.controllers) + implied_controllers(asm.circuit), asm)
        system.sw = rt.sw  # the residual reads the runtime's switch vector in place
    bd = breakdown
    if bd is None and system.breakdown is not None:
        from .breakdown.events import BreakdownRuntime

        bd = BreakdownRuntime(system)
    machines = [m for m in (rt, bd) if m is not None]
    bounds = np.cumsum([0] + [m.n_slots for m in machines])
    policy = dict(event_policy or {})
    names, g, dirs = system.event_functions(pull_in_stretch, {k for k, v in policy.items() if v == "off"})
    n_ctl, n_phys = int(bounds[-1]), len(names)
    seg = [0.0]
    residual = system.residual
    counter = [0.0, 0]

    def resfn(tau, y, yp, res):
        t = seg[0] + tau
        if t != counter[0]:
            counter[0] = t
            counter[1] += 1
        residual(t, y, yp, res)

    jac_abs, _ = _jacfn_factory(system, "dense")

    def jacfn(tau, y, yp, res, cj, JJ):
        jac_abs(seg[0] + tau, y, yp, res, cj, JJ)

    options = dict(rtol=tol.rtol, atol=tol.atol, jacfn=jacfn, max_order=max_order, max_num_steps=max_num_steps,
                   max_step=max_step, algebraic_idx=system.algebraic_idx or None)
    if n_ctl + n_phys:
        def eventsfn(tau, y, yp, ev):
            t = seg[0] + tau
            for m, a, b in zip(machines, bounds[:-1], bounds[1:]):
                m.roots(t, y, ev[a:b])
            if n_phys:
                ev[n_ctl:] = g(t, y)

        eventsfn.terminal = [False] * (n_ctl + n_phys)
        eventsfn.direction = [1] * n_ctl + list(dirs)
        options.update(eventsfn=eventsfn, num_events=n_ctl + n_phys)
    solver = IDA(resfn, **options)

    events: list[Event] = []
    last_report: dict[str, float] = {}
    stopped = [False]

    def report(k: int, t: float, y: np.ndarray) -> None:
        name = names[k]
        if name in last_report and abs(t - last_report[name]) <= 1e-9 * max(abs(t), t_end):
            return
        last_report[name] = t
        act = policy.get(name, "stop")
        v = voltage_of(t, y) if voltage_of else float("nan")
        events.append(Event(name, float(t), float(y[system.iL] + system.lam0), float(v), act, _EVENT_TEXT[name]))
        stopped[0] = stopped[0] or act == "stop"

    wall0 = time.perf_counter()
    if rt is not None:
        rt.start(0.0)
    if y0 is None:
        y, _ = system.initial_state()
    else:
        y = np.array(y0, float)
    y = _settled(system, rt, 0.0, y)
    yp = system.consistent_derivative(0.0, y)
    if n_phys:  # an event already at or past its zero at the start
        for k, (gk, d) in enumerate(zip(g(0.0, y), dirs)):
            if d != 0 and d * gk >= 0.0:
                report(k, 0.0, y)
    rows = _Rows(max_outputs if output_times is None else 0, system)
    rows.add(0.0, y, rates_of(system, yp), system.lam_max)
    outs = None if output_times is None else np.asarray(output_times, float)
    j_out = 0 if outs is None else int(np.searchsorted(outs, 0.0, side="right"))
    edges = NextBreakpoint(system.iter_breakpoints(t_end), t_end)
    stats = {"steps": 0, "restarts": 0, "residual_evaluations": 0, "jacobian_evaluations": 0,
             "integration_intervals": 0}
    t = 0.0
    hook = system.needs_step_hook
    while t < t_end and not stopped[0]:
        deadline = min((m.deadline() for m in machines), default=math.inf)
        t_stop = min(edges.after(t * (1.0 + 1e-12)), deadline, t_end)
        seg[0] = t0 = t
        tau_stop = t_stop - t0
        stats["integration_intervals"] += 1
        n_before, changed = len(rt.log) if rt else 0, False
        try:
            _ida(solver.init_step, 0.0, y, yp)
            while True:
                res = _ida(solver.step, tau_stop, method="onestep", tstop=tau_stop)
                if not res.success:
                    raise _IdaFailure.of(res)
                t_new = t_stop if float(res.t) >= tau_stop else t0 + float(res.t)
                if outs is not None:  # IDA's own interpolation inside the step just taken
                    while j_out < len(outs) and outs[j_out] <= t_new:
                        o = _ida(solver.step, float(outs[j_out]) - t0, method="normal", tstop=tau_stop)
                        rows.add(float(outs[j_out]), o.y, rates_of(system, o.yp), system.lam_max)
                        j_out += 1
                stats["steps"] += t_new > t
                t, y, yp = t_new, np.array(res.y), np.array(res.yp)
                if hook:
                    system.lam_max = max(system.lam_max, y[system.iL] + system.lam0)
                if res.status == 2:
                    fired = np.array(res.i_events[-1])
                    for lst in (eventsfn._i, eventsfn._t, eventsfn._y, eventsfn._yp):
                        lst.clear()  # scikit-sundae keeps every root ever found: keep it O(1) per event
                    for k in np.nonzero(fired[n_ctl:])[0]:
                        report(int(k), t, y)
                    if stopped[0]:
                        rows.add(t, y, rates_of(system, yp), system.lam_max)
                        break
                    for m, a, b in zip(machines, bounds[:-1], bounds[1:]):
                        if fired[a:b].any() and m.on_roots(t, y, fired[a:b]):
                            changed = True
                    if changed:
                        break
                    continue
                if t >= t_stop:
                    break
                if outs is None:
                    rows.offer(t, y, yp, system.lam_max)
        except _IdaFailure as exc:
            t_fail, y_fail = (exc.t + t0, exc.y) if exc.t is not None else (t, y)
            raise _failure(system, exc.flag, str(exc), t_fail, y_fail, voltage_of, (t0, t_stop, counter[0])) from None
        stats["residual_evaluations"] += res.nfev
        stats["jacobian_evaluations"] += res.njev
        if stopped[0]:
            break
        for m in machines:
            if t >= m.deadline() * (1.0 - 1e-12):
                changed = m.on_time(t, y, 1e-12 * max(t, 1e-300)) or changed
        if bd is not None:
            for name, t_ev, j in bd.events[len([e for e in events if e.name == "hard_breakdown"]):]:
                act = "stop" if bd.stop else "flag"
                v = voltage_of(t_ev, y) if voltage_of else float("nan")
                events.append(Event(name, float(t_ev), float(y[system.iL] + system.lam0), float(v), act,
                                    f"hard breakdown in segment {j}: the channel did not clear within "
                                    f"{system.breakdown.clearing_time_s:g} s"))
            if bd.stop:
                rows.add(t, y, rates_of(system, yp), system.lam_max)
                stopped[0] = True
                break
            if changed:
                y = bd.apply_to_state(np.array(y, float))
        if rt is not None and len(rt.log) > max_transitions:
            raise SolverError(f"more than {max_transitions} controller transitions", t, rt.states(),
                              "a chattering controller: widen its hysteresis band or check its guards")
        if stop_when is not None and rt is not None and any(stop_when(tr) for tr in rt.log[n_before:]):
            rows.add(t, y, rates_of(system, yp), system.lam_max)
            break
        if t < t_end:
            y = _settled(system, rt, t, y)
            yp = system.consistent_derivative(t, y)
            stats["restarts"] += 1
            if changed:
                rows.add(t, y, rates_of(system, yp), system.lam_max)  # the state after the switching
        else:
            rows.add(t, y, rates_of(system, yp), system.lam_max)
    stats.update(transitions=len(rt.log) if rt else 0, wall_time_s=time.perf_counter() - wall0,
                 step_attempts=counter[1])
    if bd is not None:
        stats["breakdown_spikes"] = len(bd.spikes)
    ts, ys, rates, lmax = rows.arrays()
    stats["output_rows"] = len(ts)
    if not np.all(np.isfinite(ys)):
        bad = int(np.argmax(~np.all(np.isfinite(ys), axis=1)))
        raise SolverError("the solution became non-finite", float(ts[bad]), rt.states() if rt else {},
                          "a switch opened an inductor without a path for its current")
    return Solution(ts, ys, rates, lmax, events, stats, stopped[0] or t < t_end * (1 - 1e-12),
                    rt.switch_log() if rt else {}, bd.report() if bd is not None else None)
