"""dynsim.roots against closed forms and scipy.optimize: the plan's root finder and bounded minimiser (they
replace scipy on the plan's path so that a run does not import scipy.optimize, issue 12 item 5)."""

import math

import pytest
from scipy.optimize import brentq as scipy_brentq
from scipy.optimize import minimize_scalar

from dynsim import builtin
from dynsim import mechanics
from dynsim.analysis import quasistatic as qs
from dynsim.roots import bounded_minimum, bracketed_root

# (f, a, b, root): smooth, steep, flat-at-the-root, kinked and tiny functions with one sign change
ROOT_CASES = [
    (lambda x: x**3 - 2 * x - 5, 2.0, 3.0, None),
    (lambda x: math.exp(x) - 1e4, 0.0, 20.0, math.log(1e4)),
    (lambda x: (x - 1.3) ** 3 + 1e-9 * (x - 1.3), 0.0, 2.0, 1.3),  # nearly a triple root
    (lambda x: math.tanh(50 * (x - 0.2)), -1.0, 1.0, 0.2),  # steep: false position alone would crawl
    (lambda x: abs(x - 0.7) ** 0.5 * math.copysign(1.0, x - 0.7), 0.0, 1.0, 0.7),
    (lambda x: math.cos(x) - x, 0.0, 1.0, None),
    (lambda x: 1e-300 * (x - 0.25), 0.0, 1.0, 0.25),         # tiny values
    (lambda x: x**2 - 2.0, 0.0, 1e6, math.sqrt(2.0)),       # a convex function over a wide bracket
    (lambda x: (x - 0.3) ** 9, 0.0, 1.0, 0.3),               # a 9-fold root: false position alone stalls
]
TOLERANCES = [(2e-12, 4 * 2.220446049250313e-16), (1e-14, 1e-13), (1e-6, 1e-6)]


@pytest.mark.parametrize("case", range(len(ROOT_CASES)))
@pytest.mark.parametrize("tol", TOLERANCES)
def test_the_root_is_within_its_tolerance_of_the_true_root_and_of_scipys(case, tol):
    f, a, b, exact = ROOT_CASES[case]
    xtol, rtol = tol
    x = bracketed_root(f, a, b, xtol=xtol, rtol=rtol)
    theirs = scipy_brentq(f, a, b, xtol=xtol, rtol=rtol, maxiter=500)
    true = exact if exact is not None else scipy_brentq(f, a, b, xtol=1e-300, rtol=4 * 2.220446049250313e-16)
    assert abs(x - true) <= xtol + rtol * abs(true) + 4 * 2.220446049250313e-16 * abs(true), (x, true)
    assert abs(x - theirs) <= 2 * (xtol + rtol * abs(true)) + 8 * 2.220446049250313e-16 * abs(true)


@pytest.mark.parametrize("case", range(len(ROOT_CASES)))
def test_it_takes_at_most_about_four_bisections_worth_of_evaluations(case):
    """A bisection whenever three steps have not halved the bracket: never more than ~4 x bisection's count
    (without that guard the 9-fold root does not converge in 300 evaluations)."""
    f, a, b, _ = ROOT_CASES[case]
    calls = [0]

    def counted(x):
        calls[0] += 1
        return f(x)

    bracketed_root(counted, a, b, xtol=1e-14, rtol=1e-13)
    bisections = math.ceil(math.log2((b - a) / 1e-14))
    assert calls[0] <= 4 * bisections + 6, calls[0]


def test_smooth_roots_converge_superlinearly():
    """On a smooth simple root far fewer evaluations than bisection (which needs 47 here)."""
    calls = [0]

    def f(x):
        calls[0] += 1
        return math.cos(x) - x

    bracketed_root(f, 0.0, 1.0, xtol=1e-14, rtol=1e-13)
    assert calls[0] <= 15, calls[0]


def test_a_bracket_without_a_sign_change_an_exact_end_root_and_no_convergence():
    with pytest.raises(ValueError, match="different signs"):
        bracketed_root(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        bracketed_root(lambda x: x, -1.0, 1.0, xtol=0.0)
    assert bracketed_root(lambda x: x - 2.0, 2.0, 5.0) == 2.0
    with pytest.raises(RuntimeError, match="converge"):
        bracketed_root(lambda x: math.exp(x) - 2.0, 0.0, 1.0, xtol=1e-300, rtol=1e-15, maxiter=2)


# (f, lo, hi, xatol, the minimiser)
MIN_CASES = [
    (lambda x: (x - 0.3) ** 2 + 1.0, -1.0, 2.0, 1e-5, 0.3),
    (lambda x: math.cosh(3 * (x - 1.1)), 0.0, 4.0, 1e-13, 1.1),
    (lambda x: abs(x - 0.45), 0.0, 1.0, 1e-10, 0.45),        # a kink
    (lambda x: x**4 - x**2, 0.1, 2.0, 1e-13, math.sqrt(0.5)),
    (lambda x: -x, 0.0, 1.0, 1e-8, 1.0),                     # the minimum is at the bound
]


@pytest.mark.parametrize("case", range(len(MIN_CASES)))
def test_the_minimum_is_within_its_resolution_of_the_true_one_and_of_scipys(case):
    """Within max(xatol, sqrt(eps) |x|) of the minimiser (scipy resolves no better: both compare values), and
    never above scipy's minimum value by more than rounding."""
    f, lo, hi, xatol, exact = MIN_CASES[case]
    x, fx = bounded_minimum(f, lo, hi, xatol=xatol)
    resolution = max(xatol, math.sqrt(2.220446049250313e-16) * abs(exact))
    assert abs(x - exact) <= 2 * resolution, (x, exact)
    assert fx == f(x)
    ref = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    assert abs(x - ref.x) <= 4 * resolution
    assert fx <= ref.fun + 1e-12 * max(abs(ref.fun), 1.0) + abs(f(exact + resolution) - f(exact))


@pytest.mark.parametrize("name", ["gent_snap_through", "vhb_pull_in", "gent_prestretched_vhb"])
def test_the_plans_equilibria_are_scipys(name, monkeypatch):
    """The rest stretch, the EMI and the snap target of the quasi-static curve that every plan computes, with
    dynsim.roots and with scipy.optimize in its place: the same stretches within the tolerances the callers ask
    for (xtol 1e-14, rtol 1e-13; the rest stretch's rtol 1e-14)."""
    scene = builtin.load(name)
    ours = qs.solve_quasistatic(scene)

    def scipy_min(f, lo, hi, xatol):
        m = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
        return m.x, m.fun

    monkeypatch.setattr(qs, "bracketed_root", lambda f, a, b, **kw: scipy_brentq(f, a, b, **kw))
    monkeypatch.setattr(qs, "bounded_minimum", scipy_min)
    monkeypatch.setattr(mechanics, "bracketed_root", lambda f, a, b, **kw: scipy_brentq(f, a, b, **kw))
    theirs = qs.solve_quasistatic(scene)
    close = lambda x, y: abs(x - y) <= 2 * (1e-14 + 1e-13 * abs(y))  # noqa: E731  both within tol of the root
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
