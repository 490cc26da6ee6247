"""Exceptions raised by dynsim.

Every error names what went wrong in terms a user can act on: a scene error names the key, the value and the
valid range; a solver error names the time, the state and a hint.
"""

from __future__ import annotations


class DynsimError(Exception):
    """Base class of every dynsim error."""


class SceneError(DynsimError, ValueError):
    """A scene (TOML file or Python data) is malformed or out of range.

    Attributes
    ----------
    key : str
        Dotted path of the offending key, e.g. ``"elastomer.lock_Jm"``.
    value : object
        The value that was given (or ``None`` for a missing or unknown key).
    valid : str
        The valid range or set of choices, in words.
    """

    def __init__(self, key: str, value: object, valid: str, detail: str = ""):
        self.key = key
        self.value = value
        self.valid = valid
        msg = f"scene key '{key}' = {value!r} is invalid: {valid}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class SolverError(DynsimError, RuntimeError):
    """An integration failed. The message gives the time, the state and a hint."""

    def __init__(self, message: str, time_s: float | None = None, state: dict | None = None, hint: str = ""):
        self.time_s = time_s
        self.state = state or {}
        self.hint = hint
        parts = [message]
        if time_s is not None:
            parts.append(f"at t = {time_s:.6g} s")
        if self.state:
            parts.append("state: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.state.items()))
        if hint:
            parts.append("hint: " + hint)
        super().__init__("; ".join(parts))


class SpiceError(DynsimError, RuntimeError):
    """ngspice failed or a block cannot be written as SPICE."""
