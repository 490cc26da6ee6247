"""Frequency responses of a scene, in two views that must agree.

Small signal: the DAE linearized about its DC operating point (the relaxed equilibrium at the drive's DC
value), ``(j w M - A) x = B u`` solved per frequency (:mod:`dynsim.linearize`). For a fixed stretch the exact
distributed-line admittance can replace the ladder (MODEL.md section 6). The modes of the pencil ``(A, M)``
give the resonances (natural frequency, damping ratio, quality factor), and the default grid places points
at the magnitude peak of every transfer function near each resonance in the band, so that a peak is never
missed between log-spaced points.

Large signal: the full nonlinear DAE driven by ``bias + A sin(w t)``, integrated period by period until the
state changes by less than ``periodic_tol`` of its swing over one period (periodic steady state). It starts
from the linear periodic solution about the operating point plus its second-order corrections when that
orbit is admissible and small enough for an expansion, else from the relaxed operating point (a warm-up
transient). Every iterate stays in the film's domain: the Gent lock and the loss of percolation stop a
period (IDA events) and an extrapolation that would leave the domain is rejected. The last period gives
the fundamental and harmonics (DFT of uniform samples), the THD, the drift of the mean per period, and the
hysteresis loops. A point that does not converge within ``analysis.max_periods`` is marked unconverged
everywhere it is shown; an iterate that leaves the domain raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla
from scipy.optimize import minimize_scalar

from ..errors import SceneError, SolverError
from ..frequency_response import FrequencyResponse
from ..linearize import _DENSE_MAX, TRANSFER, TRANSFER_UNITS, LinearModel, Resonance, linearize, operating_point
from ..scene import Scene
from ..simulation import Simulation
from ..plan import planned_system
from ..system import DeaSystem

DEFAULT_TRANSFER = ["stretch", "displacement_m", "thickness_strain", "current_A", "admittance_S", "impedance_ohm"]

# electrode segments of the coarse model whose poles seed the resonance search of a large model
_COARSE_SEGMENTS = 64
# no magnitude peak above this damping ratio (second-order system: the peak exists for zeta < 1/sqrt(2))
_PEAK_ZETA_MAX = 2**-0.5
# points drawn around a resonance besides the peaks, at f0 (1 + x zeta): the shape of the peak on a plot
_PEAK_SHAPE = (-2.0, -1.0, -0.5, 0.5, 1.0, 2.0)


def dc_bias(scene: Scene) -> float:
    """The drive's DC value [V]: the operating point of the small-signal view."""
    d = scene.drive
    return d.bias_V + (d.amplitude_V if d.waveform == "dc" else 0.0)


def frequency_grid(scene: Scene, points: int | None = None) -> np.ndarray:
    """The scene's log-spaced grid [Hz] from ``analysis.f_start_Hz`` to ``analysis.f_stop_Hz``."""
    a = scene.analysis
    if not a.f_stop_Hz > a.f_start_Hz:
        raise SceneError("analysis.f_stop_Hz", a.f_stop_Hz, f"> analysis.f_start_Hz = {a.f_start_Hz:g} Hz")
    return np.geomspace(a.f_start_Hz, a.f_stop_Hz, points or a.frequency_points)


def _check_names(system: DeaSystem, scene: Scene, names: list[str] | None) -> list[str]:
    names = list(names or scene.analysis.transfer_functions or DEFAULT_TRANSFER)
    if system.prescribed and "blocked_force_N" not in names and scene.analysis.kind == "blocking":
        names.append("blocked_force_N")
    for n in names:
        if n not in TRANSFER_UNITS:
            raise SceneError("analysis.transfer_functions", n, "names among " + ", ".join(TRANSFER_UNITS))
        if n == "blocked_force_N" and not system.prescribed:
            raise SceneError("analysis.transfer_functions", n, "blocked_force_N only for a clamped film "
                                                               "(load.kind = 'clamp')")
    return names


def resonances(scene: Scene, lm: LinearModel | None = None, band_Hz: tuple[float, float] | None = None
               ) -> list[Resonance]:
    """Oscillatory modes of the small-signal model of ``scene`` (natural frequency, damping ratio, Q).

    Poles of the pencil ``(A, M)`` (:mod:`dynsim.linearize`) with natural frequencies within a factor 2 of
    the band (default: the scene's ``f_start_Hz .. f_stop_Hz``). Up to ``_DENSE_MAX`` states the pencil is
    solved densely; above, the poles of the same scene on a ``_COARSE_SEGMENTS``-segment ladder seed an
    inverse iteration on the full model.

    Returns
    -------
    list of Resonance
        ``f_Hz`` (natural frequency [Hz]), ``damping_ratio`` [1], ``quality_factor`` [1], by frequency.
    """
    band_Hz = band_Hz or (scene.analysis.f_start_Hz, scene.analysis.f_stop_Hz)
    if lm is None:
        system = planned_system(scene)
        lm = linearize(system, 0.0, operating_point(system, dc_bias(scene)))
    guesses = None
    if len(lm.M) > _DENSE_MAX:
        coarse = planned_system(scene.replace(analysis={"segments": _COARSE_SEGMENTS}))
        guesses = linearize(coarse, 0.0, operating_point(coarse, dc_bias(scene))).poles()
    return lm.resonances(band_Hz, guesses)


def _peak_points(lm: LinearModel, modes: list[Resonance], names: list[str], band_Hz) -> list[float]:
    """Frequencies [Hz] at each lightly damped resonance in the band: the magnitude peak of every transfer
    function near it (bounded Brent search over f0 (1 +- 3 zeta)) and a few points that draw its shape."""
    pts: list[float] = []
    for r in modes:
        z, f0 = r.damping_ratio, r.f_Hz
        if not 0.0 < z < _PEAK_ZETA_MAX:
            continue  # no peak (or an undamped mode, whose peak is a pole on the axis)
        lo, hi = max(band_Hz[0], f0 * max(1.0 - 3.0 * z, 0.5)), min(band_Hz[1], f0 * (1.0 + 3.0 * z))
        if not lo < hi:
            continue
        pts += [f0 * (1.0 + x * z) for x in _PEAK_SHAPE if lo < f0 * (1.0 + x * z) < hi]
        for name in names:
            def minus_mag(f, name=name):
                return -abs(lm.response(np.array([2 * np.pi * f]), [name])[name][0])

            best = minimize_scalar(minus_mag, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-4 * z * f0})
            pts.append(float(best.x))
    return pts


def small_signal(scene: Scene, f_Hz: np.ndarray | None = None, names: list[str] | None = None,
                 exact_line: bool | None = None) -> dict[str, FrequencyResponse]:
    """Small-signal transfer functions about the DC operating point.

    Parameters
    ----------
    scene : Scene
    f_Hz : array, optional
        Frequencies [Hz]. Default: ``analysis.frequency_points`` in all, log-spaced over the scene's band
        except for the points placed at each resonance peak (``_peak_points``), so that the peak magnitude
        of every transfer function is on the grid.
    names : list of str, optional
        Outputs among ``TRANSFER_UNITS`` (default: the scene's ``transfer_functions``, else a standard set).
    exact_line : bool, optional
        Fixed-stretch scenes only: the exact line admittance ``sqrt(j w C/R) tanh(sqrt(j w R C))`` instead of
        the ladder (default: ``analysis.exact_line``).

    Returns
    -------
    dict of FrequencyResponse
        By name; each ``meta`` has ``bias_V``, ``operating_stretch``, ``model``, ``grid`` and
        ``resonances`` (list of ``{f_Hz, damping_ratio, quality_factor}``).
    """
    system = planned_system(scene)
    names = _check_names(system, scene, names)
    exact = scene.analysis.exact_line if exact_line is None else exact_line
    bias = dc_bias(scene)
    y = operating_point(system, bias)
    lm = linearize(system, 0.0, y)
    if f_Hz is None:
        log_grid = frequency_grid(scene)
        band = (float(log_grid[0]), float(log_grid[-1]))
        modes = resonances(scene, lm, band)
        peaks = _peak_points(lm, modes, names, band) if not exact else []
        n_log = max(len(log_grid) - len(peaks), len(log_grid) // 2)
        f_Hz = np.unique(np.concatenate([frequency_grid(scene, n_log), peaks]))
        grid = f"{n_log} log-spaced points and {len(f_Hz) - n_log} at resonance peaks"
    else:
        f_Hz = np.asarray(f_Hz, float)
        modes = resonances(scene, lm, (float(f_Hz.min()), float(f_Hz.max())))
        grid = "as given"
    omega = 2 * np.pi * f_Hz
    data = _exact_line_response(system, y, bias, omega, names) if exact else lm.response(omega, names)
    meta = {"bias_V": bias, "operating_stretch": float(y[system.iL] + system.lam0),
            "model": "exact line" if exact else f"{system.N}-segment ladder", "grid": grid,
            "resonances": [r.to_dict() for r in modes]}
    return {n: FrequencyResponse(f_Hz, data[n], n, TRANSFER[n][2], input_name=TRANSFER[n][1], meta=meta,
                                 output_name=TRANSFER[n][0]) for n in names}


def statespace(scene: Scene, outputs: list[str] | None = None):
    """The small-signal model of ``scene`` about its DC operating point as a ``control.StateSpace``.

    Input ``source_voltage_V`` [V]; outputs among ``stretch``, ``displacement_m``, ``thickness_strain``,
    ``current_A`` and (clamped films) ``blocked_force_N`` (default: all); algebraic states eliminated
    (:meth:`dynsim.linearize.LinearModel.to_statespace`). Needs python-control.

    Returns
    -------
    control.StateSpace
        Time in s; input in V; outputs in their units per the names (``current_A`` in A, ...).
    """
    system = planned_system(scene)
    return linearize(system, 0.0, operating_point(system, dc_bias(scene))).to_statespace(outputs)


def _exact_line_response(system: DeaSystem, y: np.ndarray, bias: float, omega: np.ndarray, names) -> dict:
    """Fixed stretch: the continuous RC line (MODEL.md section 6) behind the source resistance."""
    if not system.prescribed:
        raise SceneError("analysis.exact_line", True, "false unless the stretch is fixed (load.kind = 'clamp')")
    mech = system.mech
    lam = float(y[system.iL] + system.lam0)
    R_sq, _ = system.sheet(lam, max(system.lam_max, lam))
    R, _ = system.line.line_resistance(R_sq, 0.0, lam)
    C = float(mech.capacitance(lam))
    s = np.sqrt(1j * omega * R * C)
    Y_line = np.sqrt(1j * omega * C / R) * np.tanh(s)
    i = Y_line / (1 + system.port.R_s * Y_line)  # per volt of source
    v_tab = 1 - system.port.R_s * i
    out = {}
    for n in names:
        if n in ("stretch", "displacement_m", "thickness_strain"):
            out[n] = np.zeros(len(omega), complex)
        elif n == "current_A":
            out[n] = i
        elif n == "admittance_S":
            out[n] = Y_line
        elif n == "impedance_ohm":
            out[n] = 1 / Y_line
        elif n == "blocked_force_N":
            # the mean segment voltage of the line is its charge over C: (Y_line v_tab / j w) / C
            mean_dv = Y_line * v_tab / (1j * omega * C)
            out[n] = mech.face_area * mech.maxwell_coefficient(lam) * 2 * bias * mean_dv
    return out


# -- the admissible domain -------------------------------------------------------------------------------
# the events' thresholds (blocks.membrane, blocks.electrode): an iterate must stay below them
_LOCK_USED_MAX = 0.99  # (I1 - 3) / Jm
_RESISTANCE_RISE_MAX = 1e4  # R_sq / R_sq0 (percolation)
# a start must keep a margin: it is an estimate
_LOCK_USED_START = 0.9
_RESISTANCE_RISE_START = 1e2
# a linear (+ second-order) start is an expansion: beyond these it is not trusted
_LINEAR_EXCURSION_MAX = 0.25  # stretch excursion (first + second order) relative to the operating stretch


def _domain_violation(system: DeaSystem, Y: np.ndarray, lock_used_max: float = _LOCK_USED_MAX,
                      resistance_rise_max: float = _RESISTANCE_RISE_MAX) -> str | None:
    """Why some row of ``Y`` (states, one per row) is not a state of the film, or None: stretch and viscous
    stretches positive, the equilibrium spring and every branch inside its Gent lock, the electrode still
    percolating (MODEL.md sections 2, 3, 5)."""
    Y = np.atleast_2d(Y)
    if not np.all(np.isfinite(Y)):
        return "a non-finite state"
    mech, mode = system.mech, system.mech.mode
    lam = Y[:, system.iL] + system.lam0
    if lam.min() <= 0.0:
        return f"stretch {lam.min():.4g} <= 0"
    if math.isfinite(mech.Jm_a):
        used = (mode.I1(lam) - 3.0) / mech.Jm_a
        j = int(np.argmax(used))
        if used[j] >= lock_used_max:
            return (f"stretch {lam[j]:.4g} past {100 * lock_used_max:g} % of the Gent lock "
                    f"(lock stretch {mech.lock_stretch:.4g})")
    for k, (_mu, J, _eta) in enumerate(system.branches):
        xi = Y[:, system.sX.start + k] + system.lam0
        if xi.min() <= 0.0:
            return f"viscous stretch {k + 1} at {xi.min():.4g} <= 0"
        if math.isfinite(J):
            used = (mode.I1(lam / xi) - 3.0) / J
            j = int(np.argmax(used))
            if used[j] >= lock_used_max:
                return f"branch {k + 1} past {100 * lock_used_max:g} % of its lock (elastic stretch {lam[j] / xi[j]:.4g})"
    sheet = system.sheet
    if sheet.law == "percolation":
        margin = np.array([sheet.percolation_margin(float(x), max(system.lam_max, float(x))) for x in lam])
        j = int(np.argmin(margin))
        if margin[j] <= resistance_rise_max ** (-1.0 / sheet.t):
            return (f"stretch {lam[j]:.4g}: the electrode's sheet resistance past {resistance_rise_max:g} x its "
                    "rest value (loss of percolation)")
    return None


def _linear_start_problem(system: DeaSystem, y_op, Z, shift, Y2) -> str | None:
    """Why the linear periodic orbit plus its second-order corrections is not a trustworthy start, or None:
    it leaves the domain (with margin) or swings the stretch too far for a linearization. (A poor but
    admissible start costs periods, not accuracy: every iterate is checked, and a start that hits an event
    falls back to the warm-up.)"""
    theta = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)[:, None]
    orbit = y_op + shift + (Z[None, :] * np.exp(1j * theta)).real + (Y2[None, :] * np.exp(2j * theta)).real
    bad = _domain_violation(system, orbit, _LOCK_USED_START, _RESISTANCE_RISE_START)
    if bad:
        return f"it leaves the film's domain: {bad}"
    iL = system.iL
    lam_op = float(y_op[iL] + system.lam0)
    a1, a2 = abs(Z[iL]), abs(shift[iL]) + abs(Y2[iL])
    if a1 + a2 > _LINEAR_EXCURSION_MAX * lam_op:
        return (f"its stretch swings by up to {a1 + a2:.3g} about {lam_op:.4g}, beyond "
                f"{100 * _LINEAR_EXCURSION_MAX:g} % of the operating stretch")
    return None


# -- large signal ---------------------------------------------------------------------------------------------
@dataclass
class PeriodicSteadyState:
    f_Hz: float
    periods: int
    converged: bool
    last_change: float  # largest change of the state over the last period, relative to its swing
    criterion: str
    t_s: np.ndarray  # one period, uniform samples (endpoint excluded)
    series: dict  # name -> samples over the last period
    harmonics: dict  # name -> complex amplitudes X_k, k = 0..K (X_0 the mean)
    mean_drift_per_period: dict = field(default_factory=dict)
    start: str = "linear + second order"  # where the iteration started, and why
    extrapolations: int = 0  # accepted jumps on the period map (Newton steps or extrapolations)
    rejected_extrapolations: int = 0

    def thd(self, name: str) -> float:
        """sqrt(sum_{k>=2} |X_k|**2) / |X_1| of an output."""
        X = self.harmonics[name]
        return float(np.sqrt(np.sum(np.abs(X[2:]) ** 2)) / max(abs(X[1]), 1e-300))


def _dft(samples: np.ndarray, K: int) -> np.ndarray:
    n = len(samples)
    F = np.fft.rfft(samples) / n
    X = np.zeros(K + 1, complex)
    X[0] = F[0].real
    X[1:] = 2 * F[1:K + 1]  # x(t) = X0 + sum Re(X_k e^{j k w t})
    return X


def _linear_orbit(system: DeaSystem, y_op: np.ndarray, f_Hz: float, A: float):
    """The linear periodic solution about ``y_op`` (``Z``: ``y = y_op + Re(Z e^{jwt})``), the second-order
    shift of its mean and its second harmonic ``Y2`` (docs/frequency.md, "Large signal"), and the linear
    stretch phasor per volt.

    The Maxwell stress goes as v**2: the quadratic terms of f along the linear orbit, evaluated at the bias
    (sin = 0 at t = 0), shift the mean state (-A^-1 <f2>) and drive a second harmonic; without them the orbit
    starts off its mean and rings at the resonance."""
    lm = linearize(system, 0.0, y_op)
    x = lm.solve(2 * np.pi * f_Hz)  # per unit phasor; A sin = Re(-jA e^{jwt})
    keep = np.nonzero(~np.isin(np.arange(system.n), np.arange(system.n)[system.sQ]))[0]
    Z = np.zeros(system.n, complex)
    Z[keep] = -1j * A * x
    f0 = system.rhs(0.0, y_op)

    def H(d):  # second difference along d: the quadratic form H[d, d] of f (plus fourth-order terms)
        return (system.rhs(0.0, y_op + d) + system.rhs(0.0, y_op - d) - 2 * f0)[keep]

    H_rr, H_ii = H(Z.real), H(Z.imag)
    H_ri = (H(Z.real + Z.imag) - H(Z.real - Z.imag)) / 4.0  # polarization
    shift = np.zeros(system.n)
    shift[keep] = -spla.spsolve(lm.A.tocsc(), (H_rr + H_ii) / 4.0)  # the mean: A shift + <f2> = 0
    # the second harmonic: (2 j w M - A) Y2 = F2 with F2 = (H_rr - H_ii)/4 + j H_ri/2
    Y2 = np.zeros(system.n, complex)
    Y2[keep] = lm.solve(4 * np.pi * f_Hz, (H_rr - H_ii) / 4.0 + 0.5j * H_ri)
    return Z, shift, Y2, x[system.iL]


def periodic_steady_state(scene: Scene, f_Hz: float, outputs: list[str], start: str = "auto") -> PeriodicSteadyState:
    """Integrate ``bias + A sin(2 pi f t)`` period by period to its periodic steady state (module docstring).

    Parameters
    ----------
    scene : Scene
    f_Hz : float
        Drive frequency [Hz].
    outputs : list of str
        Named outputs (``dynsim.result``) whose last period and harmonics are kept.
    start : {'auto', 'linear', 'operating_point'}
        'auto': the linear + second-order orbit when it is admissible and within an expansion's reach
        (``_linear_start_problem``), else the relaxed operating point at rest (a warm-up transient);
        'linear' insists on the expansion (raises if it leaves the domain); 'operating_point' always warms up.

    Raises
    ------
    SceneError
        ``drive.amplitude_V`` when the film's own periodic response at this amplitude reaches the Gent lock,
        the loss of percolation or pull-in (an event stops a period that started from an admissible state).
    SolverError
        When a period fails to integrate or leaves the domain without an event.
    """
    if start not in ("auto", "linear", "operating_point"):
        raise ValueError(f"start = {start!r}: valid values are 'auto', 'linear' and 'operating_point'")
    a = scene.analysis
    # the lock and the loss of percolation stop an iterate whatever the transient policy says
    sc = scene.replace(drive={"waveform": "sine", "frequency_Hz": f_Hz}, analysis={"ledger": False},
                       events={"gent_lock": "stop", "percolation_loss": "stop"})
    bias, A = sc.drive.bias_V, sc.drive.amplitude_V
    lin_sys = planned_system(sc)
    y_op = operating_point(lin_sys, bias)
    Z, shift, Y2, x_lam = _linear_orbit(lin_sys, y_op, f_Hz, A)
    problem = None if start == "operating_point" else _linear_start_problem(lin_sys, y_op, Z, shift, Y2)
    if start == "linear" and problem and problem.startswith("it leaves"):
        raise SceneError("drive.amplitude_V", A, f"an amplitude whose linear orbit at {f_Hz:g} Hz stays in the "
                                                 "film's domain (or start = 'auto')", problem)
    linear_start = start == "linear" or (start == "auto" and problem is None)
    if a.atol_stretch is None and linear_start:
        # the stretch swing the tolerance must resolve: far above a resonance it is orders of magnitude below
        # the plan's quasi-static estimate; without a bias it is second order (the 2f motion)
        swing = max(2 * A * abs(x_lam), 2 * abs(Y2[lin_sys.iL]), abs(shift[lin_sys.iL]))
        sc = sc.replace(analysis={"atol_stretch": max(0.1 * a.rtol * swing, 1e-15)})
    sim = Simulation(sc)
    system = sim.system
    T = 1.0 / f_Hz
    n = a.samples_per_period
    times = np.linspace(0.0, T, n + 1)
    y = operating_point(system, bias)
    if linear_start:
        y = y + Z.real + shift + Y2.real
        start_text = "linear + second order"
    else:
        start_text = ("warm-up from the relaxed operating point at rest" if start == "operating_point" else
                      f"warm-up from the relaxed operating point at rest: the linear start was rejected ({problem})")
    iL, sU = system.iL, system.sU

    def change_of(Y, y0):
        swing_l = max(np.ptp(Y[:, iL]), 1e-15)
        swing_u = max(np.ptp(Y[:, sU]), 1e-12 * max(abs(bias), 1.0))
        return max(abs(Y[-1, iL] - y0[iL]) / swing_l, float(np.max(np.abs(Y[-1, sU] - y0[sU]))) / swing_u)

    means: list[float] = []
    history: list[np.ndarray] = [y.copy()]
    newton = len(np.nonzero(system.mass)[0]) <= _NEWTON_MAX_STATES
    jumps = rejected = 0
    gap = _MPE_ORDER + 1  # plain periods between jumps; doubles after each rejected jump
    since = 0  # plain periods since the last jump or reset
    # a start or jump under trial: (state to fall back to, change it must beat); a linear start that hits
    # an event falls back to the warm-up
    trial = (operating_point(system, bias), math.inf) if linear_start and start == "auto" else None
    change, last, below, k = math.inf, None, 0, 0
    while k < a.max_periods:
        k += 1
        failure = None
        try:
            r = sim.run(output_times=times, y0=y, t_end=T)
        except SolverError as exc:
            failure, r = str(exc), None
        if r is not None and r.solution.stopped_early:
            ev = r.events[-1]
            failure = f"{ev.name} at t = {ev.time_s:.6g} s of period {k}, stretch {ev.stretch:.6g}"
        elif r is not None:
            bad = _domain_violation(system, r.solution.y)
            failure = f"period {k} left the film's domain: {bad}" if bad else None
        if trial is not None and (failure or change_of(r.solution.y, y) >= trial[1]):
            # the start or the jump led nowhere better: back to the fallback, wait longer before the next jump
            if trial[1] == math.inf:
                start_text = f"warm-up from the relaxed operating point at rest: the linear start failed ({failure})"
            else:
                rejected, gap = rejected + 1, 2 * gap
            y, trial, since, below = trial[0], None, 0, 0
            history = [y.copy()]
            continue
        trial = None
        if failure and r is not None and r.solution.stopped_early:
            raise SceneError("drive.amplitude_V", A, f"an amplitude whose periodic response at {f_Hz:g} Hz the "
                                                     "film survives", failure)
        if failure:
            raise SolverError(f"periodic steady state at {f_Hz:g} Hz ({start_text}): {failure}")
        Y = r.solution.y
        change = change_of(Y, y)
        last = r
        y = Y[-1].copy()
        means.append(float(np.mean(Y[:-1, iL])) + system.lam0)
        history = (history + [y.copy()])[-(_MPE_ORDER + 2):]
        since += 1
        below = below + 1 if change < a.periodic_tol else 0
        if below >= 2:  # twice in a row: one small change can be the integration's noise (far above resonance)
            break
        if a.pss_extrapolation and len(history) == _MPE_ORDER + 2 and since >= gap:
            # slowly decaying modes (a lightly damped resonance, viscous creep) make the period map converge
            # linearly: jump towards its fixed point, by a Newton step with the map's finite-difference
            # Jacobian (small systems) or by minimal polynomial extrapolation of the period-end states
            since = 0
            if newton:
                candidate, used = _newton_step(sim, history[-2], y, T, np.ptp(Y, axis=0))
                k += used
            else:
                candidate = _mpe(history, np.maximum(np.ptp(Y, axis=0), 1e-300))
            if candidate is None or _domain_violation(system, candidate) is not None:
                rejected, gap = rejected + 1, 2 * gap  # a jump may not leave the domain
                continue
            trial = (y, change)
            y = candidate
            history = [y.copy()]
            jumps += 1
    if last is None:
        raise SolverError(f"periodic steady state at {f_Hz:g} Hz: no period integrated ({start_text})")
    r = last
    series = {nm: r[nm][:-1] for nm in outputs}
    series["terminal_voltage_V"] = r["terminal_voltage_V"][:-1]
    series["charge_C"] = r["charge_C"][:-1]
    harmonics = {nm: _dft(series[nm], a.harmonics) for nm in series}
    # drift of the mean stretch over the last period (0 at a true periodic steady state)
    drift = {"stretch": means[-1] - means[-2] if len(means) > 1 else float("nan")}
    criterion = f"max over stretch and charges of |y(T) - y(0)| / swing < {a.periodic_tol:g} in two successive periods"
    if jumps:
        criterion += f" (after {jumps} {'Newton steps' if newton else 'extrapolations'} on the period map)"
    return PeriodicSteadyState(f_Hz, k, below >= 2, change, criterion, r["time_s"][:-1], series,
                               harmonics, drift, start_text, jumps, rejected)


_MPE_ORDER = 4
# up to this many differential states a jump is a Newton step on the period map (one period per state for
# its finite-difference Jacobian); above, minimal polynomial extrapolation
_NEWTON_MAX_STATES = 40


def _newton_step(sim: Simulation, y_prev: np.ndarray, y_next: np.ndarray, T: float, swing: np.ndarray):
    """A Newton step towards the fixed point of the period map P, from ``y_next = P(y_prev)``:
    ``y* = y_prev + (I - J)^-1 (P(y_prev) - y_prev)`` with ``J = dP/dy`` over the differential states by
    finite differences (one period each; algebraic states follow). Returns (candidate or None, periods used).
    Steps: 1e-3 of each state's swing, at least 100 times its integration tolerance."""
    system, tol = sim.system, sim.tolerances
    d = np.nonzero(system.mass)[0]
    ends = np.array([0.0, T])
    J = np.empty((len(d), len(d)))
    for col, i in enumerate(d):
        h = max(1e-3 * swing[i], 100.0 * (tol.rtol * abs(y_prev[i]) + tol.atol[i]))
        yp = y_prev.copy()
        yp[i] += h
        try:
            r = sim.run(output_times=ends, y0=yp, t_end=T)
        except SolverError:
            return None, col + 1
        if r.solution.stopped_early:
            return None, col + 1
        J[:, col] = (r.solution.y[-1][d] - y_next[d]) / h
    try:
        delta = np.linalg.solve(np.eye(len(d)) - J, (y_next - y_prev)[d])
    except np.linalg.LinAlgError:
        return None, len(d)
    out = y_next.copy()
    out[d] = y_prev[d] + delta
    return out, len(d)


def _mpe(xs: list[np.ndarray], scale: np.ndarray) -> np.ndarray:
    """Minimal polynomial extrapolation (Cabay & Jackson) of iterates x_0..x_{m+1}: the combination
    sum g_i x_i, sum g_i = 1, whose differences cancel in least squares. Components are scaled by their
    swing so that charges in volts and stretches weigh alike."""
    X = np.array(xs) / scale
    U = np.diff(X, axis=0).T  # n x (m+1)
    c, *_ = np.linalg.lstsq(U[:, :-1], -U[:, -1], rcond=None)
    g = np.append(c, 1.0)
    if not np.isfinite(g).all() or abs(g.sum()) < 1e-12:
        return xs[-1]
    g = g / g.sum()
    return (g @ X[:-1]) * scale


@dataclass
class LargeSignalSweep:
    f_Hz: np.ndarray
    states: list[PeriodicSteadyState]
    amplitude_V: float
    bias_V: float

    @property
    def converged(self) -> np.ndarray:
        """Per frequency: whether the periodic steady state converged within ``analysis.max_periods``."""
        return np.array([s.converged for s in self.states], bool)

    def fundamental(self, name: str, unit: str) -> FrequencyResponse:
        """The first-harmonic response per volt of drive amplitude, as a transfer function (phasor -jA), with
        the per-point ``converged`` mask."""
        data = np.array([s.harmonics[name][1] for s in self.states]) / (-1j * self.amplitude_V)
        return FrequencyResponse(self.f_Hz, data, name, unit, meta={"view": "large signal",
                                                                    "amplitude_V": self.amplitude_V},
                                 converged=self.converged)

    def table(self, name: str) -> list[dict]:
        rows = []
        for s in self.states:
            X = s.harmonics[name]
            rows.append({"f_Hz": s.f_Hz, "periods": s.periods, "converged": s.converged, "last_change": s.last_change,
                         "start": s.start, "extrapolations": s.extrapolations,
                         "mean": float(X[0].real), "mean_stretch_drift_per_period": s.mean_drift_per_period["stretch"],
                         "thd": s.thd(name),
                         "harmonic_magnitudes": [float(abs(v)) for v in X[1:]],
                         "harmonic_phases_deg": [float(np.degrees(np.angle(v))) for v in X[1:]]})
        return rows


def large_signal(scene: Scene, f_Hz: np.ndarray | None = None, outputs: list[str] | None = None) -> LargeSignalSweep:
    """Periodic steady states of ``drive.bias_V + drive.amplitude_V sin(2 pi f t)`` at each frequency
    (default: ``analysis.large_signal_points`` log-spaced over the scene's band)."""
    f_Hz = frequency_grid(scene, scene.analysis.large_signal_points) if f_Hz is None else np.asarray(f_Hz, float)
    outputs = outputs or ["stretch", "current_A"]
    states = [periodic_steady_state(scene, float(f), outputs) for f in f_Hz]
    return LargeSignalSweep(f_Hz, states, scene.drive.amplitude_V, scene.drive.bias_V)
