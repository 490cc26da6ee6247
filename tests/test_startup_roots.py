"""dynsim.roots against scipy.optimize: the plan's root finder and bounded minimiser must give scipy's answers
(they replace it on the plan's path so that a run does not import scipy.optimize, issue 12 item 5)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq as scipy_brentq
from scipy.optimize import minimize_scalar

from dynsim import builtin
from dynsim import mechanics
from dynsim.analysis import quasistatic as qs
from dynsim.roots import bounded_minimum, brentq

# (f, a, b): smooth, steep, flat-at-the-root, kinked and oscillating functions with one sign change
ROOT_CASES = [
    (lambda x: x**3 - 2 * x - 5, 2.0, 3.0),
    (lambda x: math.exp(x) - 1e4, 0.0, 20.0),
    (lambda x: (x - 1.3) ** 3 + 1e-9 * (x - 1.3), 0.0, 2.0),  # nearly a triple root: many bisection steps
    (lambda x: math.tanh(50 * (x - 0.2)), -1.0, 1.0),  # steep: the interpolation is rejected often
    (lambda x: abs(x - 0.7) ** 0.5 * math.copysign(1.0, x - 0.7), 0.0, 1.0),
    (lambda x: math.cos(x) - x, 0.0, 1.0),
    (lambda x: 1e-300 * (x - 0.25), 0.0, 1.0),         # tiny values
]


@pytest.mark.parametrize("case", range(len(ROOT_CASES)))
@pytest.mark.parametrize("tol", [(2e-12, 4 * 2.220446049250313e-16), (1e-14, 1e-13), (1e-6, 1e-6)])
def test_brentq_returns_scipys_root(case, tol):
    f, a, b = ROOT_CASES[case]
    xtol, rtol = tol
    ours, theirs = brentq(f, a, b, xtol=xtol, rtol=rtol), scipy_brentq(f, a, b, xtol=xtol, rtol=rtol)
    # the same algorithm in the same arithmetic order: the same double (within the tolerance at the least)
    assert ours == theirs
    assert abs(ours - theirs) <= xtol + rtol * abs(theirs)


def test_brentq_refuses_a_bracket_without_a_sign_change_and_returns_an_exact_end_root():
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    assert brentq(lambda x: x - 2.0, 2.0, 5.0) == 2.0
    with pytest.raises(RuntimeError, match="converge"):
        brentq(lambda x: math.exp(x) - 2.0, 0.0, 1.0, xtol=1e-300, rtol=1e-15, maxiter=2)


MIN_CASES = [
    (lambda x: (x - 0.3) ** 2 + 1.0, -1.0, 2.0, 1e-5),
    (lambda x: math.cosh(3 * (x - 1.1)), 0.0, 4.0, 1e-13),
    (lambda x: abs(x - 0.45), 0.0, 1.0, 1e-10),        # a kink: golden-section steps only
    (lambda x: x**4 - x**2, 0.1, 2.0, 1e-13),
    (lambda x: -x, 0.0, 1.0, 1e-8),                    # the minimum is at the bound
]


@pytest.mark.parametrize("case", range(len(MIN_CASES)))
def test_bounded_minimum_returns_scipys_minimum(case):
    f, lo, hi, xatol = MIN_CASES[case]
    x, fx = bounded_minimum(f, lo, hi, xatol=xatol)
    ref = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    assert ref.success
    assert x == ref.x and fx == ref.fun


@pytest.mark.parametrize("name", ["gent_snap_through", "vhb_pull_in", "gent_prestretched_vhb"])
def test_the_plans_equilibria_are_scipys(name, monkeypatch):
    """The rest stretch, the EMI and the snap target of the quasi-static curve that every plan computes, with
    dynsim.roots and with scipy.optimize in its place (as the plan did before): the same stretches, within the
    tolerances the callers ask for (xtol 1e-14, rtol 1e-13)."""
    scene = builtin.load(name)
    ours = qs.solve_quasistatic(scene)

    def scipy_min(f, lo, hi, xatol):
        m = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
        return m.x, m.fun

    monkeypatch.setattr(qs, "brentq", lambda f, a, b, **kw: scipy_brentq(f, a, b, **kw))
    monkeypatch.setattr(qs, "bounded_minimum", scipy_min)
    monkeypatch.setattr(mechanics, "brentq", lambda f, a, b, **kw: scipy_brentq(f, a, b, **kw))
    theirs = qs.solve_quasistatic(scene)
    close = lambda x, y: abs(x - y) <= 1e-14 + 1e-13 * abs(y)  # noqa: E731
    assert close(ours.rest_stretch, theirs.rest_stretch)
    assert (ours.emi is None) == (theirs.emi is None)
    if ours.emi is not None:
        assert close(ours.emi.stretch, theirs.emi.stretch)
        assert (ours.snap.stretch is None) == (theirs.snap.stretch is None)
        if ours.snap.stretch is not None:
            assert close(ours.snap.stretch, theirs.snap.stretch)
    if name != "gent_prestretched_vhb":
        assert ours.emi is not None, f"{name} has an EMI fold: the fold search was exercised"
    else:
        assert ours.rest_stretch > 1.5, "the dead load's rest stretch was found by the root finder"
