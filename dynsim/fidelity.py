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


def choose_line(omega: float, R: float, C: float, R_s: float, target: float) -> tuple[int, bool, float]:
    """(N, lumped, error): the cheapest line that meets ``target`` at ``omega``: the lumped line if it does,
    else the fewest segments (the error falls as 1/N^2: a guess from N = 16, then checked upwards)."""
    err = line_current_error(omega, R, C, R_s, 1, True)
    if err <= target:
        return 1, True, err
    e16 = line_current_error(omega, R, C, R_s, 16)
    N = max(2, min(MAX_SEGMENTS, int(math.ceil(16 * math.sqrt(e16 / target)))))
    while N > 2 and line_current_error(omega, R, C, R_s, N - 1) <= target:
        N -= 1
    while N < MAX_SEGMENTS and line_current_error(omega, R, C, R_s, N) > target:
        N = min(MAX_SEGMENTS, int(math.ceil(N * 1.1)))
    return N, False, line_current_error(omega, R, C, R_s, N)


# -- inertia ------------------------------------------------------------------------------------------------
def _poles(m: float, c: float, k: float) -> tuple[complex, complex]:
    disc = cmath.sqrt(c * c - 4 * m * k)
    p1, p2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
    if abs(p1 - p2) < 1e-9 * abs(p1):  # critically damped: split the double pole (the estimate is smooth in c)
        p1, p2 = p1 * (1 + 1e-6), p2 * (1 - 1e-6)
    return p1, p2


def _inertia_kernels(t: np.ndarray, m: float, c: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Step and ramp responses of ``G = k/(m s^2 + c s + k) - k/(c s + k)`` (``- 1`` without damping)."""
    p1, p2 = _poles(m, c, k)
    A1, A2 = k / (m * p1 * (p1 - p2)), k / (m * p2 * (p2 - p1))
    B1, B2 = A1 / p1, A2 / p2
    e1, e2 = np.exp(p1 * t), np.exp(p2 * t)
    step, ramp = (A1 * e1 + A2 * e2).real, (B1 * e1 + B2 * e2).real
    if c > 0.0:  # minus the first-order film's responses: step 1 - e^{-t k/c}, ramp t - c/k (1 - e^{-t k/c})
        d = np.exp(-t * k / c)
        step, ramp = step + d, ramp - (c / k) * d
    return step, ramp


def inertia_error(m: float, c: float, k: float, jump: float, rate: float, steady: list[tuple[float, float]],
                  t_end: float) -> tuple[float, float]:
    """(error, resonance [Hz]): the largest stretch error of dropping inertia, absolute (the stretch's units).

    ``jump``: x_qs(0+) - x(0), the switch-on jump of the quasi-static stretch; ``rate``: dx_qs/dt at 0+ [1/s];
    ``steady``: (angular frequency [rad/s], stretch amplitude) of the drive's stretch components. The three
    parts add (a bound on their sum)."""
    w0 = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    # the ringing lives for a few decay times, and is resolved by 40 points per period
    span = min(t_end, max(20 * 2 * math.pi / w0, 5.0 / max(zeta * w0, 1e-300)))
    t = np.linspace(0.0, span, min(20000, max(400, int(40 * span * w0 / (2 * math.pi)))))
    step, ramp = _inertia_kernels(t, m, c, k)
    ring = float(np.max(np.abs(jump * step + rate * ramp)))
    s = 0.0
    for omega, amp in steady:
        jw = 1j * omega
        G = k / (m * jw**2 + c * jw + k) - (k / (c * jw + k) if c > 0 else 1.0)
        s += abs(G) * amp
    return ring + s, w0 / (2 * math.pi)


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
