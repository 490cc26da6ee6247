"""A benchmark-only monkeypatch of dynsim's compiled path: the Newton matrix's half-bandwidth
(``dynsim.ida_direct._Solver`` uses ``system.newton_band``, 1 since the second pass; K + 2 before), to measure what a narrower band would save. Not a
change of dynsim: :func:`half_bandwidth` rebuilds ``_Solver.__init__`` from its source with the one expression
replaced, and restores it on exit."""

from __future__ import annotations

import contextlib
import inspect
import textwrap

from dynsim import ida_direct as D

_ORIGINAL = "band = system.newton_band if storage == \"band\" else None"


@contextlib.contextmanager
def half_bandwidth(band: int):
    """Within the block, the compiled path's band storage has half-bandwidth ``band``."""
    init = D._Solver.__init__
    src = textwrap.dedent(inspect.getsource(init))
    if _ORIGINAL not in src:
        raise RuntimeError("dynsim.ida_direct._Solver.__init__ changed: the patch no longer applies")
    ns: dict = {}
    exec(src.replace(_ORIGINAL, f"band = {int(band)} if storage == \"band\" else None"), vars(D), ns)  # noqa: S102
    D._Solver.__init__ = ns["__init__"]
    try:
        yield
    finally:
        D._Solver.__init__ = init
