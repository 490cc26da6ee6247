"""Weibull plot of a proof-test Monte Carlo (seed Fig. 8 style): ``ln(-ln(1 - F))`` against ``ln E``.

matplotlib is imported inside the function; without ``ax`` the figure is a bare
:class:`matplotlib.figure.Figure` (not registered with pyplot), so the library touches no global state and
never chooses a backend.
"""

from __future__ import annotations

import numpy as np

from .population import weibull_cdf
from .proof import MonteCarloResult, weibull_coordinates
from .spec import BreakdownSpec

_MV = 1e6  # V/m per V/um


def weibull_plot(result: MonteCarloResult, spec: BreakdownSpec | None = None, area_m2: float | None = None,
                 thickness_m: float | None = None, stretch: float = 1.0, ax=None, title: str = ""):
    """Breakdown fields before and after the proof test on Weibull axes; returns the figure.

    Parameters
    ----------
    result : MonteCarloResult
        From :func:`dynsim.breakdown.proof.monte_carlo`.
    spec, area_m2, thickness_m, stretch : optional
        With ``spec`` and ``area_m2``, the model laws are drawn too: the Weibull law before and the
        truncated law after (over the survivors' mean active area).
    ax : matplotlib Axes, optional
        Draw into it; otherwise a new figure.
    """
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.4), layout="constrained")
        ax = fig.add_subplot()
    fig = ax.figure
    x, y = weibull_coordinates(result.breakdown_field_before_V_per_m / _MV)
    ax.plot(x, y, "C0o", ms=3, label=f"before proof test ({x.size} devices)")
    if result.breakdown_field_after_V_per_m.size:
        xa, ya = weibull_coordinates(result.breakdown_field_after_V_per_m / _MV)
        ax.plot(xa, ya, "C1s", ms=3, label=f"after proof test ({xa.size} survivors)")
    ep = result.proof_field_V_per_m
    ax.axvline(np.log(ep / _MV), color="0.5", ls=":", label=f"proof field {ep / _MV:.4g} V/um")
    if spec is not None and area_m2 is not None:
        lo = min(result.breakdown_field_before_V_per_m.min(), ep)
        hi = max(result.breakdown_field_before_V_per_m.max(),
                 result.breakdown_field_after_V_per_m.max() if result.breakdown_field_after_V_per_m.size else 0.0)
        e = np.geomspace(lo, hi, 200)
        f = weibull_cdf(spec, area_m2, e, thickness_m, stretch)
        ok = (f > 0) & (f < 1)
        ax.plot(np.log(e[ok] / _MV), np.log(-np.log1p(-f[ok])), "C0-", lw=1, label="Weibull law")
        if result.active_area_after_m2.size:
            ea = e[e > ep]
            fa = weibull_cdf(spec, float(result.active_area_after_m2.mean()), ea, thickness_m, stretch, ep)
            ok = (fa > 0) & (fa < 1)
            ax.plot(np.log(ea[ok] / _MV), np.log(-np.log1p(-fa[ok])), "C1-", lw=1, label="truncated Weibull law")
    ax.set_xlabel("ln(E / (1 V/um))")
    ax.set_ylabel("ln(-ln(1 - F))")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def plot_proof_runs(results: list, ax=None):
    """Seed Fig. 13: the terminal current with its spikes, the voltage and the strain against time over the
    runs of a proof test (runs end to end; each spike marked). Returns the figure (pyplot is not used)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 7.0), constrained_layout=True)
    axes = fig.subplots(3, 1, sharex=True)
    offset = 0.0
    for k, r in enumerate(results):
        t = r.t + offset
        axes[0].plot(t * 1e3, r["current_A"] * 1e3, lw=0.8, color=f"C{k % 10}")
        axes[1].plot(t * 1e3, r["terminal_voltage_V"] / 1e3, lw=1, color=f"C{k % 10}", label=f"run {k + 1}")
        axes[2].plot(t * 1e3, (r["stretch"] / r["stretch"][0] - 1.0) * 100, lw=1, color=f"C{k % 10}")
        spikes = (r.solution.breakdown or {}).get("spikes", [])
        if spikes:  # each spike's peak at the channel (nanoseconds: between the rows)
            axes[0].plot([(sp["time_s"] + offset) * 1e3 for sp in spikes],
                         [sp["peak_current_A"] * 1e3 for sp in spikes], "r.", ms=3,
                         label="spike peaks (channel)" if k == 0 else None)
        offset = float(t[-1])
    axes[0].set_ylabel("terminal current [mA]")
    axes[0].set_yscale("symlog", linthresh=1e-3)
    axes[0].set_title("terminal current and the breakdown spikes' peak currents over the runs", fontsize=9)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    axes[1].set_ylabel("terminal voltage [kV]")
    axes[1].legend(fontsize=7)
    axes[2].set_ylabel("actuation strain [%]")
    axes[2].set_xlabel("time, runs end to end [ms]")
    for ax_ in axes:
        ax_.grid(True, alpha=0.3)
    return fig
