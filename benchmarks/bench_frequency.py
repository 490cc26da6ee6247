"""Small-signal sweep against a transient periodic-steady-state sweep and ngspice .ac (issue 5).

    .venv/bin/python benchmarks/bench_frequency.py [--points 200] [--transient-points 200] [--repeats 3]

Scene: benchmarks/reference.py at N = 64 (1500 V bias; the transient view uses a 15 V sine on it), a
200-point log grid from 10 Hz to 10 kHz. Timed in one run: dynsim's small-signal sweep (linearization and
one sparse LU per frequency), the same grid by periodic steady state of the full DAE, and ngspice .ac on the
exported deck including writing the netlist and ngspice's netlist load, operating point and sweep. Medians
of repeats; results appended to benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import timed  # noqa: E402
from reference import reference_scene  # noqa: E402

from dynsim.analysis.frequency import large_signal, small_signal  # noqa: E402
from dynsim.plan import planned_system  # noqa: E402
from dynsim.spice.export import small_signal_deck  # noqa: E402
from dynsim.spice.ngspice import run_ngspice  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--transient-points", type=int, default=200, help="frequencies of the transient sweep")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--N", type=int, default=64)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("RESULTS.md"))
    a = ap.parse_args(argv)
    scene = reference_scene(a.N, 1e-8).replace(
        drive={"amplitude_V": 15.0}, analysis={"f_start_Hz": 10.0, "f_stop_Hz": 1e4, "frequency_points": a.points})
    f = np.geomspace(10.0, 1e4, a.points)
    names = ["stretch", "current_A"]
    t_ss, ss = timed(lambda: small_signal(scene, f, names), a.repeats)

    def ngspice_ac():
        deck = small_signal_deck(planned_system(scene), 10.0, 1e4, int(round((a.points - 1) / 3)))
        return run_ngspice(deck).plot("AC")

    t_ng, ac = timed(ngspice_ac, a.repeats)
    f_ng = ac["frequency"].real
    ss_ng = small_signal(scene, f_ng, names)
    dev_ng = max(np.max(np.abs(ac["v(lam)"] / ss_ng["stretch"].data - 1)),
                 np.max(np.abs(-ac["i(vsrc)"] / ss_ng["current_A"].data - 1)))
    f_tr = np.geomspace(10.0, 1e4, a.transient_points)
    t0 = time.perf_counter()
    ls = large_signal(scene.replace(analysis={"periodic_tol": 1e-5}), f_tr)
    t_tr = time.perf_counter() - t0
    ss_tr = small_signal(scene, f_tr, names)
    dev_tr = max(np.max(np.abs(ls.fundamental(n, "").data / ss_tr[n].data - 1)) for n in names)
    periods = [s.periods for s in ls.states]
    t_tr_full = t_tr * a.points / a.transient_points
    lines = [
        "## Frequency response: small signal against transient and ngspice .ac (issue 5)", "",
        f"Command: `.venv/bin/python benchmarks/bench_frequency.py {' '.join(sys.argv[1:])}`".rstrip(), "",
        f"Scene `benchmarks/reference.py`, N = {a.N}, 1500 V bias, {a.points} log-spaced frequencies 10 Hz - 10 kHz. "
        f"Median of {a.repeats} runs (the transient sweep once).", "",
        "| method | points | wall time [s] | time / small signal | max deviation from small signal |",
        "|---|---|---|---|---|",
        f"| dynsim small signal (N = {a.N}: {'stacked dense solves' if a.N + 3 <= 200 else 'one sparse LU per frequency'}) | {a.points} | {t_ss:.4f} | 1 | - |",
        f"| ngspice .ac, incl. netlist write + load + .op | {len(f_ng)} | {t_ng:.4f} | {t_ng / t_ss:.1f} | {dev_ng:.1e} |",
        f"| dynsim periodic steady state (15 V sine, tol 1e-5) | {a.transient_points} | {t_tr:.2f} | "
        f"{t_tr_full / t_ss:.0f} (per {a.points} points) | {dev_tr:.1e} |", "",
        f"Periods to steady state: median {int(np.median(periods))}, max {max(periods)}; "
        f"not converged within max_periods at {sum(not s.converged for s in ls.states)} frequencies.", "",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    old = a.out.read_text() if a.out.exists() else "# Benchmark results\n\n"
    marker = "## Frequency response"
    if marker in old:
        head = old[: old.index(marker)]
        after = old[old.index(marker):]
        nxt = after.find("\n## ", 1)
        old = head + (after[nxt + 1:] if nxt >= 0 else "")
    a.out.write_text(old.rstrip() + "\n\n" + text)


if __name__ == "__main__":
    main()
