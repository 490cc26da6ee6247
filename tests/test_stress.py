"""Stress suite (issue 13): numerically hard scenes, each ending in its stated outcome.

Every case ends with the energy ledger closed at its tolerance or with the specific physical event; never a
NaN, a hang (a wall-clock guard) or a silently truncated result. The slow cases carry ``@pytest.mark.slow``;
CI runs them all.
"""

from __future__ import annotations

import contextlib
import signal

import numpy as np
import pytest

from dynsim.errors import DynsimError
from dynsim.simulation import Simulation

from stress_cases import cases


@contextlib.contextmanager
def wall_clock_guard(seconds: float):
    """Raise TimeoutError in this thread if the block runs longer than ``seconds`` (the residual runs Python
    code every step, so the alarm is delivered inside IDA's loop)."""

    def _alarm(signum, frame):
        raise TimeoutError(f"no result within {seconds} s: a hang")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


CASES = cases()


def _marks(c):
    marks = [pytest.mark.slow] if c.slow else []
    if c.known_defect:
        marks.append(pytest.mark.xfail(strict=True, reason=c.known_defect))
    return marks


@pytest.mark.parametrize("case", [pytest.param(c, id=c.name, marks=_marks(c)) for c in CASES])
def test_stress_case_ends_in_its_outcome(case):
    with wall_clock_guard(case.wall_limit_s):
        sim = Simulation(case.scene)
        r = sim.run()
        names = ["stretch", "current_A", "terminal_voltage_V", "maxwell_stress_Pa", "charge_C"]
        data = {n: r[n] for n in names}
    t = r.t
    # no NaN anywhere, no truncation: time increases and covers the run (to its end, or to the stop event)
    for n, v in data.items():
        assert np.all(np.isfinite(v)), n
        assert len(v) == len(t)
    assert np.all(np.diff(t) >= 0)
    stops = [e for e in r.events if e.action == "stop"]
    if case.outcome == "ledger":
        assert not stops, f"unexpected stop: {stops}"
        assert t[-1] == pytest.approx(case.scene.analysis.t_end_s, rel=1e-12)
        led = r.ledger()
        assert led["relative_residual"] < case.ledger_factor * case.scene.analysis.rtol, led
    else:
        assert stops and stops[0].name == case.outcome, r.events
        assert t[-1] == pytest.approx(stops[0].time_s, rel=1e-9)
        assert t[-1] < case.scene.analysis.t_end_s
    if case.checks.get("switchings"):
        assert sum(on for log in r.solution.switch_log.values() for _, on in log) >= case.checks["switchings"]
    if case.checks.get("spikes"):
        assert len(r.solution.breakdown["spikes"]) >= case.checks["spikes"]
    if case.checks.get("passes_emi"):
        lam_emi = sim.plan.pull_in_stretch
        assert lam_emi is not None
        lam = data["stretch"]
        assert lam[-1] > 1.2 * lam_emi  # through the EMI stretch onto the stiffening branch
        # charge control: the stretch grows monotonically with the charge (no jump across the fold)
        q = data["charge_C"]
        rising = np.diff(q) > 0
        assert np.all(np.diff(lam)[rising] > -1e-6 * lam[-1])


def test_every_stress_case_is_distinct_and_valid():
    names = [c.name for c in CASES]
    assert len(set(names)) == len(names)
    for c in CASES:
        assert c.outcome in ("ledger", "pull_in", "gent_lock", "percolation_loss"), c.outcome


def test_wall_clock_guard_fires():
    """The guard itself must be able to fail a hanging run."""
    import time

    with pytest.raises(TimeoutError):
        with wall_clock_guard(0.05):
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < 2.0:
                sum(range(1000))


def test_a_failed_run_raises_a_dynsim_error_not_a_nan():
    """A run that cannot complete (a hard limit on the work per output) raises a DynsimError, never returns."""
    c = next(c for c in CASES if c.name == "edges_1ns_kV")
    sc = c.scene.replace(analysis={"max_step_s": 1e-12, "t_end_s": 1e-3})
    with wall_clock_guard(60.0):
        with pytest.raises(DynsimError):
            Simulation(sc).run()
