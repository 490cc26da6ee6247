"""User drive functions for the tests (``drive.function = "drive_functions:<name>"``, with tests/ on sys.path)."""

import math


def neg_inf_after(t: float) -> float:
    """1 kV until 3 ms, then -inf: a user function that breaks during a run [V]."""
    return 1000.0 if t < 3e-3 else -math.inf
