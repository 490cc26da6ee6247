"""Plots of a driven actuator's energy (issue 10 item 4): the V-Q and F-x loops, the loss breakdown and the
switching waveforms. matplotlib is imported inside each function; the backend is never chosen here."""

from __future__ import annotations

import numpy as np


def _fig(ncols: int = 1, width: float = 6.4):
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=(width, 4.4), constrained_layout=True, squeeze=False)


def plot_loops(result, cycles: list):
    """The actuator's terminal V-Q loop and the load's F-x loop of each cycle (MODEL.md section 9)."""
    fig, axes = _fig(2, 10.0)
    ax_vq, ax_fx = axes[0]
    t, q, v = result.t, result["charge_C"], result["terminal_voltage_V"]
    mech = result.system.mech
    F = result["load_stress_Pa"] * mech.face_area
    x = mech.mode.multiplicity * mech.L0 * result["stretch"]
    for k, cy in enumerate(cycles):
        idx = (t >= cy.start_s) & (t <= cy.stop_s)
        # a path that does not return to its start (a run without a period, a film still creeping) is not a
        # loop: its integral is the energy along the path, and the label says so
        qi, xi = q[idx], x[idx]
        closed = abs(qi[-1] - qi[0]) <= 0.01 * max(np.ptp(qi), 1e-300) and \
            abs(xi[-1] - xi[0]) <= 0.01 * max(np.ptp(xi), 1e-300)
        name = f"cycle {k + 1}" if closed else f"{cy.start_s * 1e3:.3g}-{cy.stop_s * 1e3:.3g} ms (open path)"
        ax_vq.plot(qi * 1e6, v[idx] / 1e3, lw=1, label=f"{name}: int v dQ = {cy.vq_loop_area_J * 1e3:.3g} mJ")
        ax_fx.plot(xi * 1e3, F[idx], lw=1, label=f"{name}: int F dx = {cy.fx_loop_area_J * 1e3:.3g} mJ")
    ax_vq.set_xlabel("charge [uC]")
    ax_vq.set_ylabel("terminal voltage [kV]")
    ax_vq.set_title("V-Q at the terminals (area: electrical energy in)")
    ax_fx.set_xlabel("load displacement m L0 lambda [mm]")
    ax_fx.set_ylabel("load force [N]")
    ax_fx.set_title("F-x of the load (area: work on the load)")
    for ax in (ax_vq, ax_fx):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return fig


def plot_loss_breakdown(mean_losses: dict, drawn_J: float, returned_J: float):
    """Where the energy drawn per cycle goes: each loss as a bar [uJ] labelled with its share of the energy
    drawn; the energy returned in the title."""
    fig, axes = _fig(1, 7.5)
    ax = axes[0][0]
    items = sorted(((k.removesuffix("_J"), v) for k, v in mean_losses.items()), key=lambda kv: kv[1])
    names = [k for k, _ in items]
    vals = np.array([v for _, v in items]) * 1e6
    bars = ax.barh(names, vals, color="C3")
    for b, v in zip(bars, vals):
        share = v * 1e-6 / drawn_J if drawn_J > 0 else float("nan")
        ax.annotate(f" {100 * share:.2g} %", (b.get_width(), b.get_y() + b.get_height() / 2), va="center",
                    fontsize=8)
    ax.set_xlabel("loss per actuation cycle [uJ]")
    ax.set_title(f"drawn {drawn_J * 1e3:.4g} mJ, returned {returned_J * 1e3:.4g} mJ per cycle "
                 f"({100 * returned_J / drawn_J:.3g} %)" if drawn_J > 0 else "losses per cycle")
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def plot_switching(result, window_s: tuple[float, float] | None = None, signals: tuple[str, ...] = ()):
    """The tab voltage, the circuit's inductor currents (or ``signals``) and the switch states over a window
    (default: the first 40 transitions, at least 1 % of the run)."""
    import matplotlib.pyplot as plt

    from .circuit.elements import Inductor

    c = result.system.circuit
    t = result.t
    if window_s is None:
        times = sorted(tt for log in result.solution.switch_log.values() for tt, _ in log if tt > 0)
        stop = times[min(40, len(times) - 1)] if times else t[-1]
        window_s = (0.0, max(stop, 0.01 * t[-1]))
    idx = (t >= window_s[0]) & (t <= window_s[1])
    sigs = list(signals) or [f"i({el.name})" for el in c.elements if isinstance(el, Inductor)]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True, constrained_layout=True)
    axes[0].plot(t[idx] * 1e3, result["terminal_voltage_V"][idx], lw=1)
    axes[0].set_ylabel("tab voltage [V]")
    for s in sigs:
        axes[1].plot(t[idx] * 1e3, result.signal(s)[idx], lw=1, label=s)
    axes[1].set_ylabel("current [A]")
    axes[1].legend(fontsize=7)
    sw = result.switch_states()
    for k, name in enumerate(c.switch_index):
        axes[2].step(t[idx] * 1e3, sw[idx, c.switch_index[name]] * 0.8 + k, where="post", lw=1, label=name)
    axes[2].set_yticks(range(len(c.switch_index)), list(c.switch_index))
    axes[2].set_xlabel("time [ms]")
    axes[2].set_title("switch states (high: on)", fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig
