"""The plan: which blocks a scene needs, at what fidelity, with which tolerances, and why.

Every decision is recorded with its reason so that ``print(plan)`` tells a user what the simulation will
skip or approximate. "Skip what a scene does not need" lives here: the electrode model and segment count,
inertia, the ledger quadratures, the Jacobian storage, the events that apply, and the per-state absolute
tolerances derived from accuracy targets (a current is a small difference of kilovolt nodes, so its target
sets the voltage tolerance; STACK-NOTES pitfalls 1-3).
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from . import fidelity as fid
from .analysis.quasistatic import QuasiStaticResult, solve_quasistatic
from .errors import SceneError
from .fidelity import DEFAULT_TARGET, FidelityWarning
from .scene import Scene
from .solve import Tolerances
from .system import NEWTON_HALF_BANDWIDTH, DeaSystem

# Jacobian storage (benchmarks/RESULTS.md, "Speed at equal error, second pass"). Dense is the exact Newton
# matrix, with the ledger rows' entries; band (tridiagonal, system.NEWTON_HALF_BANDWIDTH) drops the Maxwell
# row, the stretch column and the ledger rows' coupling, and scales linearly. Measured on vhb_sine and the
# reference scene without the ledger: band 1.0-1.3x faster than dense at 19-37 states, 1.2-1.7x at 67-69,
# 1.7-2.6x at 131-140, for the same errors. With the ledger, band lets the ledger's Newton iterates lag the
# charges and IDA can thrash (a Jacobian per step): vhb_sine at N = 64, rtol 1e-5, 1.3-2.1x the steps at a
# feed drop of 4e-4, 2.9x at 4e-5, 16x at 4e-6; vhb_step (N = 8, drop 0.14) 4.3x: dense up to
# DENSE_MAX_STATES there, band above (an n x n matrix is no option; the thrash is open there). A large-signal
# analysis's periodic steady state (analysis.frequency) iterates the period map to rtol: on band storage
# vhb_small_signal at 50 Hz missed analysis.periodic_tol in 200 periods (3.1e-6 > 1e-6; dense: 1e-6 in 185):
# dense there too.
DENSE_MAX_STATES = 130
BAND_MIN_STATES = 16  # below, dense costs nothing and is exact (a lumped film's stress-charge coupling too)
# below this feed drop (fraction of the drive voltage) the terminal current is the rate of the total charge
# (``Plan.tolerances``: as accurate as the link current up to here, measured)
CURRENT_DROP_RATE_OF_CHARGE = 1e-1
# IDA cannot be asked for more than this relative accuracy on a double-precision state
_RTOL_FLOOR = 1e-12


@dataclass
class Decision:
    """One fidelity decision: what, the choice, why, and (where the choice approximates) the estimated error
    relative to ``error_of`` (dynsim.fidelity), with the choice that meets the target (``meets``)."""

    what: str
    choice: str
    reason: str
    error: float | None = None
    error_of: str = ""
    meets: str = ""
    current_error: float | None = None  # a mechanical decision's current error, relative to the current's peak
    alternatives: dict | None = None  # a branch's estimates of each cheaper model: {"frozen": (stretch, current)}
    stretch_error: float | None = None  # an electrical decision's stretch error, relative to the swing


@dataclass
class Plan:
    segments: int
    lumped: bool
    inertia: bool
    ledger: bool
    storage: str
    events: dict[str, str]
    pull_in_stretch: float | None
    stretch_swing: float
    first_step: float = 0.0
    current_output: str = "link"  # how the terminal current is computed (``tolerances`` decides)
    source_energy: str = "power"  # the ledger's estimate of the source energy (``tolerances`` decides)
    decisions: list[Decision] = field(default_factory=list)

    fidelity: str = "scene"  # "scene": the scene's word (warned where it misses the target); "auto": the plan's
    target: float = DEFAULT_TARGET
    scene: Scene | None = None  # the scene the system is built from (relaxed branches removed under "auto")

    def __str__(self) -> str:
        lines = []
        for d in self.decisions:
            err = f"  [error {d.error:.2g} of {d.error_of}]" if d.error is not None else ""
            lines.append(f"{d.what:22s} {d.choice:28s} {d.reason}{err}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """The decisions as plain data (``dynsim plan --json``)."""
        return {"fidelity": self.fidelity, "target": self.target, "segments": self.segments, "lumped": self.lumped,
                "inertia": self.inertia, "ledger": self.ledger, "storage": self.storage, "events": self.events,
                "decisions": [dict(d.__dict__) for d in self.decisions]}

    def tolerances(self, scene: Scene, system: DeaSystem) -> Tolerances:
        """Per-state absolute tolerances from the accuracy targets (defaults relative to rtol)."""
        a = scene.analysis
        rtol = a.rtol
        mech = system.mech
        V_peak = system.waveform.peak_abs_V(a.t_end_s)
        if not math.isfinite(V_peak):  # every tolerance below scales with it
            d = scene.drive
            key, value = ("drive.function", d.function) if d.waveform == "function" else ("drive.waveform", d.waveform)
            raise SceneError(key, value, f"a drive whose voltage is finite: |v_s| = {V_peak} V within "
                                         f"analysis.t_end_s = {a.t_end_s:g} s")
        V_peak = max(V_peak, 1.0)
        atol_lam = a.atol_stretch or rtol * 0.1 * self.stretch_swing
        C_tot = system.C0 * system.N
        R_sq0, _ = system.sheet(system.lam0, system.lam0)
        R_line0, _ = system.line.line_resistance(R_sq0, 0.0, system.lam0)
        R_feed = system.port.R_s + system.line.share[0] * R_line0
        t_drive = _drive_time(scene)
        tau = max((system.port.R_s + R_line0) * C_tot, t_drive)
        I_scale = C_tot * V_peak / tau
        atol_i = a.atol_current_A or rtol * I_scale
        atol_v = min(a.atol_voltage_V or rtol * V_peak, atol_i * R_feed) if R_feed > 0 else (a.atol_voltage_V or rtol * V_peak)
        stiff = float(mech.elastic_stiffness(system.lam0)) + sum(mu for mu, _, _ in system.branches) * 4.0
        omega = max(math.sqrt(max(stiff, 1.0) / mech.inertia), 2 * math.pi / a.t_end_s)
        E_scale = 0.5 * C_tot * V_peak**2
        # The terminal current: the link current (v_s - v_1) / R_feed loses digits to cancellation when the feed
        # drop is a small fraction of the node voltage; the rate of the total charge, from IDA's interpolated
        # derivative, does not. Measured (benchmarks/RESULTS.md, "Speed at equal error, second pass"): at drops of
        # 2e-3 the rate is 30-230x the more accurate; at 0.009-0.11 (vhb_sine with the feed resistance varied,
        # rtol 1e-3 - 1e-6) 0.5-1.05x the link current's error, and cheaper to read (no line reductions); at
        # 0.22 up to 1.6x worse; and worse at a current limiter's knee (the limiter takes up the drop). A breakdown channel's current leaves the film itself: the charge's rate is not the
        # terminal's.
        drop = R_feed * C_tot / tau
        if drop < CURRENT_DROP_RATE_OF_CHARGE and system.port.I_lim is None and system.breakdown is None:
            self.current_output = "rate_of_charge"
            why = f"feed drop ~{drop:.2g} of the drive (< {CURRENT_DROP_RATE_OF_CHARGE:g}): no cancellation"
        else:
            self.current_output = "link"
            why = ("current limiter" if system.port.I_lim is not None else "breakdown channels"
                   if system.breakdown is not None else f"feed drop ~{drop:.2g} of the drive")
        current_why = why
        # IDA's weights are rtol |y| + atol with one scalar rtol. The stretch-like states are offsets from rest
        # (|y| small), so their atol governs them; the segment charges sit at kilovolts, and the current is their
        # small difference from the source (STACK-NOTES pitfall 2): rtol |u| would swamp the current target, so
        # IDA's rtol is lowered until it no longer does (atol_v / V_peak ~ rtol x the feed drop). The rate of
        # the total charge needs it too: it is IDA's interpolated derivative of the charges, whose error is
        # theirs over the step (measured: examples/quasi_static_ac.toml, a 0.1 Hz drive at a drop of 9e-5, with
        # IDA at the user's rtol 1e-6: a current error of 4.4e-4 of its peak, 440 rtol; vhb_sine at N = 512, 15
        # % fewer residual evaluations at equal error, at N = 64 none fewer: not kept).
        # Without the ledger IDA's rtol stops at 1e-3 rtol. The ledger reads the link current (v_s - v_1) /
        # (R_s + r_1) in its source power v_s i0 and its feed dissipation: stopped there, the charges' weight
        # (1e-3 rtol |u|) allowed a link-current error of 1e-3 rtol V / R_feed, 130 x the current target
        # (vhb_sine at 10 ohm, 1 ohm/sq), and the ledger closed only to 70 x rtol there (7e-5 at rtol 1e-6;
        # 2e-2 at rtol 1e-4 with the feed at 0 ohm). With the ledger IDA's rtol goes down to the current
        # target, bounded by double precision.
        floor = _RTOL_FLOOR if self.ledger else max(_RTOL_FLOOR, 1e-3 * rtol)
        rtol_ida = min(rtol, max(atol_v / V_peak, floor))
        rtol_why = ("IDA's rtol: voltage atol / peak voltage" + ("" if self.ledger else ", at least 1e-3 rtol")
                    if rtol_ida < rtol else "IDA at rtol")
        atol = np.empty(system.n)
        atol[system.iL] = atol_lam
        if system.iW is not None:
            atol[system.iW] = atol_lam * omega
        atol[system.sX] = atol_lam
        atol[system.sU] = atol_v
        atol[system.sQ] = 0.01 * rtol * E_scale
        self.decisions.append(Decision("tolerances", f"rtol {rtol:g} (IDA {rtol_ida:.3g})",
                                       f"{rtol_why}; atol: stretch {atol_lam:.3g}, voltage {atol_v:.3g} V "
                                       f"(current target {atol_i:.3g} A through {R_feed:.3g} ohm), "
                                       f"energy {0.01 * rtol * E_scale:.3g} J"))
        self.decisions.append(Decision("terminal current", "rate of total charge" if self.current_output ==
                                       "rate_of_charge" else "link current", current_why))
        # The ledger's source energy (docs/ledger.md): the quadrature of v_s i0 carries the port current's error,
        # which IDA holds to a derivative's accuracy (~ the voltage error over R_feed); by parts, [v_s Q] -
        # int Q dv_s, carries the charge's (~ C_tot x the voltage error) over each swing of the drive. By parts
        # is the accurate one where the feed's time constant is shorter than the drive's (measured: periods_1e4
        # 2.3e-4 -> 1.8e-7 at rtol 1e-6; benchmarks/reference.py 6.9 -> 0.015 rtol), v_s i0 where it is longer
        # (a line slower than its drive: 7.5 rtol by parts, 0.03 rtol as v_s i0)
        if system.source_by_parts and R_feed * C_tot < t_drive:
            self.source_energy = "by_parts"
            why = f"feed time constant {R_feed * C_tot:.3g} s < drive {t_drive:.3g} s: the charge carries the energy"
        else:
            self.source_energy = "power"
            why = ("the drive circuit's port" if system.circuit is not None else "the clearings remove charge"
                   if system.breakdown is not None else
                   f"feed time constant {R_feed * C_tot:.3g} s >= drive {t_drive:.3g} s: the current carries it")
        if self.ledger:
            self.decisions.append(Decision("source energy", "[v_s Q] - int Q dv_s" if self.source_energy ==
                                           "by_parts" else "int v_s i0 dt", why))
        # the first step must resolve the fastest electrical time constant: IDA's own estimate starts from
        # y' = 0 at rest and fails its error test repeatedly on a charging edge
        tau_fast = R_feed * system.C0 if R_feed > 0 else a.t_end_s
        self.first_step = min(1e-3 * tau_fast, 1e-6 * a.t_end_s)
        return Tolerances(rtol_ida, atol)


def _drive_time(scene: Scene) -> float:
    """The drive's time scale [s]: a sine's 1/(2 pi f), an edge's rise, else 1 % of the run."""
    d = scene.drive
    return {"sine": 1 / (2 * math.pi * d.frequency_Hz), "square": d.rise_s, "step": d.rise_s,
            "ramp": d.rise_s, "staircase": d.rise_s}.get(d.waveform, scene.analysis.t_end_s / 100.0)


FIDELITIES = ("scene", "auto")


def _fidelity_keys(scene: Scene) -> tuple[str, float]:
    """``analysis.fidelity`` and ``analysis.fidelity_target``: "scene" takes the scene's word and warns where it misses the target, "auto" applies the
    plan's choices."""
    a = scene.analysis
    mode = getattr(a, "fidelity", "scene")
    target = getattr(a, "fidelity_target", None) or DEFAULT_TARGET
    if mode not in FIDELITIES:
        raise SceneError("analysis.fidelity", mode, "'scene' (the scene's segments, inertia and ledger) or 'auto' "
                                                    "(the plan chooses them from the accuracy target)")
    if not (isinstance(target, (int, float)) and 0.0 < target < 1.0):
        raise SceneError("analysis.fidelity_target", target, "0 < target < 1 (relative model error)")
    return mode, float(target)


# points of the plan's relaxed curve: the estimates interpolate it (stretch to ~1e-5 at this density) and the
# instability is refined on it by root finding, so the plan need not pay for a plotted curve's 2000 points
PLAN_CURVE_POINTS = 400


def _quasistatic_view(scene: Scene) -> Scene:
    """``scene`` as a quasi-static analysis of the whole curve, without a copy or a re-validation (the plan
    runs at every Simulation: ``Scene.replace`` deep-copies and checks every key)."""
    import copy
    import dataclasses

    view = copy.copy(scene)  # shallow: the sections are shared, only the analysis is new
    view.analysis = dataclasses.replace(scene.analysis, kind="quasistatic", voltage_max_V=None,
                                        points=PLAN_CURVE_POINTS)
    return view


# the relaxed curves of the last mechanical parameters seen: a sweep over drive settings, or a Simulation built
# again for the same film, shares one (~1 ms each, brentq on the folds); the curve is read only
_CURVES: OrderedDict = OrderedDict()
_CURVES_KEPT = 32


def _relaxed_curve(scene: Scene, mech) -> QuasiStaticResult:
    """:func:`solve_quasistatic` of ``scene``'s relaxed film, cached per mechanical parameters: the curve
    depends on :class:`~dynsim.mechanics.Mechanics` (which holds everything it reads of the device, elastomer,
    electrodes, load and membrane), the clamp stretch of the blocking stress and the memory limit, not on the
    drive, the line or the viscous branches (relaxed: they carry no stress). Its arrays are made read-only."""
    import dataclasses

    params = tuple(v.name if f.name == "mode" else v for f in dataclasses.fields(mech) for v in (getattr(mech, f.name),))
    ld = scene.load
    key = (params, ld.kind, ld.stretch if ld.kind == "clamp" else None, scene.analysis.memory_limit_bytes)
    qs = _CURVES.get(key)
    if qs is None:
        qs = solve_quasistatic(_quasistatic_view(scene))
        for v in vars(qs).values():
            if isinstance(v, np.ndarray):
                v.setflags(write=False)
        _CURVES[key] = qs
        if len(_CURVES) > _CURVES_KEPT:
            _CURVES.popitem(last=False)
    else:
        _CURVES.move_to_end(key)
    return qs


def _edge_rise(scene: Scene) -> float | None:
    """The rise [s] of a drive made of linear edges (step, ramp, square, staircase; a pwl's shortest piece),
    whose corners set the line's error; None for a smooth drive (its band does)."""
    d = scene.drive
    if d.waveform in ("step", "ramp", "staircase"):
        return d.rise_s
    if d.waveform == "square":
        return min(d.rise_s, 0.25 / d.frequency_Hz)
    if d.waveform == "pwl" and len(d.times_s) > 1:
        dt = np.diff(np.asarray(d.times_s, float))
        return float(np.min(dt[dt > 0])) if np.any(dt > 0) else None
    return None


def _drive_band(scene: Scene, tau_feed: float) -> tuple[float, str, list[float]]:
    """(omega_hi [rad/s], why, the stretch's angular frequencies): the drive's highest significant frequency
    for the line, and the frequencies at which the stretch (which follows v^2) is driven."""
    d, t_end = scene.drive, scene.analysis.t_end_s
    w = d.waveform
    if w == "sine":
        om = 2 * math.pi * d.frequency_Hz
        return om, f"the sine at {d.frequency_Hz:g} Hz", [om, 2 * om]
    if w in ("step", "ramp", "square", "staircase"):
        om = 1.0 / d.rise_s
        base = [2 * math.pi * d.frequency_Hz] if w == "square" else []
        return om, f"edges of {d.rise_s:g} s (1/rise)", base
    if w == "pwl":
        dt = float(np.min(np.diff(d.times_s))) if len(d.times_s) > 1 else t_end
        return 1.0 / dt, f"the shortest pwl piece, {dt:g} s", []
    if w == "dc":
        return 1.0 / max(tau_feed, 1e-300), f"charging through the feed, tau {tau_feed:.3g} s", []
    return 100.0 / t_end, "a user function: assumed 100 / t_end", []


# waveforms whose voltage is piecewise linear in time between their breakpoints
_PIECEWISE_LINEAR = ("step", "ramp", "square", "staircase", "pwl")


def _qs_input(scene: Scene, waveform, qs, mech, tau_feed: float) -> dict:
    """The quasi-static stretch history ``x_qs(t) = x_eq(v_s(t))`` the inertia estimate drives the linear film
    with (:func:`dynsim.fidelity.corner_response`), and the current scales its error is measured against.

    Piecewise-linear drives (edges, pwl): ``x_qs`` at every corner, linear in between (the secant: the
    edge's stretch change over its rise), so the rate jumps at the corners carry the edge's whole spectrum.
    Smooth drives (sine, function, dc): one corner at t = 0 (the rate ``dx_eq/dv v_s'(0)`` the start lacks),
    the sine's harmonics (``steady``), a user function's sampled second and third derivatives of ``x_qs``.
    The current: ``I_peak`` the quasi-static charge's largest rate ``d(C(x_qs) v_s)/dt``, an edge's limited
    by the feed's charging time."""
    d, t_end = scene.drive, scene.analysis.t_end_s
    w = d.waveform
    V_max = max(waveform.peak_abs_V(t_end), 1e-30)
    lam_pk = float(_qs_stretch(qs, V_max))
    h = 1e-6 * lam_pk
    dC = float(mech.capacitance(lam_pk + h) - mech.capacitance(lam_pk - h)) / (2 * h)

    def x_eq(V):
        return _qs_stretch(qs, np.asarray(V, float))

    def charge(V):
        return mech.capacitance(x_eq(V)) * np.asarray(V, float)

    out = {"x0": float(x_eq(waveform(0.0))), "steady": [], "curvature": 0.0, "jerk": 0.0, "V_max": V_max,
           "dC_dlam": dC, "dV_charge": V_max}
    if w in _PIECEWISE_LINEAR:
        # on each piece v is linear (slope s): x_qs' = x_eq'(v) s, x_qs'' = x_eq''(v) s^2, taken constant on the
        # piece (the rates at its ends exact): x_qs piecewise quadratic, its rate and curvature jump at corners
        t_last = _corner_horizon(d, t_end)
        tb = np.array([0.0] + waveform.breakpoints(t_last)[:fid.MAX_CORNERS] + [t_last])
        Vb = np.array([waveform(t) for t in tb])
        dt = np.diff(tb)
        slopes = np.diff(Vb) / dt
        r_start, r_end = _qs_slope(qs, Vb[:-1]) * slopes, _qs_slope(qs, Vb[1:]) * slopes
        acc = (r_end - r_start) / dt
        out.update(V_of=lambda t: np.interp(t, tb, Vb),
                   dV_of=lambda t: np.abs(slopes[np.clip(np.searchsorted(tb, t, side="right") - 1, 0, len(dt) - 1)]),
                   corners=tb[:-1], rate_jumps=r_start - np.concatenate([[0.0], r_end[:-1]]),
                   accel_jumps=np.diff(np.concatenate([[0.0], acc])), lag=True,
                   dV_max=float(np.max(np.abs(slopes))), dV_charge=float(np.max(np.abs(np.diff(Vb)))),
                   I_peak=float(np.max(np.abs(np.diff(charge(Vb))) / np.maximum(dt, tau_feed))),
                   why=f"{len(tb) - 1} linear pieces (edges of {d.rise_s:g} s)" if w != "pwl" else
                   f"{len(tb) - 1} pwl pieces")
        return out
    # smooth: the rate at t = 0 from the equilibrium curve's slope (central, symmetric in |v|: 0 at v = 0)
    V0, dV0 = waveform(0.0), waveform.rate(0.0)
    dV = 1e-4 * V_max
    slope = float(_qs_slope(qs, V0))
    dV2 = 1e-2 * V_max  # the curvature across curve points
    curv = float(_qs_slope(qs, V0 + dV2) - _qs_slope(qs, V0 - dV2)) / (2 * dV2)
    h = 1e-4 * max(t_end, 1e-300)
    ddV0 = (waveform.rate(h) - dV0) / h if w == "function" else 0.0  # a sine's v'' vanishes at t = 0
    out.update(corners=np.array([0.0]), rate_jumps=np.array([slope * dV0]), lag=False,
               accel_jumps=np.array([curv * dV0**2 + slope * ddV0]))
    if w == "sine":
        om = 2 * math.pi * d.frequency_Hz
        T = 2 * math.pi / om
        ts = np.linspace(0.0, T, 513)[:-1]
        Vs = d.bias_V + d.amplitude_V * np.sin(om * ts)  # Waveform's sine, vectorised
        spec = np.abs(np.fft.rfft(x_eq(Vs))) * 2 / len(ts)
        q = charge(Vs)
        I = (np.roll(q, -1) - np.roll(q, 1)) / (2 * T / len(ts))  # periodic central difference
        out.update(V_of=lambda t: d.bias_V + d.amplitude_V * np.sin(om * t),
                   dV_of=lambda t: np.abs(d.amplitude_V * om * np.cos(om * t)),
                   steady=[(k * om, float(spec[k])) for k in range(1, 7)], dV_max=abs(d.amplitude_V) * om,
                   dV_charge=abs(d.amplitude_V),
                   I_peak=float(np.max(np.abs(I))), why="the sine's harmonics and its start")
    elif w == "function":
        ts = np.linspace(0.0, t_end, 4097)
        Vs = np.array([waveform(t) for t in ts])
        d1 = np.gradient(x_eq(Vs), ts)
        d2 = np.gradient(d1, ts)
        dVs = np.abs(np.gradient(Vs, ts))
        out.update(V_of=lambda t: np.interp(t, ts, Vs), dV_of=lambda t: np.interp(t, ts, dVs),
                   curvature=float(np.max(np.abs(d2))), jerk=float(np.max(np.abs(np.gradient(d2, ts)))),
                   dV_max=float(np.max(np.abs(np.gradient(Vs, ts)))),
                   I_peak=float(np.max(np.abs(np.gradient(charge(Vs), ts)))), why="the function's curvature")
    else:  # dc: the charging alone
        out.update(V_of=lambda t: np.full(np.shape(t), V0), dV_of=lambda t: np.zeros(np.shape(t)),
                   dV_max=V_max / max(tau_feed, 1e-300), I_peak=float(charge(V_max)) / max(tau_feed, 1e-300),
                   why="the switch-on")
    return out


def _qs_stretch(qs, V):
    """Relaxed equilibrium stretch at |V| on the stable branch (vectorised), interpolated in ``V**2``: the
    stretch is a smooth function of the Maxwell stress ``e(lam) V**2`` (MODEL.md section 4), so its slope
    vanishes at ``V = 0`` as it should (linear in ``V`` the first curve point, hundreds of volts up, would
    give the start a rate it does not have)."""
    stable_end = np.argmax(~qs.stable) if not qs.stable.all() else len(qs.stretch)
    n = max(stable_end, 2)
    return np.interp(np.square(V), np.square(qs.voltage_V[:n]), qs.stretch[:n])


def make_plan(scene: Scene) -> Plan:
    """Decide the fidelity of a transient run of ``scene``, with an estimated error for each approximation
    (:mod:`dynsim.fidelity`). ``analysis.fidelity = "scene"`` (default) keeps the scene's segments, inertia and
    ledger and warns (:class:`~dynsim.fidelity.FidelityWarning`) where they miss the target; ``"auto"``
    applies the plan's choices (the scene's own values are then overridden)."""
    from . import constitutive as con
    from .blocks.drive import Waveform
    from .blocks.electrode import LineGeometry, SheetResistance
    from .mechanics import Mechanics

    a, mb = scene.analysis, scene.membrane
    fidelity, target = _fidelity_keys(scene)
    auto = fidelity == "auto"
    check = a.kind == "transient"  # only a transient's fidelity is planned here (frequency analyses: their own)
    if scene.drive_circuit() is not None:
        # the estimates read the drive's band from [drive]; a drive circuit's pulses are not estimated yet:
        # the scene's segments, inertia and ledger stand, without warnings
        check = auto = False
        fidelity = "scene (a drive circuit: its switching band is not estimated)"
    decisions = [Decision("fidelity", fidelity, "analysis.fidelity: " + (
        "the plan chooses segments, inertia, ledger and branches" if auto else "the scene's own choices") +
        f"; target: current {target:g} of its amplitude, stretch {fid.STRETCH_SHARE * target:g} of its swing")]
    prescribed = scene.load.kind != "force"
    mech = Mechanics.from_scene(scene)
    waveform = Waveform(scene.drive)

    qs = _relaxed_curve(scene, mech)
    pull_in = qs.emi.stretch if qs.emi is not None else None
    lam0 = (scene.load.stretch if scene.load.kind == "clamp" else float(scene.load.stretches[0])) if prescribed \
        else qs.rest_stretch
    swing = _swing(scene, qs, mech, waveform, prescribed)
    stretch_target = fid.STRETCH_SHARE * target * swing

    # -- electrode line (MODEL.md section 6) -----------------------------------------------------------------
    lumped = a.electrode_model == "lumped"
    N = 1 if lumped else a.segments
    sheet = SheetResistance.from_scene(scene.electrodes, mech.mode, lam0)
    R_line = LineGeometry(1, False, mech.L0, mech.W0, mech.n, mech.mode).line_resistance(sheet.R_sq0, 0.0, lam0)[0]
    C_tot = float(mech.capacitance(lam0))
    R_s = scene.drive.series_resistance_ohm
    tau_feed = (R_s + R_line / 3.0) * C_tot
    omega_hi, band_why, stretch_omegas = _drive_band(scene, tau_feed)
    src = _qs_input(scene, waveform, qs, mech, tau_feed)
    # the stretch follows the film's charge: a relative charge error of the line, times the charge's swing
    # (an edge's step, a sine's amplitude) and d lam/dV, is its stretch error (twice that at an edge on an
    # inertial film, which overshoots a sudden change of its stress). d lam/dV: the relaxed curve's
    # steepest, at most that of the swing (2 swing / V at the peak: the swing holds the unrelaxed cap a
    # fast edge sees)
    if prescribed:
        stretch_gain = 0.0
    else:
        slope_max = float(np.max(np.abs(_qs_slope(qs, np.linspace(0.0, src["V_max"], 65)))))
        slope = min(slope_max, 2.0 * swing / src["V_max"])
        overshoot = 2.0 if (mb.inertia or auto) and _edge_rise(scene) is not None else 1.0
        stretch_gain = src["dV_charge"] * slope * overshoot
        # the film's resonance, roughly (springs at rest, branches as springs): it filters a short charge error
        w_film = math.sqrt(max(float(mech.elastic_stiffness(lam0) - mech.load_stiffness(lam0)) + sum(
            float(con.nominal_stiffness(mech.mode, 1.0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2
            for b in scene.elastomer.branches), 1e-30) / mech.inertia)
    if sheet.R_sq0 == 0.0:
        # ideal electrodes: every segment sits at the tab voltage, one segment is the exact model
        N, lumped = 1, False
        decisions.append(Decision("electrode line", "1 segment", "ideal electrodes (sheet resistance 0)", 0.0,
                                  "current"))
    else:
        # edges: the corners' current in the time domain (first order in 1/N); a sine: its band (second order)
        rise = _edge_rise(scene)
        # a source that jumps at t = 0 from rest is an edge too: the charge the film takes through the line
        # sets the ringing it starts with (an undamped film keeps it)
        jump_V = abs(waveform(0.0)) if scene.initial.kind == "rest" else 0.0

        def line_stretch(N, lumped):
            """The line's stretch error, of the swing: the drive's band or edges, and the switch-on jump."""
            if stretch_gain == 0.0:
                return 0.0
            q = (fid.line_current_error(omega_hi, R_line, C_tot, R_s, N, lumped) if rise is None else
                 fid.edge_charge_error(R_line, C_tot, R_s, N, lumped, rise))
            e = stretch_gain * q
            if jump_V > 0.0:
                e += jump_V * slope * fid.switch_on_charge_error(R_line, C_tot, R_s, N, lumped, tau_feed,
                                                                 w_film if (mb.inertia or auto) else None)
            return e / swing

        # the stretch error moves the current too (C(lam) v), ringing at the resonance on an inertial film
        w_line = 0.0 if prescribed else w_film if (mb.inertia or auto) else max(stretch_omegas
                                                                                 + [2 * math.pi / a.t_end_s])

        def line_ratio(N, lumped):
            e = line_stretch(N, lumped) * swing
            cur = fid.stretch_current_error(e, w_line * e, src["dC_dlam"], src["V_max"], src["dV_max"],
                                            src["I_peak"]) if not prescribed else 0.0
            return max(e / stretch_target, cur / target)

        N_ok, lumped_ok, err_ok = fid.choose_line(omega_hi, R_line, C_tot, R_s, target, rise, line_ratio)
        meets = "lumped R/3" if lumped_ok else f"{N_ok} segments"
        rc = (f"RC {R_line * C_tot:.3g} s at {band_why} (w RC = {omega_hi * R_line * C_tot:.3g})" if rise is None
              else f"RC {R_line * C_tot:.3g} s at linear edges of {rise:.3g} s (the corners' current, time domain)")
        if auto:
            N, lumped = N_ok, lumped_ok
            st = line_stretch(N, lumped)
            decisions.append(Decision("electrode line", meets, f"the cheapest line within the target: {rc}; "
                                      f"stretch {st:.2g} of the swing", err_ok, "current", meets, stretch_error=st))
        else:
            err = (fid.line_current_error(omega_hi, R_line, C_tot, R_s, N, lumped) if rise is None else
                   fid.edge_current_error(R_line, C_tot, R_s, N, lumped, rise))
            choice = "lumped R/3" if lumped else f"{N} midpoint segments"
            st = line_stretch(N, lumped)
            decisions.append(Decision("electrode line", choice, f"scene analysis.segments; {rc}; stretch {st:.2g} "
                                      "of the swing", err, "current", meets, stretch_error=st))
            if check and (err > target or st > fid.STRETCH_SHARE * target):
                warnings.warn(FidelityWarning(
                    f"analysis.segments = {a.segments}{' (lumped)' if lumped else ''}: the electrode line's current "
                    f"is {err:.2g} off the exact line at {band_why if rise is None else f'edges of {rise:g} s'} "
                    f"(the stretch {st:.2g} of its swing), above the target {target:g} "
                    f"({fid.STRETCH_SHARE * target:g} for the stretch); "
                    f"{meets} meet it (error {err_ok:.2g})"), stacklevel=2)
        if check and scene.initial.kind == "rest" and waveform(0.0) != 0.0:
            # a source that jumps at t = 0 charges the line through its first link: the spike's peak is
            # first order in 1/N (the exact line takes V/R_s at once)
            r1 = R_line / 3.0 if lumped else R_line / (2 * N)
            spike = r1 / (R_s + r1)
            decisions.append(Decision("switch-on spike", f"{abs(waveform(0.0)):.3g} V at t = 0",
                                      f"charging peak through the first link {r1:.3g} ohm (first order in 1/N, "
                                      f"lasts ~RC/N^2; not sized to the target)", spike, "peak current"))

    # -- inertia (MODEL.md section 4) -------------------------------------------------------------------------
    inertia = mb.inertia and not prescribed
    if prescribed:
        decisions.append(Decision("inertia", "off", "prescribed stretch"))
    else:
        branches = [(float(con.nominal_stiffness(mech.mode, 1.0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2,
                     b.relaxation_time_s) for b in scene.elastomer.branches]
        # the film's stiffness at its operating point: the stretch at the start voltage, softened by the
        # Maxwell stress there (d s_e/d lam = e'(lam) v^2)
        V_op = abs(waveform(0.0))
        lam_op = float(_qs_stretch(qs, V_op))
        k_eq = float(mech.elastic_stiffness(lam_op) - mech.load_stiffness(lam_op)
                     - mech.maxwell_coefficient_slope(lam_op) * V_op**2)
        k_eq = max(k_eq, 1e-3 * float(mech.elastic_stiffness(lam_op)))  # near the fold: not below 0
        # an undamped ringing follows the stiffness adiabatically (amplitude ~ w^-1/2): the softest point of
        # the drive's range scales it up
        Vs = np.linspace(0.0, waveform.peak_abs_V(a.t_end_s), 64)
        lams = _qs_stretch(qs, Vs)
        k_range = mech.elastic_stiffness(lams) - mech.load_stiffness(lams) - mech.maxwell_coefficient_slope(lams) * Vs**2
        k_soft = max(float(np.min(k_range)), 1e-3 * k_eq)
        adiabatic = (k_eq / min(k_soft, k_eq)) ** 0.25
        m = mech.inertia
        # the branches at the resonance: springs where w tau >> 1, dashpots near w tau ~ 1
        w0 = math.sqrt(max(k_eq + sum(kb for kb, _ in branches), 1e-30) / m)
        k_dyn = k_eq + sum(kb * (w0 * tau) ** 2 / (1 + (w0 * tau) ** 2) for kb, tau in branches)
        c_dyn = mb.damping_Pa_s + sum(kb * tau / (1 + (w0 * tau) ** 2) for kb, tau in branches)
        ini = scene.initial
        x_start = (ini.stretch if ini.kind == "state" and ini.stretch is not None else
                   float(_qs_stretch(qs, ini.voltage_V if ini.voltage_V is not None else waveform(0.0)))
                   if ini.kind == "biased_equilibrium" else lam0)
        rate_start = (ini.stretch_rate_per_s or 0.0) if ini.kind == "state" else 0.0
        # the stretch follows the film's charge, which lags the source by the feed: its spectrum at the
        # resonance is the source's times |1/(1 + j w0 tau_feed)|
        feed = 1.0 / math.sqrt(1.0 + (w0 * tau_feed) ** 2)
        jump = (src["x0"] - x_start) * feed
        dr = src["rate_jumps"].copy()
        dr[0] -= rate_start
        t_r, e_r, de_r = fid.corner_response(m, c_dyn, k_dyn, jump * adiabatic, src["corners"],
                                             dr * feed * adiabatic, a.t_end_s, src["accel_jumps"] * feed * adiabatic,
                                             src["lag"])
        # the quasi-static lag ~ m x_qs'' / k is largest where the film is softest
        k_lag = k_dyn - k_eq + k_soft
        e_st, de_st = fid.steady_response(m, c_dyn, k_lag, src["steady"])
        e_qs, de_qs = (m / k_lag) * src["curvature"], (m / k_lag) * src["jerk"]  # |G| <= m w^2 / k below w0
        err_abs = float(np.max(e_r)) + e_st + e_qs
        f0 = fid.resonance_Hz(m, k_dyn)
        err = err_abs / swing
        # the current's error where it happens: the ringing's rate times the voltage at that time
        V_t, dV_t = src["V_of"](t_r), src["dV_of"](t_r)
        cur = float(np.max(np.abs(src["dC_dlam"]) * (dV_t * (e_r + e_st + e_qs)
                                                     + np.abs(V_t) * (de_r + de_st + de_qs))))
        # relative to the full film's peak current, which holds the ringing's own current (at most 1)
        cur /= max(src["I_peak"], cur, 1e-300)
        zeta = c_dyn / (2 * math.sqrt(k_dyn * m))
        why = (f"resonance {f0:.3g} Hz, damping ratio {zeta:.2g} (damping and branches at the resonance); "
               f"{src['why']}; current {cur:.2g} of its peak")
        need = err_abs > stretch_target or cur > target
        if auto:
            inertia = need
            decisions.append(Decision("inertia", "on" if inertia else "off",
                                      why + ("; quasi-static misses the target" if need else
                                             "; quasi-static within the target"), 0.0 if need else err, "stretch swing",
                                      "on" if need else "off", 0.0 if need else cur))
        else:
            decisions.append(Decision("inertia", "on" if inertia else "off", "scene membrane.inertia; " + why,
                                      0.0 if inertia else err, "stretch swing", "on" if need else "off",
                                      0.0 if inertia else cur))
            if check and not inertia and need:
                warnings.warn(FidelityWarning(
                    f"membrane.inertia = false: the quasi-static film is {err:.2g} of the stretch swing and {cur:.2g} "
                    f"of the current's peak off the inertial one ({why}), above the target "
                    f"{fid.STRETCH_SHARE * target:g} (stretch), {target:g} (current); inertia = true meets it"),
                    stacklevel=2)

        # the line's stretch error moves the charge C(lam) v too: on an inertial film it rings at w0
        line = next((d for d in decisions if d.what == "electrode line"), None)
        if line is not None and line.stretch_error:
            e_line = line.stretch_error * swing
            w_line = w0 if inertia else max(stretch_omegas + [2 * math.pi / a.t_end_s])
            line.current_error = fid.stretch_current_error(e_line, w_line * e_line, src["dC_dlam"], src["V_max"],
                                                           src["dV_max"], src["I_peak"])
            line.reason += f" (current {line.current_error:.2g} of its peak through the stretch)"

    # -- viscous branches (MODEL.md section 3) ---------------------------------------------------------------
    relaxed_idx = []
    if not prescribed and scene.elastomer.branches:
        k_film = max(k_eq, 1e-30)
        window = min(20 * tau_feed, 0.01 * a.t_end_s)  # the switch-on charging the errors are measured after
        # a relaxed branch must follow the fastest motion the run keeps: the drive's stretch harmonics, or the
        # film's ringing where inertia stays (the branch is its damper there)
        om_mech = max(stretch_omegas + [2 * math.pi / a.t_end_s]) if stretch_omegas else omega_hi
        if inertia:
            om_mech = max(om_mech, w0)
        for i, (b, (kb, tau)) in enumerate(zip(scene.elastomer.branches, branches)):
            e_frozen = fid.frozen_branch_error(kb, k_film, tau, a.t_end_s, swing)
            e_relaxed = fid.relaxed_branch_error(kb, k_film, tau, om_mech, swing)
            # their current errors: the frozen branch's creep at its rate (at most k_b/k swing/tau), the relaxed
            # branch's lag at the motion's frequency
            cur_of = (src["dC_dlam"], src["V_max"], src["dV_max"], src["I_peak"])
            c_frozen = fid.stretch_current_error(e_frozen, kb / k_film * swing * min(1.0 / tau, om_mech), *cur_of)
            # a relaxed branch also misses the stiffening k_b/(k + k_b) of the film's response to each rate jump
            # of x_qs, for ~tau: after the switch-on window (20 feed times) for the start, at once for a later
            # corner
            e_tr, de_tr = fid.relaxed_branch_transient(kb, k_film, tau, src["rate_jumps"], window, swing)
            c_relaxed = fid.stretch_current_error(e_relaxed + e_tr, e_relaxed * om_mech + de_tr, *cur_of)
            e_relaxed += e_tr
            ok_frozen = e_frozen <= stretch_target and c_frozen <= target
            ok_relaxed = e_relaxed <= stretch_target and c_relaxed <= target
            what = f"branch {i} (tau {tau:.3g} s)"
            alt = (f"frozen {e_frozen / swing:.2g} (current {c_frozen:.2g}), relaxed {e_relaxed / swing:.2g} "
                   f"(current {c_relaxed:.2g}) of the swing")
            best = "relaxed" if ok_relaxed else "frozen" if ok_frozen else "dynamic"
            options = {"frozen": (e_frozen / swing, c_frozen), "relaxed": (e_relaxed / swing, c_relaxed)}
            if auto and best == "relaxed":
                relaxed_idx.append(i)
                decisions.append(Decision(what, "relaxed (removed)", f"far faster than the drive: {alt}",
                                          e_relaxed / swing, "stretch swing", "relaxed", c_relaxed, options))
            elif auto and best == "frozen":
                # a frozen branch costs IDA nothing (its rate is ~0): it stays a state, exactly
                decisions.append(Decision(what, "dynamic (frozen would do)", f"far slower than the run: {alt}; "
                                          "a frozen branch saves no steps", 0.0, "stretch swing", "frozen", 0.0,
                                          options))
            else:
                decisions.append(Decision(what, "dynamic", alt + ("" if auto else "; scene elastomer.branches"), 0.0,
                                          "stretch swing", best, 0.0, options))

    if scene.drive.series_resistance_ohm == 0.0 and scene.electrodes.sheet_resistance_ohm_per_sq == 0.0:
        if a.kind in ("small_signal", "large_signal", "blocking"):
            raise SceneError("drive.series_resistance_ohm", 0.0,
                             f"> 0 for analysis.kind = '{a.kind}' on ideal electrodes: the linear model of an ideal "
                             "voltage source is not implemented (transients support it)")
        quasi_static = not inertia and mb.damping_Pa_s == 0.0
        decisions.append(Decision("drive", "ideal source: charge algebraic",
                                  "series resistance 0 on ideal electrodes: the charge follows C(lam) v_s(t)"
                                  + ("; with the quasi-static film, the stretch too (the equilibrium curve in time)"
                                     if quasi_static else "")))
    ledger = a.ledger and not auto
    decisions.append(Decision("energy ledger", "on" if ledger else "off",
                              "scene analysis.ledger" if not auto else
                              "not needed by the outputs (analysis.fidelity = 'scene' keeps analysis.ledger)"))
    # the ledger: six terms and Q_dvs (or D_breakdown)
    n_states = N + len(scene.elastomer.branches) - len(relaxed_idx) + 2 + (7 if ledger else 0)
    if a.linear_solver != "auto":
        storage, why = a.linear_solver, "scene analysis.linear_solver"
    elif n_states <= BAND_MIN_STATES:
        storage, why = "dense", f"{n_states} states <= {BAND_MIN_STATES}: the exact Newton matrix costs nothing"
    elif a.kind != "transient" and n_states <= DENSE_MAX_STATES:
        storage, why = "dense", (f"{n_states} states <= {DENSE_MAX_STATES}: a period map's fixed point is sought to "
                                 "rtol, the exact Newton matrix keeps its iterates smooth")
    elif ledger and n_states <= DENSE_MAX_STATES:
        storage, why = "dense", (f"{n_states} states <= {DENSE_MAX_STATES} with the ledger: its Newton entries "
                                 "(dense only) keep its iterates in step with the charges")
    else:
        storage, why = "band", (f"{n_states} states: half-bandwidth {NEWTON_HALF_BANDWIDTH} (the line, stretch and "
                                "rate), off-band coupling dropped")
    decisions.append(Decision("Jacobian", storage, why))
    decisions.append(_bdf_order(a.max_order))

    events = {"pull_in": scene.events.pull_in, "gent_lock": scene.events.gent_lock,
              "percolation_loss": scene.events.percolation_loss}
    if pull_in is None:
        decisions.append(Decision("pull-in event", "not watched", "the relaxed curve has no instability"))
    else:
        decisions.append(Decision("pull-in event", events["pull_in"], f"quasi-static EMI at stretch {pull_in:.4f}"))
    decisions.append(Decision("stretch swing", f"{swing:.3g}",
                              "relaxed equilibrium at the peak drive voltage, at most 3 x the unrelaxed response"))
    built = scene
    if relaxed_idx:
        built = _without_branches(scene, relaxed_idx)
    if scene.drive_circuit() is not None:  # the estimates above read [drive], which the circuit replaces
        for d in decisions:
            if d.what in ("electrode line", "inertia", "stretch swing") or d.what.startswith("branch "):
                d.reason = "the scene's value (not estimated: the estimate reads [drive], which a drive circuit replaces)"
                d.error, d.meets = None, ""
    return Plan(N, lumped, inertia, ledger, storage, events, pull_in, swing, decisions=decisions,
                fidelity=fidelity, target=target, scene=built)


def _bdf_order(max_order: int) -> Decision:
    """The integrator's order: the scene's ``analysis.max_order``, warned at 1. Backward Euler's global error
    does not follow rtol: IDA holds each step's local error to the tolerance and BDF1 takes steps of
    ``h ~ rtol**1/2``, so the error the steps add up grows as ``rtol**-1/2`` relative to rtol, in the states and
    in the ledger alike (measured in docs/ledger.md, "BDF order 1"; tests/test_properties.py)."""
    if max_order >= 2:
        return Decision("BDF order", f"up to {max_order}", "scene analysis.max_order")
    why = ("backward Euler: the states' global error grows as rtol**-1/2 relative to rtol, and the ledger's "
           "residual with it (a damped 1 kHz sine: stretch 20, 69, 220 rtol off, ledger 31, 107, 340 rtol at "
           "rtol 1e-4, 1e-5, 1e-6, in 10-22 x the steps of order 2); orders 2-5 hold them to a few rtol")
    warnings.warn(FidelityWarning(f"analysis.max_order = 1 (valid 1-5): {why}"), stacklevel=3)
    return Decision("BDF order", "1", "scene analysis.max_order; " + why, meets="analysis.max_order >= 2")


def _without_branches(scene: Scene, drop: list[int]) -> Scene:
    """``scene`` without the Maxwell branches ``drop`` (relaxed: they carry no stress) and their start values:
    a shallow copy with new elastomer and initial sections (the others are shared, not deep-copied)."""
    import copy
    import dataclasses

    s = copy.copy(scene)
    s.elastomer = dataclasses.replace(scene.elastomer, branches=[b for i, b in enumerate(scene.elastomer.branches)
                                                                 if i not in drop])
    if scene.initial.viscous_stretches:
        s.initial = dataclasses.replace(scene.initial, viscous_stretches=[
            x for i, x in enumerate(scene.initial.viscous_stretches) if i not in drop])
    return s


def _corner_horizon(d, t_end: float) -> float:
    """The time [s] up to which the inertia estimate follows a drive's corners: the run, or a square wave's
    first ``MAX_CORNERS / 4`` periods (its ringing builds up within the film's decay time; a run of 1e9
    periods is refused later, by its memory)."""
    if d.waveform == "square":
        return min(t_end, d.start_s + (fid.MAX_CORNERS // 4) / d.frequency_Hz)
    return t_end


def _qs_slope(qs, V):
    """``d lam / dV`` [1/V] of the relaxed equilibrium curve at ``V`` (vectorised): ``2 V`` times its chord
    slope in ``V**2`` (the interpolation of :func:`_qs_stretch`), 0 at ``V = 0``."""
    stable_end = np.argmax(~qs.stable) if not qs.stable.all() else len(qs.stretch)
    n = max(stable_end, 2)
    u, x = np.square(qs.voltage_V[:n]), qs.stretch[:n]
    i = np.clip(np.searchsorted(u, np.square(V), side="right") - 1, 0, n - 2)
    du = np.maximum(u[i + 1] - u[i], 1e-300)
    return 2.0 * np.asarray(V, float) * (x[i + 1] - x[i]) / du


def _swing(scene: Scene, qs, mech, waveform, prescribed: bool) -> float:
    """Stretch swing estimate: the relaxed equilibrium at the peak drive voltage, at most 3 x the unrelaxed
    response (room for dynamic overshoot), or the start's distance from rest."""
    from . import constitutive as con

    a = scene.analysis
    if prescribed:
        lams = [scene.load.stretch] if scene.load.kind == "clamp" else list(scene.load.stretches)
        return max(max(lams) - min(lams), 1e-3 * max(lams))
    V_peak = waveform.peak_abs_V(a.t_end_s)
    lam_peak = float(_qs_stretch(qs, V_peak))
    relaxed = abs(lam_peak - qs.rest_stretch)
    lam0 = qs.rest_stretch
    k_inst = float(mech.elastic_stiffness(lam0) - mech.load_stiffness(lam0)) + sum(
        float(con.nominal_stiffness(mech.mode, 1.0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2
        for b in scene.elastomer.branches)
    instantaneous = mech.maxwell_coefficient(lam0) * V_peak**2 / max(k_inst, 1e-30)
    swing = max(min(relaxed, 3.0 * instantaneous), 1e-4 * lam0)
    ini = scene.initial
    if ini.kind == "state" and ini.stretch is not None:
        swing = max(swing, abs(ini.stretch - lam0))
    elif ini.kind == "biased_equilibrium":
        V0 = abs(waveform(0.0) if ini.voltage_V is None else ini.voltage_V)
        swing = max(swing, abs(float(_qs_stretch(qs, V0)) - lam0))
    return swing


def planned_system(scene: Scene, ledger: bool = False) -> DeaSystem:
    """The DAE of ``scene`` at the fidelity its plan chooses (segments, electrode model, inertia, branches)."""
    p = make_plan(scene)
    return DeaSystem(p.scene, p.segments, p.lumped, p.inertia, ledger=ledger)


def with_fidelity(scene: Scene, fidelity: str) -> Scene:
    """A copy of ``scene`` with ``analysis.fidelity`` set."""
    return scene.replace(analysis={"fidelity": fidelity})


# the finest line a comparison's reference uses (its cost grows with N)
REFERENCE_MAX_SEGMENTS = 128


def stated_errors(plan: Plan) -> tuple[float, float]:
    """(stretch [of the plan's swing], current [of its peak]): the plan's estimated errors summed over its
    approximating decisions (the bound on their sum)."""
    stretch = sum(d.error or 0.0 for d in plan.decisions if d.error_of == "stretch swing") + sum(
        d.stretch_error or 0.0 for d in plan.decisions)
    current = sum(d.current_error or 0.0 for d in plan.decisions) + sum(
        d.error or 0.0 for d in plan.decisions if d.error_of == "current")
    return stretch, current


def compare_fidelity(scene: Scene, points: int = 4001, repeats: int = 7, reference_rtol: float | None = None) -> dict:
    """Run ``scene`` at its own fidelity and at the plan's (``analysis.fidelity = "auto"``) and measure what
    the plan saves and costs.

    Times [s]: ``Simulation(scene).run()`` as a user runs it (the plan, the system and the scene's own
    output rows), after one warm-up run of each (compilation caches), in ``repeats`` interleaved pairs; the
    medians and their ratio. Errors: the largest stretch error (of the reference's peak-to-peak swing) and
    current error (of its peak) on ``points`` uniform times after the switch-on charging (20 feed time
    constants, or 1 % of the run if shorter), against a full-fidelity run at ``reference_rtol`` (default the
    scene's rtol / 100) on a line finer than either run's (4x, 64 to REFERENCE_MAX_SEGMENTS segments), for the
    scene's own run and the plan's; with the plan's stated estimates in the same units."""
    import time

    from .simulation import Simulation

    ref_scene = with_fidelity(scene, "scene")
    auto_scene = with_fidelity(scene, "auto")
    plan = make_plan(auto_scene)
    t = np.linspace(0.0, scene.analysis.t_end_s, points)
    rtol_ref = reference_rtol or scene.analysis.rtol / 100.0
    # the reference: full fidelity, tighter than both runs (a line finer than either, inertia, every branch)
    N_ref = min(REFERENCE_MAX_SEGMENTS, max(64, 4 * max(scene.analysis.segments, plan.segments)))
    fine = {"segments": N_ref, "electrode_model": "ladder"} if scene.electrodes.sheet_resistance_ohm_per_sq > 0 else {}
    tight = ref_scene.replace(analysis={"rtol": rtol_ref, **fine})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FidelityWarning)
        runs = {name: Simulation(sc).run(output_times=t) for name, sc in
                (("reference", tight), ("scene", ref_scene), ("auto", auto_scene))}
        times = {"scene": [], "auto": []}
        steps = {}
        for _ in range(repeats):
            for name, sc in (("scene", ref_scene), ("auto", auto_scene)):
                t0 = time.perf_counter()
                r = Simulation(sc).run()
                times[name].append(time.perf_counter() - t0)
                steps[name] = r.stats["steps"]
    # every run on the times t (its rows also hold the drive's breakpoints and any event)
    at_t = {name: {k: np.interp(t, r["time_s"], r[k]) for k in ("stretch", "current_A")} for name, r in runs.items()}
    runs = at_t
    lam_ref, i_ref = runs["reference"]["stretch"], runs["reference"]["current_A"]
    late = t >= min(20 * _feed_time(scene), 0.01 * t[-1])
    ptp = float(np.ptp(lam_ref)) or 1.0
    i_peak = float(np.max(np.abs(i_ref[late])))
    out = {"reference_rtol": rtol_ref, "reference_segments": N_ref if fine else 1}
    for name in ("scene", "auto"):
        out[f"wall_time_{name}_s"] = float(np.median(times[name]))
        out[f"steps_{name}"] = steps[name]
        out[f"stretch_error_{name}"] = float(np.max(np.abs(runs[name]["stretch"] - lam_ref)[late])) / ptp
        out[f"current_error_{name}"] = float(np.max(np.abs(runs[name]["current_A"] - i_ref)[late])) / i_peak
    est_stretch, est_current = stated_errors(plan)
    out.update(speed_up=out["wall_time_scene_s"] / out["wall_time_auto_s"], repeats=repeats,
               stated_stretch_error=est_stretch * plan.stretch_swing / ptp, stated_current_error=est_current,
               stretch_error=out["stretch_error_auto"], current_error=out["current_error_auto"], plan=plan)
    return out


def _feed_time(scene: Scene) -> float:
    """(R_s + R_line/3) C at rest [s]: the film's charging time through the feed."""
    from .blocks.electrode import LineGeometry, SheetResistance
    from .mechanics import Mechanics

    mech = Mechanics.from_scene(scene)
    lam0 = mech.rest_stretch() if scene.load.kind == "force" else 1.0
    sheet = SheetResistance.from_scene(scene.electrodes, mech.mode, lam0)
    R = LineGeometry(1, False, mech.L0, mech.W0, mech.n, mech.mode).line_resistance(sheet.R_sq0, 0.0, lam0)[0]
    return (scene.drive.series_resistance_ohm + R / 3.0) * float(mech.capacitance(lam0))
