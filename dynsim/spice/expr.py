"""Symbolic values that print as ngspice behavioural expressions.

The physics functions of dynsim (kinematics, constitutive laws, :class:`~dynsim.mechanics.Mechanics`, the
sheet-resistance law) use plain arithmetic on their arguments. Called with a :class:`Sym` instead of a
float, the very same functions return the ngspice expression of the quantity. That is how every block
"writes itself as SPICE" without the physics being written twice.

    >>> lam = Sym("(1.5+v(x))")
    >>> str(2 * lam**2 + lam**-4)      # the equibiaxial I1
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np


def num(x: float) -> str:
    """A float as ngspice reads it (no unit suffixes, full precision)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite constant {x} in a SPICE expression")
    return repr(x) if x >= 0 else f"({x!r})"


def _s(x) -> str:
    return x.s if isinstance(x, Sym) else num(x)


class Sym:
    """An ngspice expression. Arithmetic with floats and other Syms builds larger expressions."""

    __slots__ = ("s",)

    def __init__(self, s: str):
        self.s = s

    def __str__(self) -> str:
        return self.s

    def __repr__(self) -> str:
        return f"Sym({self.s!r})"

    # arithmetic -----------------------------------------------------------------------------------------
    def __add__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return Sym(f"({self.s}+{_s(o)})")

    def __radd__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return Sym(f"({_s(o)}+{self.s})")

    def __sub__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return Sym(f"({self.s}-{_s(o)})")

    def __rsub__(self, o):
        return Sym(f"({_s(o)}-{self.s})")

    def __mul__(self, o):
        if isinstance(o, Real):
            if o == 0:
                return 0.0
            if o == 1:
                return self
        return Sym(f"({self.s}*{_s(o)})")

    def __rmul__(self, o):
        return self.__mul__(o)

    def __truediv__(self, o):
        if isinstance(o, Real) and o == 1:
            return self
        return Sym(f"({self.s}/{_s(o)})")

    def __rtruediv__(self, o):
        if isinstance(o, Real) and o == 0:
            return 0.0
        return Sym(f"({_s(o)}/{self.s})")

    def __neg__(self):
        return Sym(f"(-{self.s})")

    def __pos__(self):
        return self

    def __pow__(self, p):
        if isinstance(p, Real) and float(p).is_integer():
            k = int(p)
            if k == 0:
                return 1.0
            body = "*".join([self.s] * abs(k))
            return Sym(f"({body})") if k > 0 else Sym(f"(1/({body}))")
        return Sym(f"pow({self.s},{_s(p)})")

    # comparisons, for where() ---------------------------------------------------------------------------
    def __lt__(self, o):
        return Sym(f"({self.s}<{_s(o)})")

    def __gt__(self, o):
        return Sym(f"({self.s}>{_s(o)})")


def where(cond, a, b):
    """``a if cond else b`` for floats, elementwise for arrays, ngspice's ternary for a symbolic condition."""
    if isinstance(cond, Sym):
        return Sym(f"({cond.s} ? {_s(a)} : {_s(b)})")
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


def maximum(a, b):
    """max(a, b) for floats, elementwise for arrays, ngspice's max() for symbols."""
    if isinstance(a, Sym) or isinstance(b, Sym):
        return Sym(f"max({_s(a)},{_s(b)})")
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.maximum(a, b)
    return max(a, b)
