"""Jobs: run the analysis a scene asks for and write its files. One function per analysis kind.

:func:`run_scene` and :func:`run_crosscheck` check the output directory before solving and write it
atomically (:class:`dynsim.report.OutputDir`); ``summary.json`` records the parameters and the provenance
(versions, date, scene source) that reproduce the run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import plots, report
from .provenance import provenance
from .analysis.quasistatic import solve_quasistatic
from .scene import Scene, check_analysis_reads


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
    runs = sim.run_proof_test() if sim.system.breakdown is not None else None
    result = runs[-1] if runs else sim.run()
    names = list(scene.outputs.quantities) or list(DEFAULT_TRANSIENT_OUTPUTS)
    if sim.system.prescribed and "reaction_force_N" not in names:
        names.append("reaction_force_N")
    if "time_s" not in names:
        names.insert(0, "time_s")
    data = {n: result[n] for n in names}
    report.write_csv(out / "timeseries.csv", data)
    files = ["timeseries.csv"]
    if sim.system.N <= 256:
        vseg = result.segment_voltages_V()
        report.write_csv(out / "segment_voltages.csv",
                         {"time_s": result["time_s"], **{f"segment_{j + 1}_V": vseg[:, j] for j in range(vseg.shape[1])}})
        files.append("segment_voltages.csv")
    extremes = {n: {"final": float(v[-1]), "min": float(v.min()), "max": float(v.max())}
                for n, v in data.items() if n != "time_s"}
    summary = {
        "t_end_s": float(result.t[-1]),
        "stopped_early": result.solution.stopped_early,
        "events": [e.to_dict() for e in result.events],
        "outputs": extremes,
        "solver": {**result.stats, "storage": sim.plan.storage, "rtol": scene.analysis.rtol,
                   "ida_rtol": sim.tolerances.rtol,
                   "states": sim.system.n, "segments_N": sim.system.N},
        "plan": [d.__dict__ for d in sim.plan.decisions],
        "files": files,
    }
    if sim.system.ledger:
        summary["energy"] = result.ledger()
    if sim.system.circuit is not None:
        summary["files"] += _circuit_outputs(result, summary, out, scene.outputs.plots)
    if sim.averaged:  # the converter's efficiencies from its per-pulse loss model on the averaged run
        from .circuit.averaged import averaged_efficiency

        summary["efficiency"] = {**averaged_efficiency(result, sim.source_scene), "model": "cycle-averaged"}
    if runs:
        summary["files"] += _breakdown_outputs(sim, runs, summary, out, scene.outputs.plots)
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


def _circuit_outputs(result, summary: dict, out: Path, plots_on: bool) -> list[str]:
    """A drive circuit's rows (every node voltage and branch current, ``circuit.csv``), its switching log
    (``switching.csv``), ``summary.json`` keys ``circuit`` and ``efficiency``, and the plots of issue 10."""
    from . import efficiency_plots
    from .efficiency import cycle_efficiencies, efficiency_summary

    c = result.system.circuit
    cols = {"time_s": result.t}
    for k, (name, unit) in enumerate(zip(c.layout.names, c.layout.units)):
        cols[f"{name}_{unit}"] = result.solution.y[:, c.offset + k]
    report.write_csv(out / "circuit.csv", cols)
    # one row per switching instant: every switch's state after it (1 on, 0 off)
    sw_log = result.solution.switch_log
    times = np.array(sorted({tt for ev in sw_log.values() for tt, _ in ev}))
    table = {"time_s": times}
    for name, ev in sw_log.items():
        tt = np.array([x for x, _ in ev])
        st = np.array([float(on) for _, on in ev])
        table[f"{name}_on"] = st[np.maximum(np.searchsorted(tt, times, side="right") - 1, 0)]
    report.write_csv(out / "switching.csv", table)
    files = ["circuit.csv", "switching.csv"]
    summary["circuit"] = {"title": c.circuit.title, "netlist": format_circuit(c.circuit),
                          "transitions": result.stats.get("transitions", 0),
                          "switchings": {k: sum(1 for _, on in v if on) for k, v in result.solution.switch_log.items()}}
    if result.system.ledger:
        eff = efficiency_summary(result)
        summary["efficiency"] = eff
        if plots_on:
            cycles = cycle_efficiencies(result)
            plots.save(efficiency_plots.plot_loops(result, cycles), out / "loops.png")
            m = eff["mean"]
            plots.save(efficiency_plots.plot_loss_breakdown(m["losses_J"], m["drawn_J"], m["returned_J"]),
                       out / "losses.png")
            files += ["loops.png", "losses.png"]
    if plots_on:
        plots.save(efficiency_plots.plot_switching(result), out / "switching.png")
        files.append("switching.png")
    return files


_SPIKE_COLUMNS = ("run", "time_s", "segment", "local_field_V_per_m", "peak_current_A", "charge_C", "energy_J",
                  "cleared_area_m2", "opening_time_s", "hard")


def _breakdown_outputs(sim, runs: list, summary: dict, out: Path, plots_on: bool) -> list[str]:
    """Soft breakdown (issue 11): ``spikes.csv`` (one row per spike), ``summary.json`` key ``breakdown``, the
    proof-test plot (seed Fig. 13) and, with ``breakdown.monte_carlo_devices``, the Monte Carlo of the proof
    test with its Weibull plot."""
    from .breakdown import plots as bd_plots
    from .breakdown.proof import ClampedDevice, monte_carlo

    spikes = [sp for r in runs for sp in r.solution.breakdown["spikes"]]
    report.write_csv(out / "spikes.csv", {c: [float(sp[c]) for sp in spikes] for c in _SPIKE_COLUMNS})
    files = ["spikes.csv"]
    pop = runs[-1].solution.breakdown["population"]
    area = float(np.sum(pop.segment_areas_m2))
    spec = sim.system.breakdown
    bd = {"runs": len(runs), "spikes_per_run": [len(r.solution.breakdown["spikes"]) for r in runs],
          "hard_breakdown": any(sp["hard"] for sp in spikes),
          "cleared_area_m2": float(np.sum(pop.cleared_area_m2)),
          "capacitance_loss_fraction": float(np.sum(pop.cleared_area_m2)) / area,
          "peak_current_A": max((sp["peak_current_A"] for sp in spikes), default=0.0),
          "spike_energy_J": sum(sp["energy_J"] for sp in spikes),
          "actuation_strain_per_run": [float(np.max(r["stretch"]) / r["stretch"][0] - 1.0) for r in runs],
          "spots": pop.counts()}
    if spec.monte_carlo_devices > 0:
        E_p = spec.proof_field_V_per_m or max((float(np.max(np.abs(r.segment_voltages_V())) / (
            sim.system.mech.H * np.min(sim.system.mech.mode.thickness_stretch(r["stretch"])))) for r in runs))
        lam = float(sim.system.lam0)
        dev = ClampedDevice(area, sim.system.N, sim.system.mech.H, sim.scene.elastomer.relative_permittivity,
                            lam, sim.scene.electrodes.sheet_resistance_ohm_per_sq)
        mc = monte_carlo(spec, area, spec.monte_carlo_devices, E_p, device=dev)
        bd["monte_carlo"] = {"devices": spec.monte_carlo_devices, "proof_field_V_per_m": E_p,
                             "yield": mc.yield_fraction,
                             "median_breakdown_field_before_V_per_m": float(np.median(mc.breakdown_field_before_V_per_m)),
                             "median_breakdown_field_after_V_per_m": float(np.median(mc.breakdown_field_after_V_per_m))
                             if mc.breakdown_field_after_V_per_m.size else None,
                             "mean_spikes": float(np.mean(mc.spikes))}
        if plots_on:
            fig = bd_plots.weibull_plot(mc, spec, area, sim.system.mech.H, lam)
            fig.savefig(out / "weibull.png", dpi=120)
            files.append("weibull.png")
    summary["breakdown"] = bd
    if plots_on:
        bd_plots.plot_proof_runs(runs).savefig(out / "proof_test.png", dpi=120)
        files.append("proof_test.png")
    return files


def format_circuit(circuit) -> str:
    from .circuit.netlist import format_netlist

    return format_netlist(circuit)


def _fr_columns(frs: dict) -> dict:
    """The CSV columns of several responses on one grid (names by the rule of docs/frequency.md)."""
    cols = {"f_Hz": next(iter(frs.values())).f_Hz}
    for fr in frs.values():
        cols.update({k: v for k, v in fr.columns().items() if k != "f_Hz"})
    return cols


def _fr_summary(frs: dict) -> dict:
    """``f_Hz`` and, per response, its unit, signals, magnitude and phase (and ``converged`` per point for
    periodic steady states)."""
    first = next(iter(frs.values()))
    out = {"f_Hz": first.f_Hz}
    if first.converged is not None:
        out["converged"] = first.converged
    for n, fr in frs.items():
        out[n] = {"unit": fr.unit, "output": fr.output_name, "input": fr.input_name, "magnitude": fr.magnitude,
                  "phase_deg": fr.phase_deg}
    return out


def run_small_signal(scene: Scene, out: Path) -> dict:
    """Small-signal transfer functions about the DC operating point: ``frequency.csv``, Bode/Nyquist plots;
    summary ``frequency`` with the resonances (poles of the linear model)."""
    from .analysis.frequency import small_signal

    t0 = time.perf_counter()
    frs = small_signal(scene)
    wall = time.perf_counter() - t0
    report.write_csv(out / "frequency.csv", _fr_columns(frs))
    files = ["frequency.csv"]
    meta = next(iter(frs.values())).meta
    if scene.outputs.plots:
        for n, fr in frs.items():
            fig = fr.bode()
            plots.mark_resonances(fig, meta["resonances"], fr.f_Hz)
            plots.save(fig, out / f"bode_{n}.png")
            files.append(f"bode_{n}.png")
        if "admittance_S" in frs:
            plots.save(frs["admittance_S"].nyquist(), out / "nyquist_admittance_S.png")
            files.append("nyquist_admittance_S.png")
    return {"frequency": {**_fr_summary(frs), **meta}, "files": files, "wall_time_s": wall}


def run_large_signal(scene: Scene, out: Path) -> dict:
    """Periodic steady states over the frequency grid: harmonics, THD, loops, each point marked converged or
    not; the Bode plots draw the small-signal response on its own resolved grid as the line and the
    large-signal fundamentals as markers (unconverged ones as red crosses)."""
    from .analysis.frequency import large_signal, small_signal

    names = {"stretch": "1/V", "current_A": "A/V"}
    t0 = time.perf_counter()
    sweep = large_signal(scene, outputs=list(names))
    wall = time.perf_counter() - t0
    ss = small_signal(scene, names=list(names))
    fund = {n: sweep.fundamental(n, u) for n, u in names.items()}
    report.write_csv(out / "frequency.csv", _fr_columns(fund))
    files = ["frequency.csv"]
    meta = next(iter(ss.values())).meta
    if scene.outputs.plots:
        for n in fund:
            fig = ss[n].bode(label=f"small signal ({len(ss[n].f_Hz)} points)")
            fund[n].bode(ax=fig.axes, label=f"large signal, fundamental ({sweep.amplitude_V:g} V about "
                                            f"{sweep.bias_V:g} V)", marker="o", ls="none", mfc="none")
            plots.mark_resonances(fig, meta["resonances"], ss[n].f_Hz)
            fig.axes[0].legend(fontsize=8)
            plots.save(fig, out / f"bode_{n}.png")
            files.append(f"bode_{n}.png")
        plots.save(plots.plot_loops(sweep), out / "hysteresis_loops.png")
        files.append("hysteresis_loops.png")
    return {"frequency": {**_fr_summary(fund), "view": "large signal, fundamental per volt of amplitude",
                          "amplitude_V": sweep.amplitude_V, "bias_V": sweep.bias_V,
                          "harmonics": {n: sweep.table(n) for n in names},
                          "steady_state_detection": sweep.states[0].criterion if sweep.states else None,
                          "resonances": meta["resonances"]},
            "files": files, "wall_time_s": wall}


def run_blocking(scene: Scene, out: Path) -> dict:
    """Blocking force against frequency, normalized to DC, both views, with the -3 dB bandwidth."""
    from .analysis.blocking import blocking_force

    t0 = time.perf_counter()
    b = blocking_force(scene)
    wall = time.perf_counter() - t0
    report.write_csv(out / "blocking_frequency.csv", b.small_signal.columns())
    files = ["blocking_frequency.csv"]
    if b.large_signal is not None:
        report.write_csv(out / "blocking_frequency_large_signal.csv", b.large_signal.columns())
        files.append("blocking_frequency_large_signal.csv")
    if scene.outputs.plots:
        fig = b.small_signal.bode(label="small signal")
        if b.large_signal is not None:
            b.large_signal.bode(ax=fig.axes, label="large signal", marker="o", ls="none", mfc="none")
        if b.bandwidth_3db_Hz:
            for ax in fig.axes:
                ax.axvline(b.bandwidth_3db_Hz, color="r", ls=":", lw=1,
                           label=f"-3 dB bandwidth {b.bandwidth_3db_Hz:.4g} Hz" if ax is fig.axes[0] else None)
        fig.axes[0].legend(fontsize=8)
        plots.save(fig, out / "blocking_force.png")
        files.append("blocking_force.png")
    freq = {"f_Hz": b.small_signal.f_Hz, "blocked_force_normalized": {
        "unit": b.small_signal.unit, "output": b.small_signal.output_name, "input": b.small_signal.input_name,
        "magnitude": b.small_signal.magnitude, "phase_deg": b.small_signal.phase_deg}, **b.summary()}
    if b.large_signal is not None:
        freq["large_signal"] = {"f_Hz": b.large_signal.f_Hz, "magnitude": b.large_signal.magnitude,
                                "phase_deg": b.large_signal.phase_deg, "converged": b.large_signal.converged,
                                "harmonics": b.sweep.table("reaction_force_N")}
    return {"frequency": freq, "files": files, "wall_time_s": wall}


JOBS: dict[str, Callable[[Scene, Path], dict]] = {
    "quasistatic": run_quasistatic, "transient": run_transient, "small_signal": run_small_signal,
    "large_signal": run_large_signal, "blocking": run_blocking,
}


def _finish(scene: Scene, work: Path, results: dict, source: dict | None, command: list[str] | None) -> dict:
    """``summary.json``: the results, every file of the run, the parameters and the provenance."""
    summary = {"scene": scene.name, "analysis": scene.analysis.kind, **results,
               "files": sorted(p.name for p in work.iterdir()), "parameters": scene.to_dict(),
               "provenance": provenance(source, command)}
    report.write_summary(work / "summary.json", summary)
    return summary


def run_scene(scene: Scene, out: str | Path, source: dict[str, Any] | None = None,
              command: list[str] | None = None) -> dict:
    """Run ``scene`` and write ``summary.json`` plus the job's data and plots into ``out``, atomically.

    ``out`` is checked before solving (:class:`dynsim.report.OutputDir`: new, empty, or an earlier dynsim
    output, which the new run replaces as a whole). ``source`` and ``command`` are recorded in
    ``summary.json`` key ``provenance`` (:func:`dynsim.provenance.provenance`)."""
    check_analysis_reads(scene)
    job = JOBS[scene.analysis.kind]
    with report.OutputDir(out) as work:
        return _finish(scene, work, job(scene, work), source, command)


def run_crosscheck(scene: Scene, out: str | Path, timeout_s: float = 900.0, source: dict[str, Any] | None = None,
                   command: list[str] | None = None, log: Callable[[str], None] | None = None) -> dict:
    """IDA against ngspice on the same scene: both traces, deviations, ``summary.json`` key ``crosscheck``.

    ``timeout_s`` bounds the ngspice run (a run estimated to exceed it is refused before it starts); ``log``
    receives the estimate. Output as :func:`run_scene`."""
    from .analysis.crosscheck import crosscheck

    check_analysis_reads(scene)
    with report.OutputDir(out) as work:
        c = crosscheck(scene, timeout_s=timeout_s, log=log)
        return _finish(scene, work, _crosscheck_files(scene, c, work), source, command)


def _crosscheck_files(scene: Scene, c, out: Path) -> dict:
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
    return {"analysis": "crosscheck", "crosscheck": c.summary(), "files": files}
