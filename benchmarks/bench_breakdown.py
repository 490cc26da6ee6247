"""Soft breakdown in the DAE (issue 11): a run with 1000+ spikes (time per breakdown event, and the overhead per
spike against the same run without breakdown), and 1000-device Monte Carlo proof tests.

    .venv/bin/python benchmarks/bench_breakdown.py              # about 4-5 min on 2 shared cores
    .venv/bin/python benchmarks/bench_breakdown.py --quick      # one repeat, 200 devices

The run: the scene of tests/test_breakdown_dae.py::test_a_run_with_1000_spikes, a clamped 5 x 5 cm film
(50 um, eps_r 3, stretch 1) behind 2 segments of a 1 kOhm/sq electrode, a staircase drive of ten 500 V steps
of 0.1 ms (20 us rises) through 1 kOhm, weak spots E0 60 MV/m, beta 8, seed 11, cleared area 1e-8 m^2 per
spike, rtol 1e-6, 1 ms. Each spike is a root (its segment's weakest intact spot), a restart with a channel
of 100 ohm, a clearing root on the channel's energy quadrature and a restart without it. The same scene with
``breakdown.enabled = false`` is the baseline; both are timed in interleaved rounds (medians), whole
``Simulation(scene).run()`` calls (the system is built once, outside the timing). Overhead per spike:
(time with breakdown - time without) / spikes.

The Monte Carlo: :func:`dynsim.breakdown.proof.monte_carlo` with the scene's ``[breakdown]`` law, 1000 devices
of the run's device (2 segments) to the run's peak true field, and 1000 devices of 1 cm^2 in 16 segments to
90 MV/m (docs/breakdown.md's example), medians of repeats.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's dynsim, not an installed one
from common import interleaved, timed  # noqa: E402

from dynsim.breakdown.proof import ClampedDevice, monte_carlo  # noqa: E402
from dynsim.scene import Scene  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402

H, EPS_R, LENGTH = 50e-6, 3.0, 0.05
BREAKDOWN = {"E0_V_per_m": 60e6, "beta": 8.0, "seed": 11, "cleared_area_m2": 1e-8}
STAIR = {"waveform": "staircase", "step_V": 500.0, "step_duration_s": 1e-4, "steps": 10, "rise_s": 2e-5,
         "series_resistance_ohm": 1e3}


def scene(enabled: bool) -> Scene:
    """The clamped film of test_a_run_with_1000_spikes, with or without its weak-spot population."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": H, "length_m": LENGTH, "width_m": LENGTH},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": EPS_R},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e3},
        "load": {"kind": "clamp", "stretch": 1.0},
        "drive": STAIR,
        "breakdown": {"enabled": enabled, **BREAKDOWN} if enabled else {"enabled": False},
        "analysis": {"kind": "transient", "t_end_s": 1e-3, "segments": 2, "rtol": 1e-6},
    })


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat, 200 devices")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    devices = 200 if args.quick else 1000
    t_start = time.perf_counter()

    sims = {k: Simulation(scene(k)) for k in (False, True)}
    (t_off, r_off), (t_on, r_on) = interleaved([("off", sims[False].run), ("on", sims[True].run)], repeats)
    bd = r_on.solution.breakdown
    spikes = bd["spikes"]
    n = len(spikes)
    hard = sum(1 for sp in spikes if sp["hard"])
    led = r_on.ledger()
    print(f"## A run with {n} spikes (medians of {repeats} interleaved rounds)\n")
    print("| run | time [s] | spikes | steps | restarts | residuals | Jacobians | per spike [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, t, r in (("without breakdown", t_off, r_off), ("with breakdown", t_on, r_on)):
        s = r.stats
        per = f"{t / n * 1e3:.2f}" if r is r_on else ""
        print(f"| {name} | {t:.3f} | {n if r is r_on else 0} | {s['steps']} | {s.get('restarts', 0)} | "
              f"{s['residual_evaluations']} | {s['jacobian_evaluations']} | {per} |")
    extra = {k: r_on.stats[k] - r_off.stats.get(k, 0) for k in ("steps", "residual_evaluations",
                                                                "jacobian_evaluations")}
    print(f"\nOverhead per spike: {(t_on - t_off) / n * 1e3:.2f} ms; per spike {extra['steps'] / n:.1f} extra steps, "
          f"{extra['residual_evaluations'] / n:.1f} residuals, {extra['jacobian_evaluations'] / n:.1f} Jacobians "
          f"({r_on.stats.get('restarts', 0) / n:.1f} restarts). Hard breakdowns {hard}; ledger relative residual "
          f"{led['relative_residual']:.1e}; spike energy {sum(sp['energy_J'] for sp in spikes) * 1e3:.2f} mJ.\n",
          flush=True)

    sim = sims[True]
    spec = sim.system.breakdown
    pop = bd["population"]
    area = float(np.sum(pop.segment_areas_m2))
    E_peak = float(np.max(np.abs(r_on.segment_voltages_V())) / H)
    cases = [(f"the run's device: {area * 1e4:.0f} cm^2, {sim.system.N} segments", area,
              ClampedDevice(area, sim.system.N, H, EPS_R, 1.0, 1e3), E_peak),
             ("1 cm^2, 16 segments", 1e-4, ClampedDevice(1e-4, 16, H, EPS_R, 1.0, 1e3), 90e6)]
    print(f"## Monte Carlo proof test, {devices} devices (medians of {repeats})\n")
    print("| devices of | proof field [MV/m] | devices | time [s] | per device [ms] | spikes | per spike [us] "
          "| yield |")
    print("|---|---|---|---|---|---|---|---|")
    for name, a, dev, E_p in cases:
        t, mc = timed(lambda: monte_carlo(spec, a, devices, E_p, device=dev), repeats)
        k = int(np.sum(mc.spikes))
        print(f"| {name} | {E_p / 1e6:.1f} | {devices} | {t:.3f} | {t / devices * 1e3:.3f} | {k} | "
              f"{t / max(k, 1) * 1e6:.1f} | {mc.yield_fraction:.3f} |", flush=True)
    print(f"\nTotal {time.perf_counter() - t_start:.0f} s.")


if __name__ == "__main__":
    main()
