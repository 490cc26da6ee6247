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
from dataclasses import dataclass, field

import numpy as np

from . import fidelity as fid
from .analysis.quasistatic import solve_quasistatic
from .errors import SceneError
from .fidelity import DEFAULT_TARGET, FidelityWarning
from .scene import Scene
from .solve import Tolerances
from .system import DeaSystem

# measured (benchmarks/RESULTS.md): dense and band cost the same up to N ~ 128; dense is the exact Newton
# matrix, band drops the Maxwell row and stretch column outside the band and scales linearly
DENSE_MAX_STATES = 130
# below this feed drop (fraction of the drive voltage) the terminal current is the rate of the total charge
CURRENT_DROP_RATE_OF_CHARGE = 1e-2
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
        d = scene.drive
        t_drive = {"sine": 1 / (2 * math.pi * d.frequency_Hz), "square": d.rise_s, "step": d.rise_s,
                   "ramp": d.rise_s, "staircase": d.rise_s}.get(d.waveform, a.t_end_s / 100.0)
        tau = max((system.port.R_s + R_line0) * C_tot, t_drive)
        I_scale = C_tot * V_peak / tau
        atol_i = a.atol_current_A or rtol * I_scale
        atol_v = min(a.atol_voltage_V or rtol * V_peak, atol_i * R_feed) if R_feed > 0 else (a.atol_voltage_V or rtol * V_peak)
        stiff = float(mech.elastic_stiffness(system.lam0)) + sum(mu for mu, _, _ in system.branches) * 4.0
        omega = max(math.sqrt(max(stiff, 1.0) / mech.inertia), 2 * math.pi / a.t_end_s)
        E_scale = 0.5 * C_tot * V_peak**2
        # IDA's weights are rtol |y| + atol with one scalar rtol. The segment charges sit at kilovolts while the
        # current is their small difference from the source (STACK-NOTES pitfall 2): rtol |u| would swamp the
        # current target, so IDA's rtol is lowered until it no longer does. The stretch-like states are
        # offsets from rest (|y| small), so their atol keeps governing them; the ledger is governed by its
        # atol at the user's rtol.
        # Without the ledger IDA's rtol stops at 1e-3 rtol: below a feed drop of 1e-3 the terminal current is
        # the rate of the total charge, which does not need the link current resolved. The ledger's source
        # power v_s i0 does use the link current (v_s - v_1) / (R_s + r_1): stopped there, the charges' weight
        # (1e-3 rtol |u|) allowed a link-current error of 1e-3 rtol V / R_feed, 130 x the current target
        # (vhb_sine at 10 ohm, 1 ohm/sq), and the ledger closed only to 70 x rtol there (7e-5 at rtol 1e-6;
        # 2e-2 at rtol 1e-4 with the feed at 0 ohm). With the ledger IDA's rtol goes down to the current
        # target, bounded by double precision.
        floor = _RTOL_FLOOR if self.ledger else max(_RTOL_FLOOR, 1e-3 * rtol)
        rtol_ida = min(rtol, max(atol_v / V_peak, floor))
        atol = np.empty(system.n)
        atol[system.iL] = atol_lam
        if system.iW is not None:
            atol[system.iW] = atol_lam * omega
        atol[system.sX] = atol_lam
        atol[system.sU] = atol_v
        atol[system.sQ] = 0.01 * rtol * E_scale
        self.decisions.append(Decision("tolerances", f"rtol {rtol:g} (IDA {rtol_ida:.3g})",
                                       f"atol: stretch {atol_lam:.3g}, voltage {atol_v:.3g} V "
                                       f"(current target {atol_i:.3g} A through {R_feed:.3g} ohm), "
                                       f"energy {0.01 * rtol * E_scale:.3g} J"))
        # The terminal current: the link current (v_s - v_1) / R_feed loses digits to cancellation when the feed
        # drop is a small fraction of the node voltage; the rate of the total charge, from IDA's interpolated
        # derivative, does not (measured: 30-230x more accurate at a drop of 2e-3, 0.4-1.9x at 2e-2 to 0.14,
        # and worse at a current limiter's knee, where the limiter takes up the drop).
        drop = R_feed * C_tot / tau
        if drop < CURRENT_DROP_RATE_OF_CHARGE and system.port.I_lim is None:
            self.current_output = "rate_of_charge"
            why = f"feed drop ~{drop:.2g} of the drive: the link current would cancel digits"
        else:
            self.current_output = "link"
            why = "current limiter" if system.port.I_lim is not None else f"feed drop ~{drop:.2g} of the drive"
        self.decisions.append(Decision("terminal current", "rate of total charge" if self.current_output ==
                                       "rate_of_charge" else "link current", why))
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


def _qs_stretch(qs, V):
    """Relaxed equilibrium stretch at |V| on the stable branch (vectorised)."""
    stable_end = np.argmax(~qs.stable) if not qs.stable.all() else len(qs.stretch)
    n = max(stable_end, 2)
    return np.interp(np.abs(V), qs.voltage_V[:n], qs.stretch[:n])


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

    qs = solve_quasistatic(scene.replace(analysis={"kind": "quasistatic", "voltage_max_V": None}))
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
    if sheet.R_sq0 == 0.0:
        # ideal electrodes: every segment sits at the tab voltage, one segment is the exact model
        N, lumped = 1, False
        decisions.append(Decision("electrode line", "1 segment", "ideal electrodes (sheet resistance 0)", 0.0,
                                  "current"))
    else:
        N_ok, lumped_ok, err_ok = fid.choose_line(omega_hi, R_line, C_tot, R_s, target)
        meets = "lumped R/3" if lumped_ok else f"{N_ok} segments"
        rc = f"RC {R_line * C_tot:.3g} s at {band_why} (w RC = {omega_hi * R_line * C_tot:.3g})"
        if auto:
            N, lumped = N_ok, lumped_ok
            decisions.append(Decision("electrode line", meets, f"the cheapest line within the target: {rc}",
                                      err_ok, "current", meets))
        else:
            err = fid.line_current_error(omega_hi, R_line, C_tot, R_s, N, lumped)
            choice = "lumped R/3" if lumped else f"{N} midpoint segments"
            decisions.append(Decision("electrode line", choice, f"scene analysis.segments; {rc}", err, "current",
                                      meets))
            if check and err > target:
                warnings.warn(FidelityWarning(
                    f"analysis.segments = {a.segments}{' (lumped)' if lumped else ''}: the electrode line's current "
                    f"is {err:.2g} off the exact line at {band_why}, above the target {target:g}; "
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
        x0p = float(_qs_stretch(qs, waveform(0.0)))
        h = 1e-6 * max(1.0 / omega_hi, 1e-12)
        rate = float(_qs_stretch(qs, waveform(h)) - x0p) / h
        jump = (x0p - x_start) / math.sqrt(1.0 + (w0 * tau_feed) ** 2)  # charging smooths the jump
        steady = []
        if stretch_omegas:
            # the quasi-static stretch's harmonics over one drive period
            T = 2 * math.pi / stretch_omegas[0]
            ts = np.linspace(0.0, T, 257)[:-1]
            xs = _qs_stretch(qs, np.array([waveform(t) for t in ts]))
            spec = np.abs(np.fft.rfft(xs)) * 2 / len(ts)
            steady = [(k * stretch_omegas[0], float(spec[k])) for k in range(1, 6)]
        err_abs, f0 = fid.inertia_error(m, c_dyn, k_dyn, jump * adiabatic, rate * adiabatic, steady, a.t_end_s)
        err = err_abs / swing
        zeta = c_dyn / (2 * math.sqrt(k_dyn * m))
        why = f"resonance {f0:.3g} Hz, damping ratio {zeta:.2g} (damping and branches at the resonance)"
        need = err_abs > stretch_target
        if auto:
            inertia = need
            decisions.append(Decision("inertia", "on" if inertia else "off",
                                      why + ("; quasi-static misses the target" if need else
                                             "; quasi-static within the target"), 0.0 if need else err, "stretch swing",
                                      "on" if need else "off"))
        else:
            decisions.append(Decision("inertia", "on" if inertia else "off", "scene membrane.inertia; " + why,
                                      0.0 if inertia else err, "stretch swing", "on" if need else "off"))
            if check and not inertia and need:
                warnings.warn(FidelityWarning(
                    f"membrane.inertia = false: the quasi-static film is {err:.2g} of the stretch swing off the "
                    f"inertial one ({why}), above the target {fid.STRETCH_SHARE * target:g}; inertia = true meets it"),
                    stacklevel=2)

    # -- viscous branches (MODEL.md section 3) ---------------------------------------------------------------
    relaxed_idx = []
    if not prescribed and scene.elastomer.branches:
        k_film = max(k_eq, 1e-30)
        om_mech = max(stretch_omegas + [1.0 / omega_hi if False else 0.0] + [2 * math.pi / a.t_end_s]) \
            if stretch_omegas else omega_hi
        for i, (b, (kb, tau)) in enumerate(zip(scene.elastomer.branches, branches)):
            e_frozen = fid.frozen_branch_error(kb, k_film, tau, a.t_end_s, swing)
            e_relaxed = fid.relaxed_branch_error(kb, k_film, tau, om_mech, swing)
            best, e_best = ("frozen", e_frozen) if e_frozen < e_relaxed else ("relaxed", e_relaxed)
            ok = e_best <= stretch_target
            what = f"branch {i} (tau {tau:.3g} s)"
            alt = f"frozen {e_frozen / swing:.2g}, relaxed {e_relaxed / swing:.2g} of the swing"
            if auto and ok and best == "relaxed":
                relaxed_idx.append(i)
                decisions.append(Decision(what, "relaxed (removed)", f"far faster than the drive: {alt}",
                                          e_relaxed / swing, "stretch swing", "relaxed"))
            elif auto and ok:
                # a frozen branch costs IDA nothing (its rate is ~0): it stays a state, exactly
                decisions.append(Decision(what, "dynamic (frozen would do)", f"far slower than the run: {alt}; "
                                          "a frozen branch saves no steps", 0.0, "stretch swing", "frozen"))
            else:
                decisions.append(Decision(what, "dynamic", alt + ("" if auto else "; scene elastomer.branches"), 0.0,
                                          "stretch swing", best if ok else "dynamic"))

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
    n_states = N + len(scene.elastomer.branches) - len(relaxed_idx) + 2 + (6 if ledger else 0)
    if a.linear_solver != "auto":
        storage, why = a.linear_solver, "scene analysis.linear_solver"
    elif n_states <= DENSE_MAX_STATES:
        storage, why = "dense", f"{n_states} states <= {DENSE_MAX_STATES}"
    else:
        storage, why = "band", f"{n_states} states: banded line + mechanics, off-band coupling dropped"
    decisions.append(Decision("Jacobian", storage, why))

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


def _without_branches(scene: Scene, drop: list[int]) -> Scene:
    """``scene`` without the Maxwell branches ``drop`` (relaxed: they carry no stress) and their start values."""
    import copy

    s = copy.deepcopy(scene)
    s.elastomer.branches = [b for i, b in enumerate(s.elastomer.branches) if i not in drop]
    if s.initial.viscous_stretches:
        s.initial.viscous_stretches = [x for i, x in enumerate(s.initial.viscous_stretches) if i not in drop]
    return s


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


def compare_fidelity(scene: Scene, points: int = 4001) -> dict:
    """Run ``scene`` at its own fidelity and at the plan's (``analysis.fidelity = "auto"``) and measure what
    the plan saves and costs: wall times [s] and the largest stretch error (of the reference's swing) and
    current error (of its peak) on ``points`` uniform times, after the switch-on charging (20 feed time
    constants), against the scene's own run."""
    import time

    from .simulation import Simulation

    ref_scene = with_fidelity(scene, "scene")
    plan = make_plan(with_fidelity(scene, "auto"))
    t = np.linspace(0.0, scene.analysis.t_end_s, points)
    out = {}
    for name, sc in (("scene", ref_scene), ("auto", with_fidelity(plan.scene, "auto"))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FidelityWarning)
            t0 = time.perf_counter()
            r = Simulation(sc).run(output_times=t)
            out[name] = (time.perf_counter() - t0, r["stretch"], r["current_A"], r.stats["steps"])
    (t_ref, lam_ref, i_ref, n_ref), (t_auto, lam, i, n_auto) = out["scene"], out["auto"]
    tau = _feed_time(scene)
    late = t >= min(20 * tau, 0.01 * t[-1])
    swing = float(np.ptp(lam_ref)) or 1.0
    return {"wall_time_scene_s": t_ref, "wall_time_auto_s": t_auto, "speed_up": t_ref / t_auto,
            "steps_scene": n_ref, "steps_auto": n_auto,
            "stretch_error": float(np.max(np.abs(lam - lam_ref)[late])) / swing,
            "current_error": float(np.max(np.abs(i - i_ref)[late]) / np.max(np.abs(i_ref[late]))),
            "plan": plan}


def _feed_time(scene: Scene) -> float:
    """(R_s + R_line/3) C at rest [s]: the film's charging time through the feed."""
    from .blocks.electrode import LineGeometry, SheetResistance
    from .mechanics import Mechanics

    mech = Mechanics.from_scene(scene)
    lam0 = mech.rest_stretch() if scene.load.kind == "force" else 1.0
    sheet = SheetResistance.from_scene(scene.electrodes, mech.mode, lam0)
    R = LineGeometry(1, False, mech.L0, mech.W0, mech.n, mech.mode).line_resistance(sheet.R_sq0, 0.0, lam0)[0]
    return (scene.drive.series_resistance_ohm + R / 3.0) * float(mech.capacitance(lam0))
