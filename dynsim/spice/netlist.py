"""Netlist text with short lines: named parameters and functions, elements, continuation lines.

A :class:`Netlist` collects the definitions (``.param`` and ``.func``) and the element lines of one block of
text. The physics functions print through it: :meth:`Netlist.func` evaluates a Python function on symbolic
arguments (:mod:`dynsim.spice.expr`) once and defines it as an ngspice ``.func``, so that a law used in
several places is written once and called by name; :class:`Functions` does this for chosen methods of an
object (the mode's kinematics, the mechanics' stresses). Every line is wrapped below :data:`LINE_MAX`
characters with ngspice continuation lines (``+ ...``; ngspice joins them with a space).
"""

from __future__ import annotations

import re
from typing import Callable

from .expr import Sym, call, num

LINE_MAX = 160  # characters per netlist line at most (ngspice joins continuation lines: expressions may be longer)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*$")


def _is_exponent_sign(text: str, i: int) -> bool:
    """Whether ``text[i]`` (a + or -) is the sign of a number's exponent, as in ``1e-12``."""
    if i < 2 or text[i - 1] not in "eE":
        return False
    k = i - 2
    while k >= 0 and (text[k].isdigit() or text[k] == "."):
        k -= 1
    return k < i - 2 and (k < 0 or not (text[k].isalnum() or text[k] == "_"))


def _breaks(text: str, limit: int) -> list[tuple[int, int, int]]:
    """Candidate breaks in ``text[:limit]``: (position after the break, depth in parentheses, rank), rank 0
    after a space, 1 after + or -, 2 after * or /; never inside a name or a number."""
    out, depth = [], 0
    for i, c in enumerate(text[:limit]):
        if c in "({":
            depth += 1
        elif c in ")}":
            depth -= 1
        elif c == " ":
            out.append((i + 1, depth, 0))
        elif c in "+-" and not _is_exponent_sign(text, i):
            out.append((i + 1, depth, 1))
        elif c in "*/":
            out.append((i + 1, depth, 2))
    return out


def wrap(text: str, width: int = LINE_MAX) -> list[str]:
    """``text`` as lines of at most ``width`` characters, continued with ``+ ``: it breaks in the last
    third of a line after a space or an operator, preferring the outermost parentheses, then spaces, then
    + and -, then * and /."""
    lines, prefix = [], ""
    while len(prefix) + len(text) > width:
        limit = width - len(prefix)
        candidates = [b for b in _breaks(text, limit) if b[0] <= limit]
        late = [b for b in candidates if b[0] > limit * 2 // 3] or candidates
        if not late:
            raise ValueError(f"cannot break a netlist line below {width} characters: {text[:80]}...")
        cut = min(late, key=lambda b: (b[1], b[2], -b[0]))[0]
        lines.append(prefix + text[:cut].rstrip())
        text, prefix = text[cut:].lstrip(), "+ "
    lines.append(prefix + text)
    return lines


class Netlist:
    """Definitions and elements of one block of netlist text (a ``.subckt`` or a deck's top level)."""

    def __init__(self) -> None:
        self.definitions: list[str] = []
        self.elements: list[str] = []
        self._names: set[str] = set()

    def reserve(self, name: str) -> None:
        """Claim ``name`` (ngspice names are case-insensitive): a second definition of it raises."""
        if not _IDENT.match(name) or name.lower() in self._names:
            raise ValueError(f"netlist name {name!r} is not a new identifier")
        self._names.add(name.lower())

    def param(self, name: str, expr, doc: str = "", always: bool = False) -> Sym | float:
        """``.param name={expr}``; returns the symbol ``name`` (with the expression's value). A plain number
        or a bare name is returned as it is (nothing to name) unless ``always``."""
        symbolic = isinstance(expr, Sym)
        if not always and (not symbolic or _IDENT.match(expr.s)):
            return expr if symbolic else float(expr)
        value = expr.value if symbolic else float(expr)
        if value is None:
            raise ValueError(f".param {name} would depend on node voltages: {expr}")
        self.reserve(name)
        if doc:
            self.definitions.append(f"* {doc}")
        self.definitions.extend(wrap(f".param {name}={{{expr}}}" if symbolic else f".param {name}={num(expr)}"))
        return Sym(name, value=value)

    def func(self, name: str, args: tuple[str, ...], fn: Callable, doc: str = "") -> Callable:
        """Define ``.func name(args) {fn(*args)}`` and return a callable that writes its calls.

        A body that does not depend on its arguments is named as a ``.param`` (or returned as a number)
        instead. The callable also evaluates ``fn`` where every argument has a known value, so that calls on
        parameters carry their value."""
        body = fn(*[Sym(a) for a in args])
        if not isinstance(body, Sym) or body.value is not None:
            const = self.param(name, body, doc)
            return lambda *_: const
        if len(args) == 1 and body.s == args[0]:
            return lambda x: x  # the identity (e.g. lambda1/lambda2 in pure shear)
        self.reserve(name)
        if doc:
            self.definitions.append(f"* {doc}")
        self.definitions.extend(wrap(f".func {name}({','.join(args)}) {{{body}}}"))

        def write_call(*xs):
            known = all(not isinstance(x, Sym) or x.value is not None for x in xs)
            value = None
            if known:
                v = fn(*xs)
                value = v.value if isinstance(v, Sym) else float(v)
            return call(name, *xs, value=value)

        return write_call

    def element(self, *tokens) -> None:
        """An element line from its tokens (numbers printed by :func:`~dynsim.spice.expr.num`)."""
        self.elements.extend(wrap(" ".join(num(t) if isinstance(t, (int, float)) else str(t) for t in tokens)))

    def comment(self, text: str) -> None:
        self.elements.append(f"* {text}")

    def lines(self) -> list[str]:
        return [*self.definitions, *self.elements]


class Functions:
    """``obj`` with some of its methods written as ngspice ``.func`` calls.

    ``methods`` maps a method name to ``(func name, formal argument names, doc)``. The first call with a
    symbolic argument defines the function (from the method itself, evaluated on the formal arguments);
    every call returns ``name(args)``. Calls with plain numbers, and every other attribute, go to ``obj``."""

    def __init__(self, net: Netlist, obj, methods: dict[str, tuple[str, tuple[str, ...], str]]):
        self._net, self._obj, self._methods, self._defined = net, obj, methods, {}

    def __getattr__(self, attr: str):
        if attr.startswith("_") or attr not in self._methods:
            return getattr(self._obj, attr)
        method = getattr(self._obj, attr)

        def wrapped(*xs):
            if not any(isinstance(x, Sym) for x in xs):
                return method(*xs)
            if attr not in self._defined:
                name, args, doc = self._methods[attr]
                self._defined[attr] = self._net.func(name, args, method, doc)
            return self._defined[attr](*xs)

        return wrapped
