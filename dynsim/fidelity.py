"""Error estimates of the plan's fidelity decisions (issue 12 item 2), each a closed form of a linear model.

Every function returns the error that a cheaper model makes against the full one, in the units the tests
measure: a current error relative to the amplitude of the current component it concerns, a stretch error
relative to the stretch swing. The plan (:mod:`dynsim.plan`) compares them with the accuracy target.

- **Electrode line** (MODEL.md section 6): the terminal current ``V / (R_s + Z)`` of the N-segment midpoint
  ladder (first link ``R/2N``, then ``R/N``; the lumped line: ``R/3``) against the exact RC line,
  ``Z = 1/Y``, ``Y = sqrt(j w C/R) tanh(sqrt(j w R C))``, at the drive's highest significant frequency. The
  ladder's impedance is a continued fraction, exact; its error is second order in 1/N.
- **Inertia** (section 4): the film linearised about rest, ``m x'' + c x' + k x = k x_qs(t)``, against the
  same film without ``m``; ``x_qs`` is the quasi-static stretch history. The error is the response of the
  difference ``G = H_m - H_0`` to the switch-on jump and initial rate of ``x_qs`` (the ringing, which never
  decays on an undamped film) plus its steady response at the drive's frequencies.
- **Viscous branches** (section 3): a branch frozen (its dashpot flows by ``t_end / tau`` of its strain) or
  relaxed (its spring lags the stretch by ``tau`` times the stretch rate), each carrying a stress error that
  the film's stiffness turns into a stretch error.
"""

from __future__ import annotations

import cmath
import functools
import math
from dataclasses import dataclass

import numpy as np

# The default accuracy target of a model decision: the relative error of the terminal current; the stretch
# target is a tenth of it, relative to the swing (issue 12: current within 1e-3 of its amplitude, stretch
# within 1e-4 of its swing)
DEFAULT_TARGET = 1e-3
STRETCH_SHARE = 0.1
# ladders tried for the electrode line, beyond the lumped line (the cost is linear in N: search in powers of 2)
MAX_SEGMENTS = 4096
# the time-domain line estimates are memoised (pure functions of plain floats, ~1-10 ms each): a Simulation
# built again, or a sweep over settings that leave the line alone, does not pay them twice
_MEMO = 256


class FidelityWarning(UserWarning):
    """A fidelity the scene states misses the accuracy target; the message names the value that meets it."""


@dataclass
class Estimate:
    """One decision's estimated error: ``value`` (relative, see ``unit``), and how it was estimated."""

    value: float
    unit: str
    how: str


# -- electrode line -----------------------------------------------------------------------------------------
def line_impedance(omega: float, R: float, C: float) -> complex:
    """Input impedance [ohm] of the exact open-ended RC line, ``1 / (sqrt(j w C/R) tanh(sqrt(j w R C)))``
    (MODEL.md section 6); ``R/3 + 1/(j w C)`` to within 1e-16 at low frequency."""
    x = cmath.sqrt(1j * omega * R * C)
    if abs(x) < 1e-4:  # series: x coth x = 1 + x^2/3 - x^4/45
        return R / 3.0 - R * x**2 / 45.0 + 1.0 / (1j * omega * C)
    return R / (x * cmath.tanh(x)) if abs(x) < 20 else R / x


def ladder_impedance(omega: float, R: float, C: float, N: int, lumped: bool = False) -> complex:
    """Input impedance [ohm] of the discretised line as dynsim builds it (:class:`LineGeometry`): N segments
    of ``C/N``, links ``R/2N`` (tab to the first) and ``R/N``; lumped: one ``C`` behind ``R/3``. The
    continued fraction from the open end."""
    if lumped:
        return R / 3.0 + 1.0 / (1j * omega * C)
    yc = 1j * omega * C / N
    Z = 1.0 / yc
    for _ in range(N - 1):  # node j: its capacitance in parallel with the link to the rest
        Z = 1.0 / (yc + 1.0 / (R / N + Z))
    return R / (2 * N) + Z


def line_current_error(omega: float, R: float, C: float, R_s: float, N: int, lumped: bool = False) -> float:
    """Relative error of the terminal current ``V/(R_s + Z)`` of the ladder against the exact line at
    ``omega`` [rad/s]: ``|(R_s + Z) / (R_s + Z_N) - 1|``."""
    if R == 0.0:
        return 0.0
    Z = line_impedance(omega, R, C)
    return abs((R_s + Z) / (R_s + ladder_impedance(omega, R, C, N, lumped)) - 1.0)


def choose_line(omega: float, R: float, C: float, R_s: float, target: float, rise_s: float | None = None,
                stretch_ratio=None) -> tuple[int, bool, float]:
    """(N, lumped, current error): the cheapest line that meets ``target``: the lumped line if it does, else the
    fewest segments. The error is :func:`line_current_error` at ``omega`` (a sine's band) or, for a drive of
    linear edges of ``rise_s`` [s], :func:`edge_current_error`; ``stretch_ratio(N, lumped)``, the line's
    stretch error over its target, must be at most 1 too. The errors fall monotonically with N (second order
    in the band, first order at an edge's corners): a guess from N = 16, then bisection."""
    known: dict = {}
    peak = _edge_peak(R, C, R_s, rise_s) if rise_s is not None else 0.0

    def err(N, lumped=False):
        if (N, lumped) not in known:
            e = (line_current_error(omega, R, C, R_s, N, lumped) if rise_s is None else
                 edge_current_error(R, C, R_s, N, lumped, rise_s, peak))
            known[N, lumped] = (e, max(e / target, stretch_ratio(N, lumped) if stretch_ratio else 0.0))
        return known[N, lumped][1] * target  # the worse of the two, in units of the current target

    def current(N, lumped=False):
        err(N, lumped)
        return known[N, lumped][0]
    order = 2.0 if rise_s is None else 1.0
    e = err(1, True)
    if e <= target:
        return 1, True, current(1, True)
    e16 = err(16)
    guess = max(2, min(MAX_SEGMENTS, int(math.ceil(16 * (e16 / target) ** (1.0 / order)))))
    if err(guess) <= target:  # bracket (lo misses, hi meets)
        hi, lo = guess, guess
        while lo > 2:
            lo = max(2, lo // 2)
            if err(lo) > target:
                break
            hi = lo
        if err(lo) <= target:
            return lo, False, current(lo)
    else:
        lo, hi = guess, guess
        while hi < MAX_SEGMENTS:
            hi = min(MAX_SEGMENTS, 2 * hi)
            if err(hi) <= target:
                break
            lo = hi
        if err(hi) > target:
            return hi, False, current(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if err(mid) <= target else (mid, hi)
    return hi, False, current(hi)


# -- electrode line at an edge: the time domain by Laplace inversion ------------------------------------------
# fixed-Talbot inversion (Abate & Valko 2004): f(t) = 0.4/t sum_k Re[gamma_k F(delta_k / t)], M nodes,
# ~ 1e-6 relative for the smooth responses here (M = 16)
_TALBOT_M = 16
_th = np.arange(1, _TALBOT_M) * np.pi / _TALBOT_M
_cot = 1.0 / np.tan(_th)
_TALBOT_DELTA = np.concatenate([[2 * _TALBOT_M / 5], 2 * _TALBOT_M / 5 * _th * (_cot + 1j)])
_TALBOT_GAMMA = np.concatenate([[0.5 * np.exp(_TALBOT_DELTA[0])],
                                (1 + 1j * (_th + (_th * _cot - 1) * _cot)) * np.exp(_TALBOT_DELTA[1:])])


def _talbot(F, t: np.ndarray) -> np.ndarray:
    """The inverse Laplace transform of ``F`` (vectorised over complex s) at the times ``t > 0``."""
    s = _TALBOT_DELTA[None, :] / t[:, None]
    return 0.4 / t * (_TALBOT_GAMMA[None, :] * F(s)).real.sum(axis=1)


def _line_impedance_s(s: np.ndarray, R: float, C: float) -> np.ndarray:
    """:func:`line_impedance` at complex frequencies ``s`` [1/s] (vectorised): ``R / (x tanh x)``,
    ``x = sqrt(s R C)``."""
    x = np.sqrt(s * R * C)
    small = np.abs(x) < 1e-4
    big = x.real > 20.0
    safe = np.where(small | big, 1.0, x)
    Z = R / (safe * np.tanh(safe))
    Z = np.where(big, R / np.where(big, x, 1.0), Z)
    return np.where(small, R / 3.0 + 1.0 / (s * C), Z)


# above this many segments the ladder's impedance is a matrix power (O(log N) array operations), below it the
# continued fraction (O(N), cheaper for a short line); the two agree to ~1e-13 relative up to N = 1024
_LADDER_POWER_MIN = 32


def _ladder_impedance_s(s: np.ndarray, R: float, C: float, N: int, lumped: bool) -> np.ndarray:
    """:func:`ladder_impedance` at complex frequencies ``s`` (vectorised): the continued fraction
    ``Z <- 1 / (y + 1 / (R/N + Z))`` from the open end ``Z = 1/y`` (``y = s C / N``), or, for a long line, the
    same recursion as the Moebius map ``T = [[1, R/N], [y, 1 + y R/N]]`` raised to the ``N - 1``-th power by
    squaring, normalised at each product (only the ratio of its column is the impedance)."""
    if lumped:
        return R / 3.0 + 1.0 / (s * C)
    yc = s * C / N
    r = R / N
    if N < _LADDER_POWER_MIN:
        Z = 1.0 / yc
        for _ in range(N - 1):
            Z = 1.0 / (yc + 1.0 / (r + Z))
        return R / (2 * N) + Z
    ta, tb, tc, td = np.ones_like(yc), np.full_like(yc, r), yc, 1.0 + r * yc
    za, zc = np.ones_like(yc), yc.copy()  # Z = za / zc, the open end 1 / y
    k = N - 1
    while k:
        if k & 1:
            za, zc = ta * za + tb * zc, tc * za + td * zc
            m = np.maximum(np.abs(za), np.abs(zc))
            za, zc = za / m, zc / m
        k >>= 1
        if k:
            ta, tb, tc, td = ta * ta + tb * tc, ta * tb + tb * td, tc * ta + td * tc, tc * tb + td * td
            m = np.maximum(np.maximum(np.abs(ta), np.abs(tb)), np.maximum(np.abs(tc), np.abs(td)))
            ta, tb, tc, td = ta / m, tb / m, tc / m, td / m
    return R / (2 * N) + za / zc


# segments evaluated exactly at an edge (20 ms at 1024); beyond, the error is extrapolated
EDGE_EXACT_MAX = 1024


def _edge_times(R: float, C: float, R_s: float, rise_s: float, fast: float) -> np.ndarray:
    tau = (R_s + R / 3.0) * C
    return np.geomspace(1e-3 * min(fast, rise_s, tau), rise_s + 20.0 * tau + 2.0 * R * C, 80)


def _edge_response(Y, t: np.ndarray, rise_s: float) -> float:
    """Largest |current| of the admittance ``Y(s)`` to a unit-rate linear edge of ``rise_s``: ramp responses
    ``r = L^-1{Y/s^2}`` at ``t`` (during the edge) and ``r(t + T_r) - r(t)`` (after it)."""
    both = _talbot(lambda s: Y(s) / s**2, np.concatenate([t, t + rise_s]))
    r0, r1 = both[:len(t)], both[len(t):]
    during = np.abs(r0[t <= rise_s])
    return max(float(np.max(during)) if during.size else 0.0, float(np.max(np.abs(r1 - r0))))


@functools.lru_cache(maxsize=_MEMO)
def _edge_peak(R: float, C: float, R_s: float, rise_s: float) -> float:
    """The exact line's peak terminal current [A per V/s of edge rate] on a linear edge of ``rise_s``."""
    return _edge_response(lambda s: 1.0 / (R_s + _line_impedance_s(s, R, C)),
                          _edge_times(R, C, R_s, rise_s, R * C), rise_s)


@functools.lru_cache(maxsize=_MEMO)
def edge_current_error(R: float, C: float, R_s: float, N: int, lumped: bool, rise_s: float,
                       peak: float | None = None) -> float:
    """The terminal current's largest error, relative to its peak, of the ladder against the exact line on a
    linear edge of ``rise_s`` [s] (MODEL.md section 6), in the time domain: the source's rate jumps at the
    edge's corners, and each corner's current ``rate L^-1{Y/s^2}`` differs first in the line's fastest
    modes (``R C / N^2``): an error first order in 1/N where the band's is second order (measured, a step
    on a clamped line: within 0.8-1.0 of a 256-segment run at T_r / RC = 0.1-10)."""
    if R == 0.0:
        return 0.0
    if not lumped and N > EDGE_EXACT_MAX:
        # the continued fraction costs O(N) per frequency: beyond EDGE_EXACT_MAX, the local order of the
        # last doubling (1 where the first link dominates, 2 once the feed does) carries it on
        e1 = edge_current_error(R, C, R_s, EDGE_EXACT_MAX // 2, False, rise_s, peak)
        e2 = edge_current_error(R, C, R_s, EDGE_EXACT_MAX, False, rise_s, peak)
        p = min(2.0, max(1.0, math.log2(e1 / e2))) if e2 > 0 else 2.0
        return e2 * (EDGE_EXACT_MAX / N) ** p
    fast = R * C if lumped else R * C / (2 * N) ** 2
    dY = lambda s: (1.0 / (R_s + _ladder_impedance_s(s, R, C, N, lumped))  # noqa: E731
                    - 1.0 / (R_s + _line_impedance_s(s, R, C)))
    peak = _edge_peak(R, C, R_s, rise_s) if peak is None else peak
    return _edge_response(dY, _edge_times(R, C, R_s, rise_s, fast), rise_s) / max(peak, 1e-300)


@functools.lru_cache(maxsize=_MEMO)
def edge_charge_error(R: float, C: float, R_s: float, N: int, lumped: bool, rise_s: float) -> float:
    """The film's charge error of the ladder against the exact line on a linear edge of ``rise_s`` [s],
    relative to the edge's charge step: ``max |rate L^-1{(Y_N - Y)/s^3}| / (C rate T_r)`` (the edge's and
    after it). At low frequency ``Y = sC - s^2 C^2 (R_s + R_eff)``: the ladder's series resistance is
    ``R/3 (1 + 1/(2 N^2))`` (first link ``R/2N``), so its charge lags by ``C R / (6 N^2)``, second order; the
    stretch follows the charge (the Maxwell stress ~ v^2, MODEL.md section 4), so this is the line's
    stretch error per unit of the edge's stretch."""
    if R == 0.0:
        return 0.0
    if not lumped and N > EDGE_EXACT_MAX:
        return edge_charge_error(R, C, R_s, EDGE_EXACT_MAX, False, rise_s) * (EDGE_EXACT_MAX / N) ** 2
    fast = R * C if lumped else R * C / (2 * N) ** 2
    dY = lambda s: (1.0 / (R_s + _ladder_impedance_s(s, R, C, N, lumped))  # noqa: E731
                    - 1.0 / (R_s + _line_impedance_s(s, R, C))) / s
    return _edge_response(dY, _edge_times(R, C, R_s, rise_s, fast), rise_s) / (C * rise_s)


def ladder_series_resistance(R: float, N: int, lumped: bool) -> float:
    """The low-frequency series resistance [ohm] of the line as built (``Z = 1/(j w C) + R_eff``): ``R/3``
    lumped; the midpoint ladder ``R/2N + R (N - 1) N (2N - 1) / (6 N^3) = R/3 (1 + 1/(2 N^2))``."""
    return R / 3.0 if lumped else R / (2 * N) + R * (N - 1) * N * (2 * N - 1) / (6.0 * N**3)


def switch_on_charge_error(R: float, C: float, R_s: float, N: int, lumped: bool, tau_feed: float,
                           w_film: float | None) -> float:
    """The film's relative charge error, as its stretch feels it, when the source jumps at t = 0 from rest.

    The charge error itself peaks at the first link's share (first order in 1/N) but lasts only ~``RC``: an
    inertial film of resonance ``w_film`` [rad/s] answers such a short error with its impulse, ``w_film x
    int dq/Q dt``, and ``int dq dt = V C^2 (R_eff - R/3)`` (the line's series resistance as built against
    the exact line's, :func:`ladder_series_resistance`; second order in 1/N; for the lumped line, exact to
    that order, the next: the exact line's ``- j w R^2 C / 45``, ``w (RC)^2 / 45``). A quasi-static film
    (``w_film = None``) follows the charge at once and forgets it: nothing is left after the switch-on
    window (20 feed times, by when the line's modes have decayed)."""
    if R == 0.0 or w_film is None:
        return 0.0
    fast = min(R * C / (2 * N) ** 2, tau_feed)
    peak = edge_charge_error(R, C, R_s, N, lumped, 1e-3 * fast)
    # the exact line's next term, w (RC)^2 / 45, is the lumped line's error only: the ladder converges to the
    # exact line in it too (measured: the reference scene's line stretch error 5.9e-6 at N = 64, 9e-8 at 512)
    lumped_term = w_film * (R * C) ** 2 / 45.0 if lumped else 0.0
    shift = abs(ladder_series_resistance(R, N, lumped) - R / 3.0) * C + lumped_term
    return min(2.0 * peak, w_film * shift)


# -- inertia ------------------------------------------------------------------------------------------------
def _poles(m: float, c: float, k: float) -> tuple[complex, complex]:
    disc = cmath.sqrt(c * c - 4 * m * k)
    p1, p2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
    if abs(p1 - p2) < 1e-9 * abs(p1):  # critically damped: split the double pole (the estimate is smooth in c)
        p1, p2 = p1 * (1 + 1e-6), p2 * (1 - 1e-6)
    return p1, p2


def inertia_kernel(m: float, c: float, k: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poles [1/s], step residues, ramp residues [s]) of ``G(s) = k/(m s^2 + c s + k) - k/(c s + k)``
    (without damping ``- 1``): the inertial film less the quasi-static one. ``G = O(s^2)`` at ``s = 0``, so
    its step and ramp responses are pure sums of decaying exponentials, ``sum_j A_j e^{p_j t}`` and
    ``sum_j B_j e^{p_j t}``: a ramp excites no lasting offset, only the film's ringing and the quasi-static
    film's creep (the pole ``-k/c``)."""
    p1, p2 = _poles(m, c, k)
    A1, A2 = k / (m * p1 * (p1 - p2)), k / (m * p2 * (p2 - p1))
    poles, A, B = [p1, p2], [A1, A2], [A1 / p1, A2 / p2]
    if c > 0.0:  # minus the first-order film's responses: step 1 - e^{-t k/c}, ramp t - c/k (1 - e^{-t k/c})
        poles.append(complex(-k / c))
        A.append(1.0 + 0j)
        B.append(complex(-c / k))
    return np.array(poles), np.array(A), np.array(B)


def _accumulate(p: complex, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``a_i = sum_{l <= i} w_l exp(p (t_i - t_l))`` for sorted ``t`` and a pole ``Re p <= 0``, in chunks
    short enough that no exponential overflows."""
    out = np.empty(len(t), complex)
    rp = -p.real
    carry, t_carry, i = 0j, t[0], 0
    while i < len(t):
        j = int(np.searchsorted(t, t[i] + 300.0 / rp, side="right")) if rp > 0 else len(t)
        j = max(j, i + 1)
        tt = t[i:j] - t[i]
        out[i:j] = np.exp(p * tt) * (np.cumsum(w[i:j] * np.exp(-p * tt)) + carry * np.exp(p * (t[i] - t_carry)))
        carry, t_carry, i = out[j - 1], t[j - 1], j
    return out


# the sub-grid of each interval between corners (fractions of it): linear for a ringing, logarithmic for the
# fast pole of an overdamped film
_SUB = np.unique(np.concatenate([np.linspace(0.0, 1.0, 41), np.geomspace(1e-4, 1.0, 25)]))
# corners evaluated one by one (a longer periodic drive: its first corners; the ringing they excite builds up
# within the film's decay time, and an undamped film's resonance within a few drive periods)
MAX_CORNERS = 2000


def corner_response(m: float, c: float, k: float, jump: float, t_corner: np.ndarray, rate_jump: np.ndarray,
                    t_end: float, accel_jump: np.ndarray | None = None,
                    lag: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times [s], |e| [stretch], |de/dt| [1/s]): samples, after each corner, of the error ``e = x_m - x_0``
    between the inertial and the quasi-static film driven by a quasi-static stretch ``x_qs`` that is
    piecewise quadratic in time: a jump ``jump`` at t = 0, and jumps of its rate ``rate_jump`` [1/s] and of
    its second derivative ``accel_jump`` [1/s^2] at the corners ``t_corner`` [s] (sorted, from 0).

    The linear model's response to such an input is exact: ``e(t) = jump step(t) + sum_i (dr_i ramp(t - t_i)
    + da_i parabola(t - t_i))`` with the kernels of :func:`inertia_kernel`; the parabola kernel ``G/s^3`` has
    the residues ``A_j / p_j^2`` and the constant ``-m/k``: the quasi-static lag ``-m x_qs''/k`` while the
    stretch accelerates (``lag = False`` leaves it to :func:`steady_response`, for a sine). An edge of rise
    ``T_r`` rings at its spectrum at the resonance: on an undamped film, a linear edge ``dX sinc(w0 T_r/2)``
    (a step's ``dX`` for ``w0 T_r << 1``, at most ``2 dX / (w0 T_r)`` beyond)."""
    poles, A, B = inertia_kernel(m, c, k)
    t_corner = np.asarray(t_corner, float)[:MAX_CORNERS]
    rate_jump = np.asarray(rate_jump, float)[:MAX_CORNERS]
    accel_jump = np.zeros(len(t_corner)) if accel_jump is None else np.asarray(accel_jump, float)[:MAX_CORNERS]
    if len(t_corner) == 0 or t_corner[0] > 0.0:
        t_corner, rate_jump, accel_jump = (np.concatenate([[0.0], x]) for x in (t_corner, rate_jump, accel_jump))
    held = -(m / k) * np.cumsum(accel_jump) if lag else np.zeros(len(t_corner))  # the lag in each interval
    # every pole's amplitude just after each corner
    a = np.empty((len(t_corner), len(poles)), complex)
    for j, p in enumerate(poles):
        w = rate_jump * B[j] + accel_jump * A[j] / p**2
        w[0] += jump * A[j]
        a[:, j] = _accumulate(p, t_corner, w)
    ringing = bool(np.any(np.abs(poles.imag) > 0))
    slowest = float(np.min(-poles.real)) if np.all(poles.real < 0) else 0.0
    period = 2 * math.pi / max(float(np.max(np.abs(poles.imag))), 1e-300)
    # A ringing's phase is kept only within a group of corners less than a period apart (the corners of one
    # edge: their spectrum at the resonance); between groups the phase after many periods is not predicted
    # (the film's resonance moves with its stretch), so earlier groups add in magnitude, each decaying.
    carry = np.zeros(a.shape)
    if ringing and len(t_corner) > 1:
        new = np.concatenate([[True], np.diff(t_corner) >= period])
        gid = np.cumsum(new) - 1
        starts = np.nonzero(new)[0]
        ends = np.concatenate([starts[1:] - 1, [len(t_corner) - 1]])
        prev = np.maximum(starts[gid] - 1, 0)  # the last corner of the group before (0: none)
        has_prev = gid > 0
        g_prev = np.maximum(gid - 1, 0)
        for j, p in enumerate(poles):
            if p.imag == 0.0:
                continue
            base = np.where(has_prev, a[prev, j] * np.exp(p * (t_corner - t_corner[prev])), 0.0)
            coh = a[:, j] - base  # this group's own corners
            mag = _accumulate(complex(p.real), t_corner[ends], np.abs(coh[ends])).real  # groups in magnitude
            carry[:, j] = np.where(has_prev, mag[g_prev] * np.exp(p.real * (t_corner - t_corner[ends][g_prev])), 0.0)
            a[:, j] = coh
    # Between corners the response decays (undamped: rings at a constant amplitude). Sampled exactly over the
    # first two periods of a ringing (its phase) or the whole decay of an overdamped film (its poles cancel
    # at the corner), then by its envelope sum_j |a_j| e^{Re p_j tau} (exact for a ringing pair) to the end
    # of the interval or five decay times
    span = 5.0 / slowest if slowest > 0 else math.inf
    gap = np.diff(np.concatenate([t_corner, [max(t_end, t_corner[-1])]]))
    near = np.minimum(gap, min(2.0 * period, span) if ringing else span)[:, None] * _SUB[None, :]
    near_end = near[:, -1]
    far_end = np.minimum(gap, span)
    far = near_end[:, None] + np.maximum(far_end - near_end, 0.0)[:, None] * np.linspace(0.0, 1.0, 41)[None, :]
    beyond = far_end > near_end  # an interval longer than its exact part: the envelope from there on
    ts, es, des = [], [], []
    for lo in range(0, len(t_corner), 2000):  # rows in blocks: bounded memory
        sl = slice(lo, lo + 2000)
        ex = np.exp(poles[None, None, :] * near[sl, :, None]) * a[sl, None, :]
        old = np.exp(poles.real[None, None, :] * near[sl, :, None]) * carry[sl, None, :]
        ts.append((t_corner[sl, None] + near[sl]).ravel())
        es.append((np.abs(ex.sum(axis=2).real + held[sl, None]) + old.sum(axis=2)).ravel())
        des.append((np.abs((ex * poles[None, None, :]).sum(axis=2).real)
                    + (old * np.abs(poles)[None, None, :]).sum(axis=2)).ravel())
        if ringing and np.any(beyond[sl]):
            rows = np.nonzero(beyond[sl])[0] + lo
            env = (np.exp(poles.real[None, None, :] * far[rows, :, None])
                   * (np.abs(a[rows, None, :]) + carry[rows, None, :]))
            ts.append((t_corner[rows, None] + far[rows]).ravel())
            es.append((env.sum(axis=2) + np.abs(held[rows, None])).ravel())
            des.append((env * np.abs(poles)[None, None, :]).sum(axis=2).ravel())
    return np.concatenate(ts), np.concatenate(es), np.concatenate(des)


def steady_response(m: float, c: float, k: float, steady: list[tuple[float, float]]) -> tuple[float, float]:
    """(|e|, |de/dt|) bounds of the periodic error at the drive's harmonics ``steady``: (angular frequency
    [rad/s], stretch amplitude); ``|G(j w)|`` each, summed."""
    e = de = 0.0
    for omega, amp in steady:
        jw = 1j * omega
        G = k / (m * jw**2 + c * jw + k) - (k / (c * jw + k) if c > 0 else 1.0)
        e += abs(G) * amp
        de += abs(G) * amp * omega
    return e, de


def resonance_Hz(m: float, k: float) -> float:
    """The undamped film's resonance [Hz], ``sqrt(k/m) / 2 pi``."""
    return math.sqrt(k / m) / (2 * math.pi)


def stretch_current_error(e: float, de: float, dC_dlam: float, V_max: float, dV_max: float,
                          I_peak: float) -> float:
    """The terminal current's error (relative to its peak ``I_peak`` [A]) that a stretch error of at most
    ``e`` changing at ``de`` [1/s] causes: the charge is ``C(lam) v``, its rate ``C v' + C'(lam) lam' v``
    (MODEL.md section 6), so ``|di| <= |C'| (|v'| e + |v| de)``."""
    return abs(dC_dlam) * (dV_max * e + V_max * de) / max(I_peak, 1e-300)


# -- viscous branches ---------------------------------------------------------------------------------------
def frozen_branch_error(k_branch: float, k_film: float, tau: float, t_end: float, swing: float) -> float:
    """Stretch error [stretch units] of freezing a branch of stiffness ``k_branch`` [Pa] (its dashpot
    held): over the run it would relax ``1 - exp(-t_end/tau)`` of its strain (at most the swing), a stress
    the film of stiffness ``k_film`` [Pa] turns into a stretch."""
    return k_branch / k_film * swing * (1.0 - math.exp(-t_end / tau))


def relaxed_branch_error(k_branch: float, k_film: float, tau: float, omega: float, swing: float) -> float:
    """Stretch error of relaxing a branch (its spring always at its rest length): the spring lags the stretch
    by ``tau`` times the stretch rate, at most ``omega tau`` of the swing at the drive's highest significant
    angular frequency ``omega`` (the steady response of a Maxwell element, ``w tau / sqrt(1 + (w tau)^2)``)."""
    wt = omega * tau
    return k_branch / k_film * swing * wt / math.sqrt(1.0 + wt * wt)


def relaxed_branch_transient(k_branch: float, k_film: float, tau: float, rate_jumps: np.ndarray,
                             window: float, swing: float) -> tuple[float, float]:
    """(stretch error, its rate [1/s]) of a relaxed branch after the rate jumps of the quasi-static stretch:
    the full film answers a rate jump ``dr`` stiffer by ``k_b`` until the branch relaxes (~``tau``), a rate
    error ``k_b/(k + k_b) dr`` and a stretch error ``k_b/(k + k_b) dr tau`` (at most that share of the
    swing); the jump at t = 0 counts after ``window`` [s] (the switch-on charging, decayed by
    ``exp(-window/tau)``), a later one at once."""
    dr = np.abs(np.asarray(rate_jumps, float))
    if dr.size == 0:
        return 0.0, 0.0
    worst = max(float(dr[0]) * math.exp(-window / tau), float(np.max(dr[1:])) if dr.size > 1 else 0.0)
    share = k_branch / (k_film + k_branch)
    return min(share * worst * tau, share * swing), share * worst
