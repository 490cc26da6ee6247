"""Frequency sweep of a VHB 4910 membrane about a 2 kV bias: small signal over 200 points, large signal
(periodic steady state, 1 % amplitude) at a few frequencies on top of it.

    .venv/bin/python examples/frequency_sweep.py [OUT_DIR]

Writes OUT_DIR/frequency_sweep.png (stretch and current, both views; large-signal points that did not converge
are red crosses) and frequency_sweep.csv, and prints the resonances of the linear model (poles of the pencil
(A, M)) and each periodic steady state's convergence.
"""

import sys
import time
from pathlib import Path

import numpy as np

from dynsim import builtin
from dynsim.analysis.frequency import large_signal, small_signal


def main(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    scene = builtin.load("vhb_small_signal")
    t0 = time.perf_counter()
    ss = small_signal(scene, names=["stretch", "current_A"])
    t_ss = time.perf_counter() - t0
    f_ls = np.array([2.0, 20.0, 120.0, 200.0, 235.0, 300.0, 1000.0, 5000.0])
    t0 = time.perf_counter()
    ls = large_signal(scene.replace(analysis={"max_periods": 400}), f_ls)
    t_ls = time.perf_counter() - t0
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, constrained_layout=True)
    for col, (name, unit) in enumerate((("stretch", "1/V"), ("current_A", "A/V"))):
        ss[name].bode(ax=axes[:, col], label=f"small signal ({len(ss[name].f_Hz)} points, {t_ss:.2f} s)")
        ls.fundamental(name, unit).bode(ax=axes[:, col], label=f"large signal, 20 V ({len(f_ls)} points, {t_ls:.1f} s)",
                                        marker="o", ls="none", mfc="none")
        axes[0, col].legend(fontsize=8)
        axes[0, col].set_title({"stretch": "stretch per volt: viscoelastic lag, membrane resonance",
                                "current_A": "current per volt: capacitance, then the electrode line"}[name],
                               fontsize=9)
    fig.savefig(out / "frequency_sweep.png", dpi=120)
    ss["stretch"].to_csv(out / "frequency_sweep.csv")
    k = int(np.argmax(ss["stretch"].magnitude))
    print(f"peak of the stretch response: {ss['stretch'].dB[k]:.2f} dB re 1 1/V at {ss['stretch'].f_Hz[k]:.2f} Hz; "
          f"small signal {t_ss:.3f} s, large signal {t_ls:.1f} s")
    for r in ss["stretch"].meta["resonances"]:
        print(f"  resonance (pole pair of the linear model): {r['f_Hz']:.2f} Hz, damping ratio "
              f"{r['damping_ratio']:.4f}, Q {r['quality_factor']:.1f}")
    for st in ls.states:
        print(f"  {st.f_Hz:8.1f} Hz: periodic steady state after {st.periods} periods "
              f"(converged {st.converged}, last change {st.last_change:.1e}; start: {st.start}), "
              f"THD {st.thd('stretch'):.2e}")
    print(f"wrote {out}/frequency_sweep.png")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples"))
