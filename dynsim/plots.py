"""Plots. matplotlib is imported inside each function, never at import time. Each takes ``ax=`` and
returns the figure; without ``ax`` it makes one with pyplot. The library never chooses a matplotlib
backend (that is the user's, or the CLI's: ``dynsim.cli`` selects Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _axes(ax=None):
    if ax is None:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
        return fig, ax
    return ax.figure, ax


def save(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` and close it (pyplot keeps every figure it made open until closed)."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_quasistatic(result, ax=None, title: str = ""):
    """Stretch against voltage, stable branch solid, unstable dashed, EMI and snap marked."""
    import numpy as np

    fig, ax = _axes(ax)
    v, lam, stable = result.voltage_V, result.stretch, result.stable
    vk = v / 1e3
    ax.plot(np.where(stable, vk, np.nan), lam, "C0-", label="stable equilibrium")
    ax.plot(np.where(~stable, vk, np.nan), lam, "C0--", label="unstable (voltage control)")
    if result.emi is not None:
        e = result.emi
        ax.plot([e.voltage_V / 1e3], [e.stretch], "rx", ms=10, mew=2,
                label=f"EMI: {e.voltage_V:.0f} V, stretch {e.stretch:.4f}")
        if result.snap is not None and result.snap.stretch is not None:
            ax.annotate("", xy=(e.voltage_V / 1e3, result.snap.stretch), xytext=(e.voltage_V / 1e3, e.stretch),
                        arrowprops=dict(arrowstyle="->", color="r", ls=":"))
            ax.plot([e.voltage_V / 1e3], [result.snap.stretch], "ro", mfc="none",
                    label=f"snaps to stretch {result.snap.stretch:.4f}")
    ax.set_xlabel("voltage per layer [kV]")
    ax.set_ylabel("stretch lambda1 [-]")
    ax.set_title(title or "relaxed equilibrium")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def plot_blocking(result, ax=None):
    """Blocking stress against voltage at the clamp stretch."""
    fig, ax = _axes(ax)
    ax.plot(result.blocking_voltage_V / 1e3, result.blocking_stress_Pa / 1e3)
    ax.set_xlabel("voltage per layer [kV]")
    ax.set_ylabel(f"blocking stress at stretch {result.blocking_stretch:g} [kPa]")
    ax.grid(True, alpha=0.3)
    return fig


def plot_timeseries(t_s, series: dict, ax=None, xlabel: str = "time [s]"):
    """Several named time series on stacked axes (one per entry)."""
    import matplotlib.pyplot as plt

    n = len(series)
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 2.2 * n + 0.6), sharex=True, constrained_layout=True)
    axes = [axes] if n == 1 else list(axes)
    for a, (name, y) in zip(axes, series.items()):
        a.plot(t_s, y)
        a.set_ylabel(name)
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    return fig


def plot_loops(sweep, ax=None):
    """Hysteresis loops over the last period: stretch and charge against terminal voltage, per frequency.
    The loops of periodic steady states that did not converge are dashed and say so in the legend."""
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    for st in sweep.states:
        v = st.series["terminal_voltage_V"]
        ls = "-" if st.converged else "--"
        label = f"{st.f_Hz:.3g} Hz" + ("" if st.converged else f" (not converged in {st.periods} periods)")
        a1.plot(np.r_[v, v[:1]], np.r_[st.series["stretch"], st.series["stretch"][:1]], ls=ls, label=label)
        a2.plot(np.r_[v, v[:1]], np.r_[st.series["charge_C"], st.series["charge_C"][:1]], ls=ls)
    a1.set_xlabel("terminal voltage [V]")
    a1.set_ylabel("stretch [-]")
    a2.set_xlabel("terminal voltage [V]")
    a2.set_ylabel("charge [C]")
    a1.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    return fig


def mark_resonances(fig, resonances: list[dict], f_Hz) -> None:
    """Dotted vertical lines at the natural frequencies of ``resonances`` (``{f_Hz, quality_factor}`` dicts,
    e.g. ``meta["resonances"]`` of a small-signal response) inside the plotted band ``f_Hz``, on every axis
    of ``fig``, labelled with frequency and Q."""
    for r in resonances:
        if f_Hz[0] <= r["f_Hz"] <= f_Hz[-1]:
            for ax in fig.axes:
                ax.axvline(r["f_Hz"], color="0.5", ls=":", lw=1)
            fig.axes[0].annotate(f"{r['f_Hz']:.4g} Hz, Q {r['quality_factor']:.3g}", (r["f_Hz"], 1.0),
                                 xycoords=("data", "axes fraction"), xytext=(3, -10), textcoords="offset points",
                                 fontsize=7, color="0.3")
