"""Cross-check: the same scene through IDA and through ngspice (the exported deck), compared point by point.

dynsim runs once to find where it stops (a stopping event ends it early), ngspice runs to that time, and
dynsim then returns its solution at ngspice's own time points (IDA interpolation), so the comparison involves
no resampling of either trace; that second dynsim run is the one timed. Deviations are relative to dynsim's stretch swing and
to its peak current.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpiceError
from ..scene import Scene
from ..simulation import Simulation
from ..spice.export import SpiceSettings, transient_deck
from ..spice.ngspice import SpiceResult, run_ngspice


@dataclass
class CrossCheck:
    time_s: np.ndarray
    stretch_dynsim: np.ndarray
    stretch_ngspice: np.ndarray
    current_dynsim_A: np.ndarray
    current_ngspice_A: np.ndarray
    max_rel_dev_stretch: float
    max_rel_dev_current: float
    dynsim_wall_time_s: float
    ngspice_wall_time_s: float
    settings: dict = field(default_factory=dict)
    segments: int = 0

    def summary(self) -> dict:
        return {
            "max_rel_dev_stretch": self.max_rel_dev_stretch,
            "max_rel_dev_current": self.max_rel_dev_current,
            "dynsim_wall_time_s": self.dynsim_wall_time_s,
            "ngspice_wall_time_s": self.ngspice_wall_time_s,
            "time_ratio_dynsim_over_ngspice": self.dynsim_wall_time_s / self.ngspice_wall_time_s,
            "segments_N": self.segments,
            "points_compared": int(len(self.time_s)),
            "ngspice_settings": self.settings,
        }


def crosscheck(scene: Scene, settings: SpiceSettings | None = None, timeout_s: float = 900.0) -> CrossCheck:
    """Run ``scene`` (a transient) through IDA and ngspice and compare stretch and terminal current."""
    if scene.analysis.kind != "transient":
        raise SpiceError(f"crosscheck compares transients; scene '{scene.name}' asks for '{scene.analysis.kind}'")
    settings = settings or SpiceSettings()
    sim = Simulation(scene)
    # a stopping event (pull-in, lock, percolation) ends dynsim's run: ngspice, which has no events, runs
    # to the same time only (past a pull-in it would chase the runaway)
    t_stop = float(sim.run().t[-1])
    deck = transient_deck(sim.system, t_end=t_stop, settings=settings)
    ng = run_ngspice(deck, timeout_s=timeout_s)
    tran = SpiceResult(ng.plot("Transient"), sim.system.N, scene.drive.series_resistance_ohm > 0,
                       sim.system.prescribed)
    t_ng = tran["time_s"]
    t0 = time.perf_counter()
    res = sim.run(output_times=t_ng)
    dyn_wall = time.perf_counter() - t0
    t_d = res["time_s"]
    # compare where both have the solution: up to a stopping event of dynsim
    keep = t_ng <= t_d[-1] * (1 + 1e-12)
    t = t_ng[keep]
    lam_ng, i_ng = tran["stretch"][keep], tran["current_A"][keep]
    lam_d = np.interp(t, t_d, res["stretch"])
    i_d = np.interp(t, t_d, res["current_A"])
    swing = max(np.ptp(lam_d), 1e-12)
    peak = max(np.max(np.abs(i_d)), 1e-300)
    return CrossCheck(t, lam_d, lam_ng, i_d, i_ng, float(np.max(np.abs(lam_d - lam_ng)) / swing),
                      float(np.max(np.abs(i_d - i_ng)) / peak), dyn_wall, ng.wall_time_s, settings.to_dict(),
                      sim.system.N)


@dataclass
class URCCheck:
    """Terminal admittance of a clamped actuator three ways: ngspice's URC line, dynsim's ladder, closed form."""

    f_Hz: np.ndarray
    Y_urc_S: np.ndarray
    Y_ladder_S: np.ndarray
    Y_line_S: np.ndarray
    R_ohm: float
    C_F: float

    def max_rel_dev(self) -> dict:
        return {"urc_vs_line": float(np.max(np.abs(self.Y_urc_S / self.Y_line_S - 1))),
                "ladder_vs_line": float(np.max(np.abs(self.Y_ladder_S / self.Y_line_S - 1))),
                "ladder_vs_urc": float(np.max(np.abs(self.Y_ladder_S / self.Y_urc_S - 1)))}


def urc_check(scene: Scene, f_start_Hz: float, f_stop_Hz: float, points_per_decade: int = 10,
              lumps: int = 100) -> URCCheck:
    """The clamped electrode as ngspice's uniform distributed RC line (``URC``, ``K = 1.05``, ``lumps``
    segments), against dynsim's linearized ladder and the closed form ``sqrt(j w C/R) tanh(sqrt(j w R C))``
    (MODEL.md section 6). The source resistance is left out: this compares the lines themselves."""
    from ..linearize import linearize, operating_point
    from ..plan import planned_system

    if scene.load.kind != "clamp":
        raise SpiceError(f"urc_check needs a clamped actuator (load.kind = 'clamp'), scene '{scene.name}' has "
                         f"'{scene.load.kind}'")
    sc = scene.replace(drive={"series_resistance_ohm": 0.0, "bias_V": 0.0, "waveform": "dc", "amplitude_V": 0.0})
    system = planned_system(sc)
    lam = system.lam0
    R_sq, _ = system.sheet(lam, lam)
    R, _ = system.line.line_resistance(R_sq, 0.0, lam)
    C = float(system.mech.capacitance(lam))
    L = system.mech.L0
    deck = f"""URC check of scene '{scene.name}'
Vsrc tab 0 DC 0 AC 1
U1 tab far 0 urcm L={L!r} N={lumps}
Rfar far 0 1e15
.model urcm URC(K=1.05 FMAX={f_stop_Hz * 100:.12g} RPERL={R / L:.12g} CPERL={C / L:.12g})
.ac dec {points_per_decade} {f_start_Hz:.12g} {f_stop_Hz:.12g}
.end
"""
    ac = run_ngspice(deck).plot("AC")
    f = ac["frequency"].real
    w = 2 * np.pi * f
    Y_urc = -ac["i(vsrc)"] / ac["v(tab)"]
    Y_lad = linearize(system, 0.0, operating_point(system, 0.0)).admittance(w)
    Y_line = np.sqrt(1j * w * C / R) * np.tanh(np.sqrt(1j * w * R * C))
    return URCCheck(f, Y_urc, Y_lad, Y_line, float(R), C)
