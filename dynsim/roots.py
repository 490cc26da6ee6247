"""Bracketing root finding and bounded minimisation in one variable, without ``scipy.optimize``.

Importing ``scipy.optimize`` costs 0.2-0.3 s in a fresh process (issue 12 item 5), and the plan calls a root
finder on every scene (the rest stretch, the folds of the quasi-static curve). These two functions are ports
of the algorithms scipy uses, with the same double arithmetic in the same order, so they return scipy's
answers (``tests/test_startup_roots.py`` compares them with scipy):

- :func:`brentq`: Brent's method (R. P. Brent, *Algorithms for Minimization without Derivatives*, 1973,
  chapter 4) as written in scipy's ``optimize/Zeros/brentq.c``: inverse quadratic interpolation, secant, and
  bisection when those do not shrink the bracket fast enough.
- :func:`bounded_minimum`: Brent's golden-section search with parabolic steps on a closed interval, as
  ``scipy.optimize.minimize_scalar(method="bounded")``.
"""

from __future__ import annotations

import math
from typing import Callable

_EPS = 2.220446049250313e-16  # DBL_EPSILON


def brentq(f: Callable[[float], float], a: float, b: float, xtol: float = 2e-12, rtol: float = 4 * _EPS,
           maxiter: int = 100) -> float:
    """A root of ``f`` in the bracket ``[a, b]`` (``f(a)`` and ``f(b)`` of opposite signs).

    Parameters
    ----------
    f : callable
        ``f(x) -> float``, continuous on the bracket.
    a, b : float
        The bracket's ends, in either order.
    xtol, rtol : float
        The root is located to within ``xtol + rtol * |x|`` (scipy's meaning; ``rtol >= 4 eps``).
    maxiter : int
        At most this many evaluations after the two ends.

    Returns
    -------
    float
        The root.

    Raises
    ------
    ValueError
        No sign change over the bracket, or tolerances out of range.
    RuntimeError
        Not converged in ``maxiter`` iterations.
    """
    if not xtol > 0 or not rtol >= 4 * _EPS:
        raise ValueError(f"xtol = {xtol} must be > 0 and rtol = {rtol} >= {4 * _EPS}")
    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = float(f(xpre)), float(f(xcur))
    if math.isnan(fpre) or math.isnan(fcur):
        raise ValueError(f"f is NaN at an end of the bracket [{a}, {b}]")
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    if (fpre > 0.0) == (fcur > 0.0):
        raise ValueError(f"f({a}) = {fpre} and f({b}) = {fcur} must have different signs")
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and (fpre > 0.0) != (fcur > 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):  # xcur is the best estimate so far
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic interpolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):  # the interpolation is good enough
                spre, scur = scur, stry
            else:
                spre = scur = sbis
        else:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = float(f(xcur))
    raise RuntimeError(f"brentq did not converge in {maxiter} iterations on [{a}, {b}]; last x = {xcur}")


def bounded_minimum(f: Callable[[float], float], lo: float, hi: float, xatol: float = 1e-5,
                    maxiter: int = 500) -> tuple[float, float]:
    """A local minimum of ``f`` on ``[lo, hi]``: ``(x, f(x))``.

    Parameters
    ----------
    f : callable
        ``f(x) -> float`` on the interval.
    lo, hi : float
        The interval, ``lo <= hi``, both finite.
    xatol : float
        Absolute tolerance on ``x``.
    maxiter : int
        At most this many evaluations of ``f``.

    Returns
    -------
    tuple of float
        The abscissa and the value there.
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"bounds ({lo}, {hi}) must be finite")
    if lo > hi:
        raise ValueError(f"the lower bound {lo} exceeds the upper bound {hi}")
    sqrt_eps = math.sqrt(2.2e-16)  # scipy's constant, not DBL_EPSILON, for the same iterates
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = float(lo), float(hi)
    fulc = a + golden_mean * (b - a)
    nfc = xf = fulc
    rat = e = 0.0
    fx = float(f(xf))
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # try a parabola through the three best points
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r, e = e, rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * _sign_or_one(xm - xf)
            else:
                golden = True
        if golden:
            e = (a - xf) if xf >= xm else (b - xf)
            rat = golden_mean * e
        x = xf + _sign_or_one(rat) * max(abs(rat), tol1)
        fu = float(f(x))
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc == xf or fulc == nfc:
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxiter:
            raise RuntimeError(f"bounded_minimum did not converge in {maxiter} evaluations on [{lo}, {hi}]")
    return xf, fx


def _sign_or_one(x: float) -> float:
    """numpy's ``sign(x) + (x == 0)``: -1 or 1 (a zero counts as positive)."""
    return -1.0 if x < 0.0 else 1.0
