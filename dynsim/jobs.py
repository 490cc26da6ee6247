"""Jobs: run the analysis a scene asks for and write its files. One function per analysis kind."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from . import plots, report
from .analysis.quasistatic import solve_quasistatic
from .scene import Scene


def run_quasistatic(scene: Scene, out: Path) -> dict:
    """Equilibrium curve, EMI and snap, blocking stress: ``curve.csv``, ``blocking.csv``, PNG plots."""
    t0 = time.perf_counter()
    r = solve_quasistatic(scene)
    wall = time.perf_counter() - t0
    report.write_csv(out / "curve.csv", {
        "stretch": r.stretch, "voltage_V": r.voltage_V, "nominal_field_V_per_m": r.nominal_field_V_per_m,
        "true_field_V_per_m": r.true_field_V_per_m, "thickness_stretch": r.thickness_stretch,
        "stable": r.stable.astype(float),
    })
    report.write_csv(out / "blocking.csv", {"voltage_V": r.blocking_voltage_V, "blocking_stress_Pa": r.blocking_stress_Pa})
    files = ["curve.csv", "blocking.csv"]
    if scene.outputs.plots:
        plots.save(plots.plot_quasistatic(r, title=scene.name), out / "stretch_vs_voltage.png")
        plots.save(plots.plot_blocking(r), out / "blocking_stress.png")
        files += ["stretch_vs_voltage.png", "blocking_stress.png"]
    return {**r.scalars(), "files": files, "wall_time_s": wall}


DEFAULT_TRANSIENT_OUTPUTS = [
    "time_s", "stretch", "thickness_m", "source_voltage_V", "terminal_voltage_V", "far_end_voltage_V", "current_A",
    "charge_C", "capacitance_F", "electrode_resistance_ohm", "maxwell_stress_Pa",
]


def run_transient(scene: Scene, out: Path) -> dict:
    """IDA transient: ``timeseries.csv``, extremes, the energy ledger, solver statistics, events, plots."""
    from .simulation import Simulation

    sim = Simulation(scene)
    result = sim.run()
    names = list(scene.outputs.quantities) or list(DEFAULT_TRANSIENT_OUTPUTS)
    if sim.system.prescribed and "reaction_force_N" not in names:
        names.append("reaction_force_N")
    if "time_s" not in names:
        names.insert(0, "time_s")
    data = {n: result[n] for n in names}
    report.write_csv(out / "timeseries.csv", data)
    extremes = {n: {"final": float(v[-1]), "min": float(v.min()), "max": float(v.max())}
                for n, v in data.items() if n != "time_s"}
    summary = {
        "t_end_s": float(result.t[-1]),
        "stopped_early": result.solution.stopped_early,
        "events": [e.to_dict() for e in result.events],
        "outputs": extremes,
        "solver": {**result.stats, "storage": sim.plan.storage, "rtol": sim.tolerances.rtol,
                   "states": sim.system.n, "segments_N": sim.system.N},
        "plan": [d.__dict__ for d in sim.plan.decisions],
        "files": ["timeseries.csv"],
    }
    if sim.system.ledger:
        summary["energy"] = result.ledger()
    if scene.outputs.plots:
        panels = {"stretch [-]": data["stretch"], "terminal voltage [V]": data["terminal_voltage_V"],
                  "current [A]": data["current_A"]}
        if scene.electrodes.law == "percolation" and "electrode_resistance_ohm" in data:
            panels["electrode resistance [ohm]"] = data["electrode_resistance_ohm"]
        fig = plots.plot_timeseries(data["time_s"], panels)
        for e in result.events:
            for ax in fig.axes:
                ax.axvline(e.time_s, color="r", ls=":", lw=1)
            fig.axes[0].annotate(e.name, (e.time_s, data["stretch"][-1]), color="r", fontsize=8)
        plots.save(fig, out / "timeseries.png")
        summary["files"].append("timeseries.png")
    return summary


JOBS: dict[str, Callable[[Scene, Path], dict]] = {"quasistatic": run_quasistatic, "transient": run_transient}


def run_scene(scene: Scene, out: Path) -> dict:
    """Run ``scene`` and write ``summary.json`` plus the job's data and plots into ``out``."""
    job = JOBS[scene.analysis.kind]
    out.mkdir(parents=True, exist_ok=True)
    results = job(scene, out)
    summary = {"scene": scene.name, "analysis": scene.analysis.kind, **results, "parameters": scene.to_dict()}
    report.write_summary(out / "summary.json", summary)
    return summary


def run_crosscheck(scene: Scene, out: Path) -> dict:
    """IDA against ngspice on the same scene: both traces, deviations, ``summary.json`` key ``crosscheck``."""
    from .analysis.crosscheck import crosscheck

    c = crosscheck(scene)
    out.mkdir(parents=True, exist_ok=True)
    report.write_csv(out / "crosscheck.csv", {
        "time_s": c.time_s, "stretch_dynsim": c.stretch_dynsim, "stretch_ngspice": c.stretch_ngspice,
        "current_dynsim_A": c.current_dynsim_A, "current_ngspice_A": c.current_ngspice_A,
    })
    files = ["crosscheck.csv"]
    if scene.outputs.plots:
        swing = max(float(c.stretch_dynsim.max() - c.stretch_dynsim.min()), 1e-300)
        peak = max(float(abs(c.current_dynsim_A).max()), 1e-300)
        fig = plots.plot_timeseries(c.time_s, {
            "stretch [-]": c.stretch_dynsim, "current [A]": c.current_dynsim_A,
            "stretch dev / swing": (c.stretch_ngspice - c.stretch_dynsim) / swing,
            "current dev / peak": (c.current_ngspice_A - c.current_dynsim_A) / peak,
        })
        fig.axes[0].plot(c.time_s, c.stretch_ngspice, "--", label="ngspice")
        fig.axes[1].plot(c.time_s, c.current_ngspice_A, "--", label="ngspice")
        fig.axes[0].legend(["dynsim (IDA)", "ngspice"], fontsize=8)
        plots.save(fig, out / "crosscheck.png")
        files.append("crosscheck.png")
    summary = {"scene": scene.name, "analysis": "crosscheck", "crosscheck": c.summary(), "files": files,
               "parameters": scene.to_dict()}
    report.write_summary(out / "summary.json", summary)
    return summary
