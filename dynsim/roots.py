"""Bracketing root finding and bounded minimisation in one variable, without ``scipy.optimize``.

Importing ``scipy.optimize`` costs 0.2-0.3 s in a fresh process (issue 12 item 5), and the plan needs a root
finder on every scene (the rest stretch, the folds of the quasi-static curve, a clearing's energy). Both
functions here are small and our own; ``tests/test_roots.py`` holds them to scipy's answers within the
tolerance asked for and to closed forms.

- :func:`bracketed_root`: false position with the Illinois weighting (the end kept twice in a row has its value
  halved, so that a convex function does not pin one end), every iterate at least the tolerance inside the
  bracket, and a bisection whenever three steps have not halved the bracket: never slower than about four
  times bisection, superlinear on smooth functions.
- :func:`bounded_minimum`: golden-section search, whose bracket shrinks by 0.618 per evaluation. A minimum is
  located only to about ``sqrt(eps) |x|`` by comparing values (near it ``f`` is flat to rounding), so that is
  the floor of its tolerance.
"""

from __future__ import annotations

import math
from typing import Callable

_EPS = 2.220446049250313e-16  # DBL_EPSILON
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)  # 0.618...: the bracket's ratio per golden-section step


def bracketed_root(f: Callable[[float], float], a: float, b: float, xtol: float = 2e-12,
                   rtol: float = 4 * _EPS, maxiter: int = 300) -> float:
    """A root of ``f`` in the bracket ``[a, b]`` (``f(a)`` and ``f(b)`` of opposite signs).

    Parameters
    ----------
    f : callable
        ``f(x) -> float``, continuous on the bracket.
    a, b : float
        The bracket's ends, in either order.
    xtol, rtol : float
        The root is located to within ``xtol + rtol |x|`` (``xtol > 0``, ``rtol >= 4 eps``).
    maxiter : int
        At most this many evaluations after the two ends.

    Returns
    -------
    float
        The root: an exact zero of ``f`` if one is met, else the middle of a bracket no wider than twice the
        tolerance.

    Raises
    ------
    ValueError
        No sign change over the bracket, a NaN at an end, or tolerances out of range.
    RuntimeError
        Not converged in ``maxiter`` evaluations.
    """
    if not xtol > 0 or not rtol >= 4 * _EPS:
        raise ValueError(f"xtol = {xtol} must be > 0 and rtol = {rtol} >= {4 * _EPS}")
    lo, hi = sorted((float(a), float(b)))
    f_lo, f_hi = float(f(lo)), float(f(hi))
    if math.isnan(f_lo) or math.isnan(f_hi):
        raise ValueError(f"f is NaN at an end of the bracket [{a}, {b}]")
    if f_lo == 0.0:
        return lo
    if f_hi == 0.0:
        return hi
    if (f_lo > 0.0) == (f_hi > 0.0):
        raise ValueError(f"f({a}) = {f(a)} and f({b}) = {f(b)} must have different signs")
    w_lo, w_hi = f_lo, f_hi  # the values false position interpolates (Illinois: halved when an end is kept)
    kept = 0  # -1: lo was kept by the last step, +1: hi was
    widths = [math.inf] * 3  # the bracket's width before each of the last three steps
    for _ in range(maxiter):
        mid = 0.5 * (lo + hi)
        tol = xtol + rtol * abs(mid)
        if hi - lo <= 2.0 * tol:
            return mid
        if hi - lo > 0.5 * widths[0]:  # three steps without halving: bisect
            x = mid
        else:
            x = hi - w_hi * (hi - lo) / (w_hi - w_lo)
            if not lo < x < hi:  # rounding of a tiny denominator
                x = mid
        x = min(max(x, lo + tol), hi - tol)  # at least tol inside: each step shrinks the bracket
        widths = widths[1:] + [hi - lo]
        fx = float(f(x))
        if fx == 0.0:
            return x
        if math.isnan(fx):
            raise ValueError(f"f({x}) is NaN inside the bracket [{a}, {b}]")
        if (fx > 0.0) == (f_lo > 0.0):  # the root is in [x, hi]: hi is kept
            lo, f_lo, w_lo = x, fx, fx
            w_hi = 0.5 * w_hi if kept == 1 else w_hi
            kept = 1
        else:
            hi, f_hi, w_hi = x, fx, fx
            w_lo = 0.5 * w_lo if kept == -1 else w_lo
            kept = -1
    raise RuntimeError(f"bracketed_root did not converge in {maxiter} evaluations on [{a}, {b}]; "
                       f"bracket [{lo}, {hi}]")


def bounded_minimum(f: Callable[[float], float], lo: float, hi: float, xatol: float = 1e-5,
                    maxiter: int = 500) -> tuple[float, float]:
    """A local minimum of ``f`` on ``[lo, hi]`` by golden-section search: ``(x, f(x))``.

    Parameters
    ----------
    f : callable
        ``f(x) -> float`` on the interval, unimodal there for the global minimum (else a local one).
    lo, hi : float
        The interval, ``lo <= hi``, both finite.
    xatol : float
        Absolute tolerance on ``x``; at least ``sqrt(eps) |x|`` is used (the resolution of a minimum found by
        comparing values).
    maxiter : int
        At most this many evaluations of ``f``.

    Returns
    -------
    tuple of float
        The best abscissa evaluated and the value there.
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"bounds ({lo}, {hi}) must be finite")
    if lo > hi:
        raise ValueError(f"the lower bound {lo} exceeds the upper bound {hi}")
    a, b = float(lo), float(hi)
    x1, x2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    f1, f2 = float(f(x1)), float(f(x2))
    for _ in range(maxiter - 2):
        if b - a <= 2.0 * max(xatol, math.sqrt(_EPS) * max(abs(x1), abs(x2))):
            break
        if f1 <= f2:  # the minimum is in [a, x2]: x1 becomes the new upper probe
            b, x2, f2 = x2, x1, f1
            x1 = b - _GOLDEN * (b - a)
            f1 = float(f(x1))
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GOLDEN * (b - a)
            f2 = float(f(x2))
    else:
        raise RuntimeError(f"bounded_minimum did not converge in {maxiter} evaluations on [{lo}, {hi}]")
    return (x1, f1) if f1 <= f2 else (x2, f2)
