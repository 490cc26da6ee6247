"""Frequency sweep by transients: the VHB 4910 membrane of ``vhb_sine`` held at its relaxed 2 kV equilibrium and
driven by a 100 V sine, one transient per drive frequency (dynsim.sweep over ``drive.frequency_Hz``, zipped
with ``analysis.t_end_s`` and ``analysis.output_points`` so that every point integrates whole periods long
enough for the start transient to decay), against the small-signal response of the same scene.

    .venv/bin/python examples/frequency_sweep.py [OUT_DIR]

Each point's stretch amplitude at the drive frequency is read from its own ``timeseries.csv`` over the last
periods; a 5 % drive about the bias is nearly linear, so it follows amplitude x |stretch / V|
from the linearised model (viscoelastic lag at low frequency, the membrane resonance, then the roll-off).
Writes OUT_DIR/frequency_sweep/ (the sweep) and OUT_DIR/frequency_sweep.png; prints the table. Run it again
and the transients are reused.
"""

import sys
from pathlib import Path

import numpy as np

import dynsim
from dynsim import builtin
from dynsim.analysis.frequency import small_signal
from dynsim.sweep import Axis
from dynsim.sweep_plots import plot_scalar

SETTLE_S = 0.25  # about ten decay times of the membrane resonance (Q ~ 17 at ~210 Hz: Q / (pi f) ~ 25 ms)
PERIODS, SAMPLES, LAST = 40, 32, 10  # at least PERIODS periods, samples per period, periods measured at the end
AMPLITUDE_V = 100.0


def stretch_amplitude(point) -> float:
    """The stretch's component at the drive frequency over the last LAST periods (a lock-in: the projection
    on sin and cos over whole periods, blind to the bias and, mostly, to what is left of the start transient)."""
    data = np.genfromtxt(point.path / "timeseries.csv", delimiter=",", names=True)
    t, x = data["time_s"][-LAST * SAMPLES:], data["stretch"][-LAST * SAMPLES:]
    w = 2 * np.pi * point.point.values["drive.frequency_Hz"]
    return float(np.hypot(2 * np.mean(x * np.sin(w * t)), 2 * np.mean(x * np.cos(w * t))))


def main(out: Path) -> None:
    import matplotlib.pyplot as plt

    # uniform rows: the lock-in below projects on whole periods of equally spaced samples
    base = builtin.load("vhb_sine").replace(drive={"amplitude_V": AMPLITUDE_V},
                                            initial={"kind": "biased_equilibrium"},
                                            analysis={"output_grid": "uniform"})
    f = np.geomspace(5.0, 1000.0, 12)
    periods = [max(PERIODS, int(np.ceil(SETTLE_S * x))) for x in f]
    grid = {"drive.frequency_Hz": Axis("drive.frequency_Hz", tuple(float(x) for x in f), "log"),
            "analysis.t_end_s": [n / x for n, x in zip(periods, f)],
            "analysis.output_points": [n * SAMPLES + 1 for n in periods]}
    result = dynsim.sweep(base, grid, out=out / "frequency_sweep", zip=True)
    amp = np.array([stretch_amplitude(p) if p.status == "ok" else np.nan for p in result.points])

    linear = builtin.load("vhb_sine").replace(analysis={"kind": "small_signal", "f_start_Hz": 2.0, "f_stop_Hz": 2000.0,
                                    "frequency_points": 300, "transfer_functions": ["stretch"]})
    ss = small_signal(linear, names=["stretch"])["stretch"]

    fig = plot_scalar(result, "drive.frequency_Hz", amp, label=f"transients (>= {PERIODS} periods and "
                      f"{SETTLE_S:g} s each)", ls="none", logy=True)
    ax = fig.axes[0]
    ax.plot(ss.f_Hz, AMPLITUDE_V * ss.magnitude, "k-", lw=1, label="small signal x amplitude")
    ax.set_ylabel(f"stretch amplitude at {AMPLITUDE_V:g} V drive [-]")
    ax.legend(fontsize=8)
    fig.savefig(out / "frequency_sweep.png", dpi=120)
    plt.close(fig)
    lin = np.interp(np.log(f), np.log(ss.f_Hz), AMPLITUDE_V * ss.magnitude)
    for fi, a, b, p in zip(f, amp, lin, result.points):
        note = "" if p.status == "ok" else f"  failed: {p.error['message']}"
        print(f"  {fi:8.2f} Hz: stretch amplitude {a:.4e} (small signal {b:.4e}, ratio {a / b:.3f}){note}")
    for r in ss.meta["resonances"]:
        print(f"  resonance of the linear model: {r['f_Hz']:.2f} Hz, Q {r['quality_factor']:.1f}")
    print(f"wrote {out}/frequency_sweep.png and {out}/frequency_sweep/sweep.csv")


if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")  # a script's choice, never the library's
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples"))
