"""What the Newton matrix's half-bandwidth costs dynsim's compiled path (a benchmark-only monkeypatch,
:mod:`band_patch`): at N = 512 and 4096 the band LU's triangular solve is the largest single item of a step
(``perf``: SUNDlsMat_bandGBTRS 33-43 %), and its cost grows with the stored bandwidth.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_band.py --rounds 7

Each (scene, N, rtol, half-bandwidth) runs ``Simulation.run`` and reads the stretch and the current; errors
against bench_work_precision's reference; the rounds interleave every configuration; minimum over rounds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))
from band_patch import half_bandwidth  # noqa: E402
from bench_work_precision import Case, Reference, errors  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=["reference:512", "vhb_sine:512", "reference:4096"])
    ap.add_argument("--bands", type=int, nargs="*", default=[None, 1, 2])
    ap.add_argument("--rtols", type=float, nargs="*", default=[1e-3, 1e-4, 1e-5])
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    print("| scene | N | rtol | half-bandwidth | time [s] (min) | steps | residuals | Jacobians | stretch error | "
          "current error |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for spec in a.cases:
        name, N = spec.split(":")
        case = Case(name, int(N), ledger=False)
        ref = Reference(case) if int(N) <= 512 else None
        default = case.sim.system.newton_band
        cfg = [(r, b or default) for r in a.rtols for b in a.bands]
        runs = {c: case.dynsim(c[0], "compiled") for c in cfg}
        best, out = {}, {}
        for k in range(a.rounds + 1):
            for c in cfg:
                with half_bandwidth(c[1]):
                    t0 = time.perf_counter()
                    out[c] = runs[c]()
                    w = time.perf_counter() - t0
                if k:  # the first round warms up
                    best[c] = min(best.get(c, w), w)
        for c in cfg:
            t, o, st = out[c]
            e = errors(t, o, ref) if ref is not None else None
            tag = f"{c[1]} (dynsim's)" if c[1] == default else str(c[1])
            print(f"| {name} | {N} | {c[0]:.0e} | {tag} | {best[c]:.4f} | {st['steps']} | "
                  f"{st['residual_evaluations']} | {st['jacobian_evaluations']} | "
                  f"{'- | -' if e is None else f'{e[0]:.2e} | {e[1]:.2e}'} |",
                  flush=True)


if __name__ == "__main__":
    main()
