"""Drive-circuit design study: the blocking-force bandwidth of the clamped CNT stack (``cnt_blocking``) over
layer thickness and electrode sheet resistance, a 4 x 4 sweep (dynsim.sweep) on the local process pool.

    .venv/bin/python examples/design_study.py [OUT_DIR]

The -3 dB bandwidth of an RC line is 2.608 / (2 pi R C) (docs/model.md, the electrode line): R is the sheet
resistance times L/W, C = n eps W L / H grows as the layers thin, so the bandwidth goes as H / R_sq and the
map's contours are lines of slope 1 in log-log. Writes OUT_DIR/design_study/ (the sweep: points, sweep.csv)
and OUT_DIR/design_study.png, and prints each point against the RC-line estimate. Run it again and every
point is reused from OUT_DIR/design_study.
"""

import sys
from pathlib import Path

import numpy as np

import dynsim
from dynsim import builtin
from dynsim.sweep_plots import plot_map, plot_scalar


def main(out: Path) -> None:
    import matplotlib.pyplot as plt

    base = builtin.load("cnt_blocking").replace(analysis={"f_stop_Hz": 1e5, "frequency_points": 120,
                                                          "large_signal_points": 1})
    grid = {"device.layer_thickness_m": "log:15e-6:60e-6:4", "electrodes.sheet_resistance_ohm_per_sq": "log:1e5:1e8:4"}
    result = dynsim.sweep(base, grid, out=out / "design_study")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    plot_map(result, "electrodes.sheet_resistance_ohm_per_sq", "device.layer_thickness_m",
             "frequency.bandwidth_3db_Hz", ax=a1, logz=True, levels=[100, 600, 3000, 20000],
             label="-3 dB blocking-force bandwidth [Hz]")
    a1.set_title("blocking bandwidth; contour 600 Hz: the flapping-wing target (seed Sec. VI)", fontsize=9)
    plot_scalar(result, "electrodes.sheet_resistance_ohm_per_sq", "frequency.bandwidth_3db_Hz", ax=a2, logy=True)
    R, est = result.column("electrodes.sheet_resistance_ohm_per_sq"), result.column("frequency.line_rc_bandwidth_3db_Hz")
    a2.plot(R, est, "k+", ms=10, label="RC line: 2.608 / (2 pi R C)")
    a2.legend(fontsize=8)
    a2.set_ylabel("-3 dB bandwidth [Hz]")
    fig.savefig(out / "design_study.png", dpi=120)
    plt.close(fig)
    bw = result.column("frequency.bandwidth_3db_Hz")
    print(f"{len(result.points)} points ({result.ran} run, {len(result.points) - result.ran} reused, "
          f"{len(result.failed)} failed)")
    for p, b, e in zip(result.points, bw, est):
        v = p.point.values
        print(f"  H {v['device.layer_thickness_m'] * 1e6:5.1f} um, R_sq {v['electrodes.sheet_resistance_ohm_per_sq']:8.2e} "
              f"ohm/sq: bandwidth {b:9.1f} Hz (RC line {e:9.1f} Hz)")
    ok = np.isfinite(bw) & (bw >= 600)
    if ok.any():
        print("designs flat to 600 Hz: " + "; ".join(
            f"H {p.point.values['device.layer_thickness_m'] * 1e6:.1f} um with R_sq "
            f"{p.point.values['electrodes.sheet_resistance_ohm_per_sq']:.1e}" for p, k in zip(result.points, ok) if k))
    print(f"wrote {out}/design_study.png and {out}/design_study/sweep.csv")


if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")  # a script's choice, never the library's
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples"))
