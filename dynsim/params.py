"""Declarative parameter fields and the one validator that checks them.

Every scene section is a dataclass whose fields are declared with :func:`param`, which records the unit, the
valid range or choices and a one-line description. :func:`check_section` enforces them, and
:func:`build_section` turns a plain dict (from TOML) into a section, listing unknown keys with close-name
suggestions. Validation of every scene, whether read from TOML or built in Python, goes through here.

Infinity: TOML writes ``inf`` natively, JSON has none, so ``summary.json`` writes it as the string ``"inf"``
(``"-inf"``); every number key accepts those two strings, so that ``Scene.from_dict(summary["parameters"])``
rebuilds the scene exactly.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any

from .errors import SceneError


@dataclass(frozen=True)
class Spec:
    """What a parameter may hold."""

    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    kind: type | tuple | None = None  # float, int, bool, str, list; None: infer from the default
    optional: bool = False  # None is allowed
    doc: str = ""

    def describe(self) -> str:
        """The valid range or choices in words, e.g. ``0 < value <= 1 [m]``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices) + (" (or omitted)" if self.optional else "")
        if self.kind in (str, list, bool):
            words = {str: "a string", list: "a list", bool: "true or false"}[self.kind]
            return words + (" (or omitted)" if self.optional else "")
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        lop = "<" if (self.lo_open or self.lo is None) else "<="
        hip = "<" if (self.hi_open or self.hi is None) else "<="
        unit = f" [{self.unit}]" if self.unit else ""
        text = f"{lo} {lop} value {hip} {hi}{unit}"
        if self.optional:
            text += " (or omitted)"
        return text


def param(default: Any = dataclasses.MISSING, *, unit: str = "", lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
          choices: tuple | None = None, kind: type | tuple | None = None, doc: str = "",
          factory: Any = dataclasses.MISSING) -> Any:
    """Declare a scene parameter with its unit and valid range (see :class:`Spec`)."""
    if kind is None:
        if factory is not dataclasses.MISSING:
            kind = type(factory())
        elif default is not None and default is not dataclasses.MISSING:
            kind = type(default)
    spec = Spec(unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices,
                kind=kind, optional=default is None, doc=doc)
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata={"spec": spec})
    return field(default=default, metadata={"spec": spec})


def _spec_of(f: dataclasses.Field) -> Spec:
    return f.metadata.get("spec", Spec())


_INFINITIES = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf}


def close_match_hint(word: str, known: list[str], n: int = 3, cutoff: float = 0.5) -> str:
    """``"did you mean 'a' or 'b'?"`` for the known names closest to ``word`` (empty if none is close)."""
    close = difflib.get_close_matches(str(word), [str(k) for k in known], n=n, cutoff=cutoff)
    return ("did you mean " + " or ".join(repr(c) for c in close) + "?") if close else ""


def _coerce(path: str, value: Any, spec: Spec, default: Any) -> Any:
    kind = spec.kind
    if kind is None:
        kind = type(default) if default is not None and default is not dataclasses.MISSING else None
    if kind is None:
        return value
    if kind is float:
        if isinstance(value, str) and value in _INFINITIES:  # JSON's spelling of infinity (summary.json)
            value = _INFINITIES[value]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, value, "a number" + (f" [{spec.unit}]" if spec.unit else ""))
        value = float(value)
        if math.isnan(value):
            raise SceneError(path, value, spec.describe(), "NaN is not a value")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(path, value, "a whole number; " + spec.describe())
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise SceneError(path, value, "true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise SceneError(path, value, "a string" + (f"; {spec.describe()}" if spec.choices else ""))
        return value
    if kind is dict:
        if not isinstance(value, dict):
            raise SceneError(path, value, "a table")
        return value
    if kind is list:
        if isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list):
            raise SceneError(path, value, "a list")
        return value
    return value


def check_value(path: str, value: Any, spec: Spec, default: Any = None) -> Any:
    """Coerce one value to its declared type and check its range; return the coerced value."""
    if value is None:
        if spec.optional:
            return None
        raise SceneError(path, value, spec.describe(), "a value is required")
    value = _coerce(path, value, spec, default)
    if spec.choices is not None and value not in spec.choices:
        raise SceneError(path, value, spec.describe(), close_match_hint(value, list(spec.choices), n=1, cutoff=0.6))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if math.isinf(value) and not ((value > 0 and spec.hi == math.inf) or (value < 0 and spec.lo == -math.inf)):
            raise SceneError(path, value, spec.describe(), "must be finite")
        bad = ((spec.lo is not None and (value < spec.lo or (spec.lo_open and value == spec.lo)))
               or (spec.hi is not None and (value > spec.hi or (spec.hi_open and value == spec.hi))))
        if bad:
            raise SceneError(path, value, spec.describe())
    return value


def check_section(section: Any, path: str) -> None:
    """Check every declared field of a section dataclass in place (coercing numbers to their type)."""
    for f in dataclasses.fields(section):
        if f.name.startswith("_"):
            continue
        spec = _spec_of(f)
        default = f.default if f.default is not dataclasses.MISSING else None
        value = check_value(f"{path}.{f.name}", getattr(section, f.name), spec, default)
        object.__setattr__(section, f.name, value)


def unknown_key_error(path: str, key: str, known: list[str]) -> SceneError:
    """An error for an unknown key that suggests the closest known names."""
    return SceneError(f"{path}.{key}" if path else key, None,
                      "unknown key; known keys are " + ", ".join(sorted(known)), close_match_hint(key, known))


def build_section(cls: type, data: Any, path: str, nested: dict[str, type] | None = None) -> Any:
    """Build section ``cls`` from a plain dict, rejecting unknown keys.

    ``nested`` maps a field name to the section class of the items of a list field (e.g. viscous branches).
    """
    if isinstance(data, cls):
        return data
    if not isinstance(data, dict):
        raise SceneError(path, data, f"a table of keys ({cls.__name__})")
    known = [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]
    unknown = [k for k in data if k not in known]
    if unknown:
        raise unknown_key_error(path, unknown[0], known)
    kwargs = dict(data)
    for name, item_cls in (nested or {}).items():
        if name in kwargs:
            items = kwargs[name]
            if not isinstance(items, (list, tuple)):
                raise SceneError(f"{path}.{name}", items, "a list of tables")
            kwargs[name] = [build_section(item_cls, it, f"{path}.{name}[{i}]") for i, it in enumerate(items)]
    return cls(**kwargs)


def describe_fields(cls: type) -> list[tuple[str, str, str, str]]:
    """(name, default, valid range, description) of every field, for documentation and ``--help``."""
    rows = []
    for f in dataclasses.fields(cls):
        spec = _spec_of(f)
        default = f.default if f.default is not dataclasses.MISSING else "(list)"
        rows.append((f.name, repr(default), spec.describe(), spec.doc))
    return rows
