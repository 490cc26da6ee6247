"""The plan: which blocks a scene needs, at what fidelity, with which tolerances, and why.

Every decision is recorded with its reason so that ``print(plan)`` tells a user what the simulation will
skip or approximate. "Skip what a scene does not need" lives here: the electrode model and segment count,
inertia, the ledger quadratures, the Jacobian storage, the events that apply, and the per-state absolute
tolerances derived from accuracy targets (a current is a small difference of kilovolt nodes, so its target
sets the voltage tolerance; STACK-NOTES pitfalls 1-3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .analysis.quasistatic import solve_quasistatic
from .errors import SceneError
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
    what: str
    choice: str
    reason: str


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
    decisions: list[Decision] = field(default_factory=list)

    def __str__(self) -> str:
        return "\n".join(f"{d.what:22s} {d.choice:28s} {d.reason}" for d in self.decisions)

    def tolerances(self, scene: Scene, system: DeaSystem) -> Tolerances:
        """Per-state absolute tolerances from the accuracy targets (defaults relative to rtol)."""
        a = scene.analysis
        rtol = a.rtol
        mech = system.mech
        V_peak = system.waveform.peak_abs_V(a.t_end_s)
        if not math.isfinite(V_peak):  # every tolerance below scales with it
            from .errors import SceneError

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
        # the first step must resolve the fastest electrical time constant: IDA's own estimate starts from
        # y' = 0 at rest and fails its error test repeatedly on a charging edge
        tau_fast = R_feed * system.C0 if R_feed > 0 else a.t_end_s
        self.first_step = min(1e-3 * tau_fast, 1e-6 * a.t_end_s)
        return Tolerances(rtol_ida, atol)


def make_plan(scene: Scene) -> Plan:
    """Decide the fidelity of a transient run of ``scene``."""
    a, mb = scene.analysis, scene.membrane
    decisions = []
    lumped = a.electrode_model == "lumped"
    N = 1 if lumped else a.segments
    if scene.electrodes.sheet_resistance_ohm_per_sq == 0.0:
        # ideal electrodes: every segment sits at the tab voltage, one segment is the exact model
        N, lumped = 1, False
        decisions.append(Decision("electrode line", "1 segment", "ideal electrodes (sheet resistance 0)"))
    else:
        decisions.append(Decision("electrode line", "lumped R/3" if lumped else f"{N} midpoint segments",
                                  "exact at low frequency" if lumped else "second order in 1/N (docs/model.md)"))
    prescribed = scene.load.kind != "force"
    inertia = mb.inertia and not prescribed
    decisions.append(Decision("inertia", "on" if inertia else "off",
                              "prescribed stretch" if prescribed else "scene membrane.inertia"))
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
    decisions.append(Decision("energy ledger", "on" if a.ledger else "off", "scene analysis.ledger"))
    n_states = N + len(scene.elastomer.branches) + 2 + (6 if a.ledger else 0)
    if a.linear_solver != "auto":
        storage, why = a.linear_solver, "scene analysis.linear_solver"
    elif n_states <= DENSE_MAX_STATES:
        storage, why = "dense", f"{n_states} states <= {DENSE_MAX_STATES}"
    else:
        storage, why = "band", f"{n_states} states: banded line + mechanics, off-band coupling dropped"
    decisions.append(Decision("Jacobian", storage, why))

    qs = solve_quasistatic(scene.replace(analysis={"kind": "quasistatic", "voltage_max_V": None}))
    pull_in = qs.emi.stretch if qs.emi is not None else None
    events = {"pull_in": scene.events.pull_in, "gent_lock": scene.events.gent_lock,
              "percolation_loss": scene.events.percolation_loss}
    if pull_in is None:
        decisions.append(Decision("pull-in event", "not watched", "the relaxed curve has no instability"))
    else:
        decisions.append(Decision("pull-in event", events["pull_in"], f"quasi-static EMI at stretch {pull_in:.4f}"))

    # stretch swing estimate: the relaxed equilibrium at the peak drive voltage
    if prescribed:
        lams = [scene.load.stretch] if scene.load.kind == "clamp" else list(scene.load.stretches)
        swing = max(max(lams) - min(lams), 1e-3 * max(lams))
    else:
        from .blocks.drive import Waveform

        V_peak = Waveform(scene.drive).peak_abs_V(a.t_end_s)
        stable_end = np.argmax(~qs.stable) if not qs.stable.all() else len(qs.stretch)
        v_branch, lam_branch = qs.voltage_V[:max(stable_end, 2)], qs.stretch[:max(stable_end, 2)]
        lam_peak = float(np.interp(V_peak, v_branch, lam_branch))
        relaxed = abs(lam_peak - qs.rest_stretch)
        # unrelaxed branches stiffen the film: its instantaneous swing, with room for dynamic overshoot
        from .mechanics import Mechanics
        from . import constitutive as con

        mech = Mechanics.from_scene(scene)
        lam0 = qs.rest_stretch
        k_inst = float(mech.elastic_stiffness(lam0) - mech.load_stiffness(lam0)) + sum(
            float(con.nominal_stiffness(mech.mode, 1.0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2
            for b in scene.elastomer.branches)
        instantaneous = mech.maxwell_coefficient(lam0) * V_peak**2 / max(k_inst, 1e-30)
        swing = max(min(relaxed, 3.0 * instantaneous), 1e-4 * lam0)
        # a start away from rest swings from there
        ini = scene.initial
        if ini.kind == "state" and ini.stretch is not None:
            swing = max(swing, abs(ini.stretch - lam0))
        elif ini.kind == "biased_equilibrium":
            V0 = abs(Waveform(scene.drive)(0.0) if ini.voltage_V is None else ini.voltage_V)
            swing = max(swing, abs(float(np.interp(V0, v_branch, lam_branch)) - lam0))
    decisions.append(Decision("stretch swing", f"{swing:.3g}",
                              "relaxed equilibrium at the peak drive voltage, at most 3 x the unrelaxed response"))
    return Plan(N, lumped, inertia, a.ledger, storage, events, pull_in, swing, decisions=decisions)


def planned_system(scene: Scene, ledger: bool = False) -> DeaSystem:
    """The DAE of ``scene`` at the fidelity its plan chooses (segments, electrode model, inertia)."""
    p = make_plan(scene)
    return DeaSystem(scene, p.segments, p.lumped, p.inertia, ledger=ledger)
