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


JOBS: dict[str, Callable[[Scene, Path], dict]] = {"quasistatic": run_quasistatic}


def run_scene(scene: Scene, out: Path) -> dict:
    """Run ``scene`` and write ``summary.json`` plus the job's data and plots into ``out``."""
    job = JOBS[scene.analysis.kind]
    out.mkdir(parents=True, exist_ok=True)
    results = job(scene, out)
    summary = {"scene": scene.name, "analysis": scene.analysis.kind, **results, "parameters": scene.to_dict()}
    report.write_summary(out / "summary.json", summary)
    return summary
