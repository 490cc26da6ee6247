"""The drive: a voltage waveform behind a series resistance, with an optional current limit (MODEL.md section 7).

Every waveform is ``bias_V + shape(t)``. Edges are finite (``rise_s``) and every corner is a breakpoint at
which the integration restarts, because IDA's interpolation and error control assume a smooth right-hand
side inside a segment.

The drive is a *port* on the electrode line: it delivers the current ``i0`` into the first segment, whose
voltage is ``v1``, through the series resistance ``R_s`` plus the first link of the line ``r1``:

    i_lin = (v_s(t) - v1) / (R_s + r1),      i0 = i_lin / sqrt(1 + (i_lin / I_lim)**2)

The limiter is a smooth saturation: ``i0 = i_lin`` for ``|i_lin| << I_lim`` and ``|i0| -> I_lim`` beyond.
A switching converter (a later block) replaces this port with a circuit of its own states.

An *ideal* port (``R_s = 0`` on ideal electrodes, sheet resistance 0, so ``r1 = 0``) has no current law: it
imposes the voltage, ``0 = v_s(t) - v1`` (an algebraic row of the line), and its current is whatever keeps
it there, the rate of the charge ``i0 = d(C(lam) v_s)/dt = C'(lam) dlam/dt v_s + C(lam) dv_s/dt``. This is
the standard voltage-driven lumped model (e.g. Sheng et al. 2014); no stiff dummy resistance.
"""

from __future__ import annotations

import heapq
import importlib
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..scene import Drive


@dataclass
class Waveform:
    """v_s(t) [V] of a :class:`~dynsim.scene.Drive` section."""

    drive: Drive

    def __post_init__(self) -> None:
        d = self.drive
        self._user = None
        if d.waveform == "function":
            mod, _, attr = (d.function or "").partition(":")
            try:
                self._user = getattr(importlib.import_module(mod), attr)
            except (ImportError, AttributeError, ValueError) as exc:
                raise SceneError("drive.function", d.function, "'module:attribute' of an importable function v(t) [V]",
                                 str(exc)) from None
        if d.waveform == "pwl":
            self._pwl_t = np.asarray(d.times_s, float)
            self._pwl_v = np.asarray(d.voltages_V, float)

    # -- value ---------------------------------------------------------------------------------------------
    def __call__(self, t: float) -> float:
        d = self.drive
        w = d.waveform
        if w == "dc":
            shape = d.amplitude_V
        elif w in ("step", "ramp"):
            shape = d.amplitude_V * _ramp01((t - d.start_s) / d.rise_s)
        elif w == "sine":
            shape = d.amplitude_V * math.sin(2.0 * math.pi * d.frequency_Hz * t)
        elif w == "square":
            shape = d.amplitude_V * self._trapezoid(t)
        elif w == "staircase":
            k = math.floor((t - d.start_s) / d.step_duration_s) if t >= d.start_s else -1
            k = min(k, d.steps - 1)
            frac = _ramp01((t - d.start_s - max(k, 0) * d.step_duration_s) / d.rise_s) if k >= 0 else 0.0
            shape = d.step_V * (max(k, 0) + frac) if k >= 0 else 0.0
        elif w == "pwl":
            shape = float(np.interp(t, self._pwl_t, self._pwl_v))
        else:  # function
            shape = float(self._user(t))
        return d.bias_V + shape

    def rate(self, t: float) -> float:
        """dv_s/dt [V/s] at ``t``; at a corner the slope of the piece that ends there (the left limit): IDA
        steps onto every breakpoint from the left before it restarts, so the residual at ``t = b`` belongs
        to the segment that ends at ``b``."""
        d = self.drive
        w = d.waveform
        if w == "dc":
            return 0.0
        if w in ("step", "ramp"):
            return d.amplitude_V / d.rise_s if 0.0 < t - d.start_s <= d.rise_s else 0.0
        if w == "sine":
            omega = 2.0 * math.pi * d.frequency_Hz
            return d.amplitude_V * omega * math.cos(omega * t)
        if w == "square":
            if t <= d.start_s:
                return 0.0
            T = 1.0 / d.frequency_Hz
            tr = min(d.rise_s, 0.25 * T)
            high = d.duty * T
            x = (t - d.start_s) % T
            x = T if x == 0.0 else x  # the end of a period belongs to it
            if x <= tr:
                return 2.0 * d.amplitude_V / tr
            if high < x <= high + tr:
                return -2.0 * d.amplitude_V / tr
            return 0.0
        if w == "staircase":
            if t <= d.start_s:
                return 0.0
            x = t - d.start_s
            k = math.ceil(x / d.step_duration_s) - 1  # the stair whose interval (k dur, (k + 1) dur] holds t
            return d.step_V / d.rise_s if k < d.steps and x - k * d.step_duration_s <= d.rise_s else 0.0
        if w == "pwl":
            tp, vp = self._pwl_t, self._pwl_v
            k = int(np.searchsorted(tp, t, side="left")) - 1  # tp[k] < t <= tp[k + 1]
            if k < 0 or k >= len(tp) - 1:
                return 0.0
            return float((vp[k + 1] - vp[k]) / (tp[k + 1] - tp[k]))
        # a user function: central difference on a step relative to the time and the edge scale
        h = 1e-6 * max(abs(t), d.rise_s)
        return (self(t + h) - self(t - h)) / (2.0 * h)

    def _trapezoid(self, t: float) -> float:
        """Square/PWM between -1 and +1 with linear edges of rise_s: high for duty * period."""
        d = self.drive
        T = 1.0 / d.frequency_Hz
        tr = min(d.rise_s, 0.25 * T)
        high = d.duty * T
        x = (t - d.start_s) % T if t >= d.start_s else None
        if x is None:
            return -1.0
        if x < tr:
            return -1.0 + 2.0 * x / tr
        if x < high:
            return 1.0
        if x < high + tr:
            return 1.0 - 2.0 * (x - high) / tr
        return -1.0

    # -- breakpoints ---------------------------------------------------------------------------------------
    def iter_breakpoints(self, t_end: float) -> Iterator[float]:
        """The times in (0, t_end) where the waveform has a corner, increasing, each once, generated lazily
        (O(1) memory: a square wave at 1 GHz over a second has 4e9 of them): the integration restarts there.

        A periodic waveform's corners are a few arithmetic streams ``start + k T + offset`` (each increasing
        in ``k``, whatever the offsets' order), merged."""
        d = self.drive
        w = d.waveform
        if w in ("step", "ramp"):
            streams = [iter((d.start_s,)), iter((d.start_s + d.rise_s,))]
        elif w == "square":
            T = 1.0 / d.frequency_Hz
            tr = min(d.rise_s, 0.25 * T)
            high = d.duty * T
            streams = [_periodic(d.start_s, T, t_end, offsets) for offsets in ((), (tr,), (high,), (high, tr))]
        elif w == "staircase":
            streams = [_periodic(d.start_s, d.step_duration_s, t_end, offsets, d.steps)
                       for offsets in ((), (d.rise_s,))]
        elif w == "pwl":
            streams = [iter(sorted(float(x) for x in self._pwl_t))]
        else:  # dc, sine, a user function: smooth
            streams = []
        return merged_breakpoints(streams, t_end)

    def breakpoints(self, t_end: float) -> list[float]:
        """:meth:`iter_breakpoints` as a list, for a caller that writes every corner (a SPICE PWL source)."""
        return list(self.iter_breakpoints(t_end))

    def peak_abs_V(self, t_end: float) -> float:
        """An upper bound of |v_s| over the run [V], for tolerance scales."""
        d = self.drive
        if d.waveform == "pwl":
            return float(abs(d.bias_V) + np.max(np.abs(self._pwl_v)))
        if d.waveform == "staircase":
            return abs(d.bias_V) + abs(d.step_V) * d.steps
        if d.waveform == "function":
            ts = np.linspace(0.0, t_end, 1001)
            return float(max(abs(self(t)) for t in ts))
        return abs(d.bias_V) + abs(d.amplitude_V)


def _ramp01(x: float) -> float:
    return 0.0 if x <= 0.0 else 1.0 if x >= 1.0 else x


def _periodic(start: float, period: float, t_end: float, offsets: tuple[float, ...],
              count: int | None = None) -> Iterator[float]:
    """``start + k period`` plus the ``offsets`` one after the other, for k = 0, 1, ... (at most ``count``)
    while before ``t_end``: an increasing stream (float addition of a fixed offset is monotone)."""
    k = 0
    while count is None or k < count:
        p = start + k * period
        for o in offsets:
            p = p + o
        if p >= t_end:
            return
        yield p
        k += 1


class NextBreakpoint:
    """The first breakpoint after a time that never decreases, read from a lazy increasing stream (each
    breakpoint is read once: O(1) memory and O(1) amortised per call)."""

    def __init__(self, stream: Iterable[float], default: float):
        self._stream, self.default = iter(stream), default
        self._next = next(self._stream, None)

    def after(self, t: float) -> float:
        """The first breakpoint > ``t``; ``default`` when there is none."""
        while self._next is not None and self._next <= t:
            self._next = next(self._stream, None)
        return self.default if self._next is None else self._next


def merged_breakpoints(streams: Iterable[Iterable[float]], t_end: float) -> Iterator[float]:
    """The increasing ``streams`` merged lazily into one increasing stream of the times in (0, t_end), each
    once (:func:`heapq.merge`; equal times from several streams are one breakpoint)."""
    last = None
    for p in heapq.merge(*streams):
        if p >= t_end:
            return
        if p > 0.0 and p != last:
            yield float(p)
            last = p


@dataclass
class SourcePort:
    """The Thevenin port ``i0(t, v1, r1)`` of the module docstring, with its partial derivatives.

    A block without states: it offers the current into the first electrode segment and its energy terms.
    A switching converter replaces it with a block that has states and rows of its own. An ``ideal`` port
    (module docstring) offers the voltage constraint instead of a current."""

    name = "drive"

    waveform: Waveform
    R_s: float
    I_lim: float | None
    ideal: bool = False  # R_s = 0 on ideal electrodes: the port imposes v1 = v_s(t)

    def constraint(self, t: float, v1):
        """The ideal port's algebraic row ``v_s(t) - v1`` [V]."""
        return self.waveform(t) - v1

    def current(self, t: float, v1: float, r1: float) -> tuple[float, float, float]:
        """Return ``(i0, di0/dv1, di0/dr1)`` [A, S, A/ohm]."""
        return self.current_at(self.waveform(t), v1, r1)

    def current_at(self, vs, v1, r1):
        """:meth:`current` at the source voltage ``vs`` [V] (floats or arrays)."""
        R = self.R_s + r1
        i_lin = (vs - v1) / R
        di_dv, di_dr = -1.0 / R, -i_lin / R
        if self.I_lim is None:
            return i_lin, di_dv, di_dr
        a = i_lin / self.I_lim
        root = np.sqrt(1.0 + a * a)
        i0 = i_lin / root
        g = 1.0 / root**3  # d i0 / d i_lin
        return i0, g * di_dv, g * di_dr

    def iter_breakpoints(self, t_end: float) -> Iterator[float]:
        return self.waveform.iter_breakpoints(t_end)

    def powers(self, t: float, ctx) -> dict:
        """Source power and the dissipation between source and tab [W] (MODEL.md section 9). The current is
        the line's ``I[0]`` (for an ideal port the rate of the charge, which the system fills in)."""
        el = ctx.el
        vs = self.waveform(t)
        i0 = el["I"][0]
        v_tab = el["v"][0] + el["r1"] * i0
        return {"E_source": vs * i0, "D_source": (vs - v_tab) * i0}
