"""Blocking-force bandwidth against electrode sheet resistance (seed Sec. VI: a flat blocking force to about
600 Hz needs a low electrode RC).

    .venv/bin/python examples/blocking_force.py [OUT_DIR]

Writes OUT_DIR/blocking_force.png: the normalized blocking force for several sheet resistances (small signal,
with large-signal points for one of them), and the -3 dB bandwidth against sheet resistance beside the RC-line
estimate 2.608 / (2 pi R C).
"""

import sys
from pathlib import Path

import numpy as np

from dynsim import builtin
from dynsim.analysis.blocking import blocking_force


def main(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    base = builtin.load("cnt_blocking").replace(analysis={"f_stop_Hz": 1e5})
    R_sq = np.geomspace(1e4, 1e8, 9)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    bw, est = [], []
    for k, r in enumerate(R_sq):
        b = blocking_force(base.replace(electrodes={"sheet_resistance_ohm_per_sq": float(r)}), large=(k == 4))
        bw.append(b.bandwidth_3db_Hz or np.nan)
        est.append(b.line_bandwidth_3db_Hz)
        a1.semilogx(b.small_signal.f_Hz, b.small_signal.dB, label=f"{r:.0e} ohm/sq")
        if b.large_signal is not None:
            ls = b.large_signal
            a1.semilogx(ls.f_Hz, ls.dB, "ko", mfc="none", label="large signal (1 %)")
            if not ls.converged.all():  # periodic steady states that did not converge: say so
                a1.semilogx(ls.f_Hz[~ls.converged], ls.dB[~ls.converged], "rx", ms=9, mew=2, label="not converged")
    a1.axhline(-3, color="k", ls=":", lw=1)
    a1.set_xlabel("frequency [Hz]")
    a1.set_ylabel("blocking force / DC [dB]")
    a1.set_ylim(-20, 2)
    a1.legend(fontsize=7)
    a1.grid(True, which="both", alpha=0.3)
    a2.loglog(R_sq, bw, "o-", label="dynsim (64-segment line + 10 ohm source)")
    a2.loglog(R_sq, est, "k--", label="RC line: 2.608 / (2 pi R C)")
    a2.axhline(600, color="r", ls=":", lw=1, label="600 Hz (seed: flapping wing)")
    a2.set_xlabel("sheet resistance at the clamped stretch [ohm/sq]")
    a2.set_ylabel("-3 dB bandwidth [Hz]")
    a2.legend(fontsize=8)
    a2.grid(True, which="both", alpha=0.3)
    fig.savefig(out / "blocking_force.png", dpi=120)
    ok = [r for r, f in zip(R_sq, bw) if f >= 600]
    print(f"sheet resistance that keeps the blocking force flat (-3 dB) to 600 Hz: <= {max(ok):.1e} ohm/sq"
          if ok else "no sheet resistance on the grid reaches 600 Hz")
    for r, f, e in zip(R_sq, bw, est):
        print(f"  R_sq {r:9.2e} ohm/sq: bandwidth {f:10.1f} Hz (RC-line estimate {e:10.1f} Hz)")
    print(f"wrote {out}/blocking_force.png")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples"))
