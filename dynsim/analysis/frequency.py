"""Frequency responses of a scene, in two views that must agree.

Small signal: the DAE linearized about its DC operating point (the relaxed equilibrium at the drive's DC
value), ``(j w M - A) x = B u`` solved with one sparse LU per frequency (:mod:`dynsim.linearize`). For a
fixed stretch the exact distributed-line admittance can replace the ladder (MODEL.md section 6).

Large signal: the full nonlinear DAE driven by ``bias + A sin(w t)``, integrated period by period until the
state changes by less than ``periodic_tol`` of its swing over one period (periodic steady state). It starts
from the linear periodic solution about the operating point plus the second-order shift of the mean (the
period average of the quadratic terms, solved at DC), so only higher-order corrections have to decay; the
periodic orbit it converges to does not depend on the start. The last period gives the fundamental and
harmonics (DFT of uniform samples), the THD, the drift of the mean per period, and the hysteresis loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import SceneError
from ..frequency_response import FrequencyResponse
from ..linearize import TRANSFER_UNITS, linearize, operating_point
from ..scene import Scene
from ..simulation import Simulation
from ..plan import planned_system
from ..system import DeaSystem

DEFAULT_TRANSFER = ["stretch", "displacement_m", "thickness_strain", "current_A", "admittance_S", "impedance_ohm"]


def dc_bias(scene: Scene) -> float:
    """The drive's DC value [V]: the operating point of the small-signal view."""
    d = scene.drive
    return d.bias_V + (d.amplitude_V if d.waveform == "dc" else 0.0)


def frequency_grid(scene: Scene, points: int | None = None) -> np.ndarray:
    a = scene.analysis
    if not a.f_stop_Hz > a.f_start_Hz:
        raise SceneError("analysis.f_stop_Hz", a.f_stop_Hz, f"> analysis.f_start_Hz = {a.f_start_Hz:g} Hz")
    return np.geomspace(a.f_start_Hz, a.f_stop_Hz, points or a.frequency_points)


def small_signal(scene: Scene, f_Hz: np.ndarray | None = None, names: list[str] | None = None,
                 exact_line: bool | None = None) -> dict[str, FrequencyResponse]:
    """Small-signal transfer functions per volt of source voltage about the DC operating point.

    Parameters
    ----------
    scene : Scene
    f_Hz : array, optional
        Frequencies [Hz] (default: the scene's log grid).
    names : list of str, optional
        Outputs among ``TRANSFER_UNITS`` (default: the scene's ``transfer_functions``, else a standard set).
    exact_line : bool, optional
        Fixed-stretch scenes only: the exact line admittance ``sqrt(j w C/R) tanh(sqrt(j w R C))`` instead of
        the ladder (default: ``analysis.exact_line``).
    """
    f_Hz = frequency_grid(scene) if f_Hz is None else np.asarray(f_Hz, float)
    system = planned_system(scene)
    names = list(names or scene.analysis.transfer_functions or DEFAULT_TRANSFER)
    if system.prescribed and "blocked_force_N" not in names and scene.analysis.kind == "blocking":
        names.append("blocked_force_N")
    for n in names:
        if n not in TRANSFER_UNITS:
            raise SceneError("analysis.transfer_functions", n, "names among " + ", ".join(TRANSFER_UNITS))
        if n == "blocked_force_N" and not system.prescribed:
            raise SceneError("analysis.transfer_functions", n, "blocked_force_N only for a clamped film "
                                                               "(load.kind = 'clamp')")
    exact = scene.analysis.exact_line if exact_line is None else exact_line
    bias = dc_bias(scene)
    y = operating_point(system, bias)
    omega = 2 * np.pi * f_Hz
    if exact:
        data = _exact_line_response(system, y, bias, omega, names)
    else:
        data = linearize(system, 0.0, y).response(omega, names)
    meta = {"bias_V": bias, "operating_stretch": float(y[system.iL] + system.lam0),
            "model": "exact line" if exact else f"{system.N}-segment ladder"}
    return {n: FrequencyResponse(f_Hz, data[n], n, TRANSFER_UNITS[n], meta=meta) for n in names}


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


def periodic_steady_state(scene: Scene, f_Hz: float, outputs: list[str], start: str = "linear") -> PeriodicSteadyState:
    """Integrate ``bias + A sin(2 pi f t)`` period by period to its periodic steady state (module docstring)."""
    a = scene.analysis
    sc = scene.replace(drive={"waveform": "sine", "frequency_Hz": f_Hz}, analysis={"ledger": False})
    bias, A = sc.drive.bias_V, sc.drive.amplitude_V
    # the start: the linear periodic solution about the operating point plus its second-order corrections.
    # The Maxwell stress goes as v**2: the quadratic terms of f along the linear orbit, evaluated at the bias
    # (sin = 0 at t = 0), shift the mean state (-A^-1 <f2>) and drive a second harmonic; without them the
    # orbit starts off its mean and rings at the resonance.
    lin_sys = planned_system(sc)
    y_op = operating_point(lin_sys, bias)
    lm = linearize(lin_sys, 0.0, y_op)
    x = lm.solve(2 * np.pi * f_Hz)  # per unit phasor; A sin = Re(-jA e^{jwt})
    keep = np.nonzero(~np.isin(np.arange(lin_sys.n), np.arange(lin_sys.n)[lin_sys.sQ]))[0]
    Z = np.zeros(lin_sys.n, complex)
    Z[keep] = -1j * A * x
    f0 = lin_sys.rhs(0.0, y_op)

    def H(d):  # second difference along d: the quadratic form H[d, d] of f (plus fourth-order terms)
        return (lin_sys.rhs(0.0, y_op + d) + lin_sys.rhs(0.0, y_op - d) - 2 * f0)[keep]

    H_rr, H_ii = H(Z.real), H(Z.imag)
    H_ri = (H(Z.real + Z.imag) - H(Z.real - Z.imag)) / 4.0  # polarization
    shift = np.zeros(lin_sys.n)
    shift[keep] = -spla.spsolve(lm.A.tocsc(), (H_rr + H_ii) / 4.0)  # the mean: A shift + <f2> = 0
    # the second harmonic: (2 j w M - A) Y2 = F2 with F2 = (H_rr - H_ii)/4 + j H_ri/2
    Y2 = np.zeros(lin_sys.n, complex)
    Y2[keep] = lm.solve(4 * np.pi * f_Hz, (H_rr - H_ii) / 4.0 + 0.5j * H_ri)
    if a.atol_stretch is None:
        # the stretch swing the tolerance must resolve: far above a resonance it is orders of magnitude below
        # the plan's quasi-static estimate; without a bias it is second order (the 2f motion)
        swing = max(2 * A * abs(x[lin_sys.iL]), 2 * abs(Y2[lin_sys.iL]), abs(shift[lin_sys.iL]))
        sc = sc.replace(analysis={"atol_stretch": max(0.1 * a.rtol * swing, 1e-15)})
    sim = Simulation(sc)
    system = sim.system
    T = 1.0 / f_Hz
    n = a.samples_per_period
    times = np.linspace(0.0, T, n + 1)
    y = operating_point(system, bias)
    if start == "linear":
        y = y + Z.real + shift + Y2.real
    iL, sU = system.iL, system.sU
    means: list[float] = []
    history: list[np.ndarray] = [y.copy()]
    extrapolations = 0
    use_mpe, change_before_jump, y_before_jump = a.pss_extrapolation, None, y
    change = math.inf
    for k in range(1, a.max_periods + 1):
        r = sim.run(output_times=times, y0=y, t_end=T)
        Y = r.solution.y
        y_end = Y[-1]
        swing_l = max(np.ptp(Y[:, iL]), 1e-15)
        swing_u = max(np.ptp(Y[:, sU]), 1e-12 * max(abs(bias), 1.0))
        change = max(abs(y_end[iL] - y[iL]) / swing_l, float(np.max(np.abs(y_end[sU] - y[sU]))) / swing_u)
        y = y_end
        means.append(float(np.mean(Y[:-1, iL])) + system.lam0)
        history.append(y.copy())
        if change_before_jump is not None:
            if change >= change_before_jump:
                # the jump did not help here: back to the last plain iterate, plain iteration from now on
                use_mpe = False
                y = y_before_jump
                history = [y.copy()]
            change_before_jump = None
        if use_mpe and change >= a.periodic_tol and len(history) == _MPE_ORDER + 2:
            # slowly decaying modes (a lightly damped resonance) make the period map converge linearly:
            # minimal polynomial extrapolation of the period-end states jumps towards its fixed point
            scale = np.maximum(np.ptp(Y, axis=0), 1e-300)
            y_before_jump = y
            y = _mpe(history, scale)
            history = [y.copy()]
            extrapolations += 1
            change_before_jump = change
        if r.solution.stopped_early:
            raise SceneError("drive.amplitude_V", A, "an amplitude the film survives: "
                             f"{r.events[-1].name} at {f_Hz:g} Hz")
        if change < a.periodic_tol and k >= 2:
            break
    series = {nm: r[nm][:-1] for nm in outputs}
    series["terminal_voltage_V"] = r["terminal_voltage_V"][:-1]
    series["charge_C"] = r["charge_C"][:-1]
    harmonics = {nm: _dft(series[nm], a.harmonics) for nm in series}
    # drift of the mean stretch over the last period (0 at a true periodic steady state)
    drift = {"stretch": means[-1] - means[-2] if len(means) > 1 else float("nan")}
    criterion = f"max over stretch and charges of |y(T) - y(0)| / swing < {a.periodic_tol:g}"
    if extrapolations:
        criterion += f" (after {extrapolations} extrapolations of the period map)"
    return PeriodicSteadyState(f_Hz, k, change < a.periodic_tol, change, criterion,
                               r["time_s"][:-1], series, harmonics, drift)


_MPE_ORDER = 4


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

    def fundamental(self, name: str, unit: str) -> FrequencyResponse:
        """The first-harmonic response per volt of drive amplitude, as a transfer function (phasor -jA)."""
        data = np.array([s.harmonics[name][1] for s in self.states]) / (-1j * self.amplitude_V)
        return FrequencyResponse(self.f_Hz, data, name, unit, meta={"view": "large signal"})

    def table(self, name: str) -> list[dict]:
        rows = []
        for s in self.states:
            X = s.harmonics[name]
            rows.append({"f_Hz": s.f_Hz, "periods": s.periods, "converged": s.converged, "last_change": s.last_change,
                         "mean": float(X[0].real), "mean_stretch_drift_per_period": s.mean_drift_per_period["stretch"],
                         "thd": s.thd(name),
                         "harmonic_magnitudes": [float(abs(v)) for v in X[1:]],
                         "harmonic_phases_deg": [float(np.degrees(np.angle(v))) for v in X[1:]]})
        return rows


def large_signal(scene: Scene, f_Hz: np.ndarray | None = None, outputs: list[str] | None = None) -> LargeSignalSweep:
    """Periodic steady states of ``drive.bias_V + drive.amplitude_V sin(2 pi f t)`` at each frequency."""
    f_Hz = frequency_grid(scene, scene.analysis.large_signal_points) if f_Hz is None else np.asarray(f_Hz, float)
    outputs = outputs or ["stretch", "current_A"]
    states = [periodic_steady_state(scene, float(f), outputs) for f in f_Hz]
    return LargeSignalSweep(f_Hz, states, scene.drive.amplitude_V, scene.drive.bias_V)
