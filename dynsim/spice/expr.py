"""Symbolic values that print as ngspice behavioural expressions.

The physics functions of dynsim (kinematics, constitutive laws, :class:`~dynsim.mechanics.Mechanics`, the
sheet-resistance law) use plain arithmetic on their arguments. Called with a :class:`Sym` instead of a
float, the very same functions return the ngspice expression of the quantity. That is how every block
"writes itself as SPICE" without the physics being written twice.

    >>> lam = Sym("l")
    >>> str(2 * lam**2 + lam**-4)      # the equibiaxial I1
    '2*(l*l)+1/(l*l*l*l)'

Printing keeps Python's evaluation order: an operand is parenthesised unless ngspice's precedence and left
associativity parse it into the same tree (``a-b-c`` is ``(a-b)-c``; ``a-(b-c)`` keeps its parentheses), so
ngspice rounds the way the residual does.

A symbol may carry its numeric ``value`` (a subckt parameter at its default, and anything computed from
parameters only). A comparison of such symbols has a truth value, so a physics function's structural
``if`` (``if self.mu_p > 0.0``: is the term present?) is decided at the scene's values; a comparison that
involves a node voltage has no truth value and raises (write it with :func:`where`).
"""

from __future__ import annotations

import math
import operator
from decimal import Decimal
from numbers import Real

import numpy as np

# precedence levels of ngspice's expression parser (higher binds tighter)
_TERNARY, _CMP, _ADD, _MUL, _ATOM = 0, 1, 2, 3, 9


def num(x: float) -> str:
    """A float as ngspice reads it: the shortest digits that round-trip (those of ``repr``), positional or
    scientific, whichever is shorter (``15360``, ``0.0625``, ``1e12``, ``8.8541878128e-12``); no unit
    suffixes; negative values in parentheses so that they are atoms."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite constant {x} in a SPICE expression")
    if x == 0.0:
        return "0"
    d = Decimal(repr(abs(x))).normalize()
    digits = "".join(map(str, d.as_tuple().digits))
    exponent = d.adjusted()
    sci = digits[0] + ("." + digits[1:] if len(digits) > 1 else "") + f"e{exponent}"
    pos = format(d, "f")
    s = pos if len(pos) <= len(sci) else sci
    return s if x > 0 else f"(-{s})"


def _value(x):
    return x.value if isinstance(x, Sym) else float(x)


def _text(x, min_prec: int) -> str:
    """The text of operand ``x``, in parentheses if it binds less tightly than ``min_prec``."""
    if not isinstance(x, Sym):
        return num(x)
    return x.s if x.p >= min_prec else f"({x.s})"


def _binary(a, b, op: str, prec: int, fn):
    va, vb = _value(a), _value(b)
    value = fn(va, vb) if va is not None and vb is not None else None
    # left operand at the same level: same tree (left associative); right operand: only tighter levels
    return Sym(f"{_text(a, prec)}{op}{_text(b, prec + 1)}", prec, value)


class Sym:
    """An ngspice expression ``s`` of precedence ``p``, with its numeric ``value`` where it is known.

    Arithmetic with floats and other Syms builds larger expressions."""

    __slots__ = ("s", "p", "value")

    def __init__(self, s: str, p: int = _ATOM, value: float | None = None):
        self.s = s
        self.p = p
        self.value = value

    def __str__(self) -> str:
        return self.s

    def __repr__(self) -> str:
        return f"Sym({self.s!r}, value={self.value!r})"

    def __bool__(self) -> bool:
        if self.value is None:
            raise TypeError(f"the truth of '{self.s}' depends on node voltages: write the condition with where()")
        return bool(self.value)

    # arithmetic -----------------------------------------------------------------------------------------
    def __add__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return _binary(self, o, "+", _ADD, operator.add)

    def __radd__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return _binary(o, self, "+", _ADD, operator.add)

    def __sub__(self, o):
        if isinstance(o, Real) and o == 0:
            return self
        return _binary(self, o, "-", _ADD, operator.sub)

    def __rsub__(self, o):
        if isinstance(o, Real) and o == 0:
            return -self
        return _binary(o, self, "-", _ADD, operator.sub)

    def __mul__(self, o):
        if isinstance(o, Real):
            if o == 0:
                return 0.0
            if o == 1:
                return self
        return _binary(self, o, "*", _MUL, operator.mul)

    def __rmul__(self, o):
        if isinstance(o, Real):
            if o == 0:
                return 0.0
            if o == 1:
                return self
        return _binary(o, self, "*", _MUL, operator.mul)

    def __truediv__(self, o):
        if isinstance(o, Real) and o == 1:
            return self
        return _binary(self, o, "/", _MUL, operator.truediv)

    def __rtruediv__(self, o):
        if isinstance(o, Real) and o == 0:
            return 0.0
        return _binary(o, self, "/", _MUL, operator.truediv)

    def __neg__(self):
        return Sym(f"(-{_text(self, _MUL)})", _ATOM, None if self.value is None else -self.value)

    def __pos__(self):
        return self

    def __pow__(self, p):
        if isinstance(p, Real) and float(p).is_integer():
            # integer powers as products: exact derivatives in ngspice, no domain restriction
            k = int(p)
            if k == 0:
                return 1.0
            if k == 1:
                return self
            value = None if self.value is None else self.value ** k
            if k == -1:
                return Sym(f"1/{_text(self, _MUL + 1)}", _MUL, value)
            body = "*".join([_text(self, _ATOM)] * abs(k))
            return Sym(body, _MUL, value) if k > 0 else Sym(f"1/({body})", _MUL, value)
        vp = _value(p)
        value = self.value ** vp if self.value is not None and vp is not None else None
        return Sym(f"pow({self.s},{_text(p, _TERNARY)})", _ATOM, value)

    def __rpow__(self, b):
        return Sym(f"pow({num(b)},{self.s})", _ATOM, None if self.value is None else float(b) ** self.value)

    # comparisons, for where() and for structural decisions at known values -----------------------------
    def __lt__(self, o):
        return _binary(self, o, "<", _CMP, operator.lt)

    def __gt__(self, o):
        return _binary(self, o, ">", _CMP, operator.gt)

    def __le__(self, o):
        return _binary(self, o, "<=", _CMP, operator.le)

    def __ge__(self, o):
        return _binary(self, o, ">=", _CMP, operator.ge)


def call(name: str, *args, value: float | None = None) -> Sym:
    """The expression ``name(arg, ...)`` (an ngspice function or a ``.func``)."""
    return Sym(f"{name}({','.join(_text(a, _TERNARY) for a in args)})", _ATOM, value)


def where(cond, a, b):
    """``a if cond else b`` for floats, elementwise for arrays, ngspice's ternary for a symbolic condition."""
    if isinstance(cond, Sym):
        va, vb = _value(a), _value(b)
        value = None if cond.value is None or va is None or vb is None else (va if cond.value else vb)
        return Sym(f"{_text(cond, _CMP)} ? {_text(a, _CMP)} : {_text(b, _CMP)}", _TERNARY, value)
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


def maximum(a, b):
    """max(a, b) for floats, elementwise for arrays, ngspice's max() for symbols."""
    if isinstance(a, Sym) or isinstance(b, Sym):
        va, vb = _value(a), _value(b)
        return call("max", a, b, value=None if va is None or vb is None else max(va, vb))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.maximum(a, b)
    return max(a, b)
