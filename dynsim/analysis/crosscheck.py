"""Cross-check: the same scene through IDA and through ngspice (the exported deck), compared point by point.

dynsim runs once to find where it stops (a stopping event ends it early), ngspice runs to that time, and
dynsim then returns its solution at ngspice's own time points (IDA interpolation), so the comparison involves
no resampling of either trace; that second dynsim run is the one timed. Deviations are relative to dynsim's stretch swing and
to its peak current.

ngspice's time grows steeply with the number of segments (the deck's LU factorisation fills in under its
default pivoting threshold): before the full ngspice run, a run of the same deck at
``CALIBRATION_SEGMENTS`` segments, scaled by :func:`ngspice_cost_shape`, estimates its time, and a run
whose estimate exceeds the timeout is refused (:class:`NgspiceCostError`) rather than killed after it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import SceneError, SpiceError
from ..scene import Scene
from ..simulation import Simulation
from ..spice.export import SpiceSettings, transient_deck
from ..spice.ngspice import NgspiceTimeout, SpiceResult, run_ngspice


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


# ngspice's time per run against N relative to N = 1, measured on vhb_sine's default deck (2-core machine,
# ngspice 39: 0.88, 0.94, 1.03, 1.20, 1.66, 3.27, 21.2 s at N = 1, 2, 4, 8, 16, 32, 64; issue 13 measured
# 105 s at 128): a part linear in N (the B sources) and a part growing as N**2.8 (the LU fill-in, absent
# when the deck sets ngspice's pivoting threshold, ``.options pivrel``). The step count hardly depends on N,
# so one run at a few segments of the same deck calibrates the scene's steps and the machine's speed.
CALIBRATION_SEGMENTS = 4
ESTIMATE_FROM_SEGMENTS = 32  # below, a calibration run would cost a large part of the run itself


def ngspice_cost_shape(N: int, fill_in: bool = True) -> float:
    """ngspice's relative time per run at ``N`` segments (1 at N = 0; see the table above)."""
    return 1.0 + N / 36.0 + ((N / 21.4) ** 2.8 if fill_in else 0.0)


class NgspiceCostError(SpiceError):
    """The estimated ngspice time exceeds the timeout: raise the timeout or use fewer segments."""

    def __init__(self, estimate_s: float, timeout_s: float, detail: str):
        self.estimate_s, self.timeout_s, self.detail = estimate_s, timeout_s, detail
        super().__init__(f"ngspice is estimated to take {estimate_s:.0f} s, above the timeout of {timeout_s:g} s "
                         f"({detail}); raise the timeout or lower analysis.segments")


def estimate_ngspice_s(scene: Scene, segments: int, t_stop: float, settings: SpiceSettings,
                       timeout_s: float) -> tuple[float, str] | None:
    """Estimated wall time [s] of ngspice on ``scene``'s deck at ``segments`` segments up to ``t_stop`` [s],
    and how it was obtained; None below ``ESTIMATE_FROM_SEGMENTS`` (no estimate is worth its run)."""
    if segments < ESTIMATE_FROM_SEGMENTS:
        return None
    from ..plan import planned_system

    small = planned_system(scene.replace(analysis={"segments": CALIBRATION_SEGMENTS}))
    deck = transient_deck(small, t_end=t_stop, settings=settings)
    fill_in = "pivrel" not in deck
    ratio = ngspice_cost_shape(segments, fill_in) / ngspice_cost_shape(small.N, fill_in)
    try:
        t_cal = run_ngspice(deck, timeout_s=timeout_s).wall_time_s
    except NgspiceTimeout:
        raise NgspiceCostError(timeout_s * ratio, timeout_s, f"the calibration run at N = {small.N} alone took "
                               f"longer than the timeout") from None
    estimate = t_cal * ratio
    growth = "linear and N^2.8 growth" if fill_in else "linear growth"
    return estimate, f"{t_cal:.2f} s measured at N = {small.N}, scaled to N = {segments} by {growth}"


def crosscheck(scene: Scene, settings: SpiceSettings | None = None, timeout_s: float = 900.0,
               log: Callable[[str], None] | None = None) -> CrossCheck:
    """Run ``scene`` (a transient) through IDA and ngspice and compare stretch and terminal current.

    Parameters
    ----------
    timeout_s : float
        Longest ngspice run [s]; a run estimated to take longer is refused (:class:`NgspiceCostError`).
    log : callable, optional
        Receives progress lines (the ngspice estimate); the CLI prints them to stderr.
    """
    if scene.analysis.kind != "transient":
        raise SceneError("analysis.kind", scene.analysis.kind, "'transient' (crosscheck compares transients)")
    settings = settings or SpiceSettings()
    sim = Simulation(scene)
    # a stopping event (pull-in, lock, percolation) ends dynsim's run: ngspice, which has no events, runs
    # to the same time only (past a pull-in it would chase the runaway)
    t_stop = float(sim.run().t[-1])
    deck = transient_deck(sim.system, t_end=t_stop, settings=settings)
    est = estimate_ngspice_s(scene, sim.system.N, t_stop, settings, timeout_s)
    if est is not None and est[0] > timeout_s:
        raise NgspiceCostError(est[0], timeout_s, est[1])
    if log is not None:
        log(f"ngspice: N = {sim.system.N} segments, " + (f"estimated {est[0]:.1f} s ({est[1]})" if est else
            f"no estimate below N = {ESTIMATE_FROM_SEGMENTS}") + f"; timeout {timeout_s:g} s")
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
