"""User drive functions for the tests (``drive.function = "drive_functions:<name>"``, with tests/ on sys.path)."""

import math


def neg_inf_after(t: float) -> float:
    """1 kV until 3 ms, then -inf: a user function that breaks during a run [V]."""
    return 1000.0 if t < 3e-3 else -math.inf


def vhb_sine(t: float) -> float:
    """vhb_sine's 1.5 kV sine at 50 Hz in Waveform's own expression [V] (the scene's drive.bias_V is added)."""
    return 1500.0 * math.sin(2.0 * math.pi * 50.0 * t)


def reference_sine(t: float) -> float:
    """benchmarks/reference.py's 1 kV sine at 200 Hz in Waveform's own expression [V] (its bias is added)."""
    return 1000.0 * math.sin(2.0 * math.pi * 200.0 * t)
