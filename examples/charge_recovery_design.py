"""Charge-recovery design study (issue 10): a bidirectional buck-boost on one VHB actuator, its inductance and
peak current swept, with the electrodes' stretch-dependent sheet resistance on (percolating CNT law) and off
(the same rest resistance, constant).

    .venv/bin/python examples/charge_recovery_design.py [OUT_DIR]

Each point is one 100 Hz actuation cycle (a 0 -> 2 kV trapezoid reference with 2 ms edges) of the film
behind the converter, actuator and circuit solved in one DAE (dynsim.switched); the efficiencies come from
the energy ledger (dynsim.efficiency). Writes OUT_DIR/charge_recovery/ (the sweep: points, sweep.csv) and
OUT_DIR/charge_recovery.png: the round-trip efficiency map over inductance and peak current for both
electrode laws, and the loss breakdown of the best point. Run it again and every point is reused.

What to look for: a larger inductance at the same peak current stores more per pulse (fewer pulses, fewer
switch and diode conduction losses per joule); a larger peak current raises the I**2 R losses in the
switches, the winding and, above all, the electrode line (the tab sits a current times the line
resistance above the film, so the controller stops each pulse early). The percolating electrode's
resistance rises as the film expands, which is what the electrodes cost.
"""

import sys
from pathlib import Path

import numpy as np

import dynsim
from dynsim.scene import Scene

BASE = {
    "scene": {"name": "charge_recovery", "description": "VHB film (prestretch 3) on a bidirectional buck-boost"},
    "device": {"mode": "equibiaxial", "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
    "elastomer": {"preset": "VHB4910_Wang2016"},
    "electrodes": {"preset": "cnt_mat", "sheet_resistance_ohm_per_sq": 1e3, "density_ratio": 1.5},
    "load": {"prestretch": 3.0},
    "driver": {"topology": "buck_boost", "storage_V": 2500.0,
               "reference": {"waveform": "square", "bias_V": 1000.0, "amplitude_V": 1000.0,
                             "frequency_Hz": 100.0, "rise_s": 2e-3}},
    "analysis": {"kind": "transient", "t_end_s": 0.01, "segments": 4, "rtol": 1e-6},
}
INDUCTANCE_H = [2e-3, 5e-3, 10e-3, 20e-3]
PEAK_A = [0.02, 0.04, 0.08]


def main(out: Path) -> None:
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    base = Scene.from_dict(BASE)
    grid = {"electrodes.law": ["percolation", "constant"], "driver.inductance_H": INDUCTANCE_H,
            "driver.peak_current_A": PEAK_A}
    result = dynsim.sweep(base, grid, out=out / "charge_recovery")
    law = np.array(result.table()["electrodes.law"])
    L = np.array(result.column("driver.inductance_H"), float)
    I = np.array(result.column("driver.peak_current_A"), float)
    eta = np.array(result.column("efficiency.mean.round_trip_efficiency"), float)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    for ax, which in zip(axes[:2], ("percolation", "constant")):
        m = law == which
        Z = np.full((len(PEAK_A), len(INDUCTANCE_H)), np.nan)
        for l_, i_, e_ in zip(L[m], I[m], eta[m]):
            Z[PEAK_A.index(i_), INDUCTANCE_H.index(l_)] = e_
        im = ax.pcolormesh(np.array(INDUCTANCE_H) * 1e3, np.array(PEAK_A) * 1e3, Z, shading="nearest",
                           vmin=np.nanmin(eta), vmax=np.nanmax(eta), cmap="viridis")
        mid = 0.5 * (np.nanmin(eta) + np.nanmax(eta))
        for (r, c), e_ in np.ndenumerate(Z):  # dark text on viridis' light end, white on its dark end
            ax.annotate(f"{e_:.3f}", (INDUCTANCE_H[c] * 1e3, PEAK_A[r] * 1e3), ha="center", va="center",
                        color="k" if e_ > mid else "w", fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("inductance [mH]")
        ax.set_ylabel("peak current [mA]")
        ax.set_title(f"round-trip efficiency, electrodes: {which}", fontsize=10)
        fig.colorbar(im, ax=ax)
    best = int(np.nanargmax(eta))
    cols = [c for c in result.table() if c.startswith("efficiency.mean.losses_J.")]
    names = [c.split(".")[-1].removesuffix("_J") for c in cols]
    zero = np.ones(len(cols), bool)
    for k, which in enumerate(("percolation", "constant")):
        j = int(np.flatnonzero((law == which) & (L == L[best]) & (I == I[best]))[0])
        vals = np.array([result.column(c)[j] * 1e6 for c in cols])
        zero &= vals <= 0.0
        axes[2].barh(np.arange(len(cols)) + 0.4 * k, vals, height=0.4, label=f"{which} electrodes")
    # a loss of 0 has no bar on the log axis: say so in its label
    axes[2].set_yticks(np.arange(len(cols)) + 0.2, [n + " (0)" if z else n for n, z in zip(names, zero)])
    axes[2].set_xscale("log")
    axes[2].set_xlabel("loss per cycle [uJ]")
    axes[2].set_title(f"losses at L = {L[best] * 1e3:g} mH, {I[best] * 1e3:g} mA", fontsize=10)
    axes[2].legend(fontsize=8)
    fig.savefig(out / "charge_recovery.png", dpi=120)
    print(f"{'law':12s} {'L [mH]':>7s} {'I_pk [mA]':>9s} {'charging':>9s} {'recovery':>9s} {'round trip':>10s}"
          f" {'electrode loss [uJ]':>20s}")
    charging = result.column("efficiency.mean.charging_efficiency")
    recovery = result.column("efficiency.mean.recovery_efficiency")
    el_loss = result.column("efficiency.mean.losses_J.electrode_J")
    for j in range(len(L)):
        print(f"{law[j]:12s} {L[j] * 1e3:7.3g} {I[j] * 1e3:9.3g} {charging[j]:9.4f} {recovery[j]:9.4f} "
              f"{eta[j]:10.4f} {el_loss[j] * 1e6:20.4g}")
    print(f"wrote {out / 'charge_recovery.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("."))
