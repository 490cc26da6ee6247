"""Drive circuits (issue 10): dynsim's coupled switched run against ngspice at equal waveform error, and the
cycle-averaged converter against the switched one.

    .venv/bin/python benchmarks/bench_drive.py            # both parts, about 6-8 min on 2 shared cores
    .venv/bin/python benchmarks/bench_drive.py --quick    # a smaller ngspice sweep, 1 and 2 actuation cycles (2 min)
    .venv/bin/python benchmarks/bench_drive.py --part a   # only the ngspice comparison (or --part b)

(a) **dynsim against ngspice.** The VHB film of tests/test_drive_circuits.py (VHB 4910, prestretch 3, carbon
grease at 100 ohm/sq, 2 segments) behind the default buck-boost preset, one actuation cycle of a trapezoid
reference 0 - 1 kV at 500 Hz with 0.2 ms edges (2 ms, about 80 switching cycles). The reference is dynsim at
rtol 1e-9. At equal waveform error dynsim at rtol 1e-6 and 1e-7 integrates the same circuit as a ``[circuit]``
netlist whose ``schedule`` controllers replay the reference's switching log, as ngspice does; dynsim closing
its own loop (its switching instants its own) is reported too. ngspice runs :func:`dynsim.spice.coupled.coupled_deck` replaying the reference's switching log (the best
log there is: ngspice cannot close this loop itself, docs/spice.md), over a grid of max step x reltol. Errors:
``max |x - x_ref| / (max - min)`` of the tab voltage ``v(tab)`` and the inductor current ``i(L1)`` on a
uniform grid (dynsim: IDA's interpolation at the grid; ngspice: linear interpolation of its own points).
"At equal waveform error": for each dynsim tolerance, the cheapest ngspice setting of the sweep whose two
errors are both at or below dynsim's. dynsim's runs and those ngspice settings are then timed in
interleaved rounds (medians); ngspice's time is the whole call: deck text, the ngspice process, reading
its raw file. A switching cycle is one pulse of the inductor (the turn-ons of S1 and S2, halved: each pulse
turns on its switch and then its synchronous rectifier).

(b) **Averaged against switched.** The same film with 4 segments behind the buck-boost and the flyback presets,
the reference of tests/test_averaged.py (square 0 - 1.5 kV at 200 Hz, 1 ms edges), rtol 1e-6, over 1 and 5
actuation cycles. Switched: ``Simulation(scene).run()`` + ``efficiency_summary``; averaged:
``averaged_scene(scene)`` + its run + ``averaged_efficiency`` (docs/circuits.md section 8). Errors of the
averaged run against the switched: round-trip efficiency (absolute), tab voltage (largest on the plateaus,
the last 60 % of each, and RMS over every row, both over the peak 1.5 kV), stretch (largest over the switched
stretch's swing). The switched runs take seconds to a minute and are timed once; the averaged ones are
medians of repeats.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's dynsim, not an installed one
from common import interleaved, timed  # noqa: E402

from dynsim.circuit.averaged import averaged_efficiency, averaged_scene  # noqa: E402
from dynsim.circuit.elements import Switch  # noqa: E402
from dynsim.circuit.presets import preset  # noqa: E402
from dynsim.efficiency import efficiency_summary  # noqa: E402
from dynsim.scene import Scene  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402
from dynsim.spice.coupled import coupled_deck  # noqa: E402
from dynsim.spice.ngspice import run_ngspice  # noqa: E402


def vhb_film(driver: dict, t_end: float, rtol: float, segments: int) -> Scene:
    """The VHB film of tests/test_drive_circuits.py::vhb_film behind a drive preset."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"preset": "VHB4910_Wang2016"},
        "electrodes": {"preset": "carbon_grease", "sheet_resistance_ohm_per_sq": 100.0, "law": "constant"},
        "load": {"prestretch": 3.0},
        "driver": driver,
        "analysis": {"kind": "transient", "t_end_s": t_end, "segments": segments, "rtol": rtol},
    })


# -- (a) dynsim against ngspice ----------------------------------------------------------------------------
REF_A = {"waveform": "square", "bias_V": 500.0, "amplitude_V": 500.0, "frequency_Hz": 500.0, "rise_s": 2e-4}
T_A = 1.0 / REF_A["frequency_Hz"]


def scene_a(rtol: float) -> Scene:
    return vhb_film({"topology": "buck_boost", "reference": REF_A}, T_A, rtol, segments=2)


def replay_log(sim: Simulation, log: dict) -> dict:
    """The switches a controller drives, each logged instant once with its last state (the follower can turn a
    switch off and on again at one instant; a zero-length state has no effect, and to_ngspice would write a
    PWL going back in time for it)."""
    driven = {el.name for el in sim.system.circuit.circuit.elements if isinstance(el, Switch) and not el.control}
    out = {}
    for name, events in log.items():
        if name not in driven:
            continue
        last = {}
        for t, on in events:
            last[t] = on  # dict keeps the first insertion order, the last value
        kept, prev = [], None
        for t, on in sorted(last.items()):
            if on != prev:
                kept.append((t, on))
                prev = on
        out[name] = kept
    return out


def replay_scene(rtol: float, log: dict) -> Scene:
    """The same film and buck-boost as a ``[circuit]`` netlist whose switches replay ``log`` (``schedule``
    controllers): the switching instants ngspice replays, so that both integrate the same switched circuit."""
    ctl = [{"kind": "schedule", "name": f"replay_{k}", "switch": k, "initial_on": bool(ev[0][1]),
            "times_s": [t for t, _ in ev if t > 0.0]} for k, ev in log.items()]
    data = scene_a(rtol).to_dict()
    data.pop("driver", None)
    data["circuit"] = {"netlist": preset("buck_boost", reference=REF_A).netlist(), "controllers": ctl}
    return Scene.from_dict(data)


def pulses(log: dict) -> int:
    """Switching cycles: the turn-ons of S1 and S2 after t = 0, halved (switch, then synchronous rectifier)."""
    return sum(1 for k in ("S1", "S2") for t, on in log.get(k, []) if on and t > 0.0) // 2


def on_grid(res, name: str, grid: np.ndarray) -> np.ndarray:
    """The rows of ``res`` at the grid's times (a result also has rows at the start, the breakpoints and the
    events)."""
    k = np.searchsorted(res.t, grid, side="right") - 1
    assert np.allclose(res.t[k], grid, rtol=0.0, atol=1e-15), "IDA did not return at every output time"
    return res.signal(name)[k]


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref)) / np.ptp(ref))


def part_a(quick: bool, repeats: int) -> None:
    grid = np.linspace(0.0, T_A, 10001 if quick else 20001)
    print(f"## (a) dynsim against ngspice: buck-boost on the VHB film, one actuation cycle ({T_A * 1e3:g} ms)\n",
          flush=True)
    sim_ref = Simulation(scene_a(1e-9))
    t0 = time.perf_counter()
    ref = sim_ref.run(output_times=grid)
    t_ref = time.perf_counter() - t0
    log = replay_log(sim_ref, ref.solution.switch_log)
    n_pulses = pulses(ref.solution.switch_log)
    v_ref, i_ref = on_grid(ref, "v(tab)", grid), on_grid(ref, "i(L1)", grid)
    print(f"Reference: dynsim at rtol 1e-9, {t_ref:.2f} s, {n_pulses} switching cycles, {len(grid)} grid points; "
          f"swings {np.ptp(v_ref):.0f} V, {np.ptp(i_ref) * 1e3:.1f} mA.\n", flush=True)

    def dyn_runner(scene):
        sim = Simulation(scene)
        return lambda: sim.run(output_times=grid)

    def ng_runner(h, reltol):
        def run():
            deck = coupled_deck(sim_ref.system, T_A, log, max_step_s=h, options={"reltol": reltol},
                                probes=("v(tab)", "l1#branch"))
            tran = run_ngspice(deck, timeout_s=300.0).plot("Transient")
            t = np.asarray(tran["time"].real, float)
            return (np.interp(grid, t, np.asarray(tran["v(tab)"].real, float)),
                    np.interp(grid, t, np.asarray(tran["i(l1)"].real, float)), len(t))
        return run

    # the sweep: one run of each setting (they take seconds to a minute), coarse to fine
    steps = [1e-6, 1e-7, 3e-8] if quick else [1e-6, 3e-7, 1e-7, 3e-8, 1e-8]
    reltols = [1e-4, 1e-6] if quick else [1e-4, 1e-5, 1e-6]
    sweep = []
    print("| ngspice max step [s] | reltol | points | time [s] | tab voltage error | inductor current error |")
    print("|---|---|---|---|---|---|")
    for h in steps:
        for rt in reltols:
            t, (v, i, n) = timed(ng_runner(h, rt), 1)
            ev, ei = rel_err(v, v_ref), rel_err(i, i_ref)
            sweep.append((h, rt, t, ev, ei))
            print(f"| {h:.0e} | {rt:.0e} | {n} | {t:.2f} | {ev:.2e} | {ei:.2e} |", flush=True)
    print()

    targets = [1e-6, 1e-7]
    # dynsim replaying the reference's log (what ngspice does), and dynsim closing its own loop
    configs = [("replay", dyn_runner(replay_scene(rt, log))) for rt in targets]
    configs += [("closed", dyn_runner(scene_a(rt))) for rt in targets]
    errs = []
    for _, run in configs:
        _, res = timed(run, 1)
        errs.append((rel_err(on_grid(res, "v(tab)", grid), v_ref), rel_err(on_grid(res, "i(L1)", grid), i_ref),
                     pulses(res.solution.switch_log)))
    _, check = timed(dyn_runner(replay_scene(1e-9, log)), 1)
    print(f"Check: dynsim at rtol 1e-9 replaying the reference's log differs from it by "
          f"{rel_err(on_grid(check, 'v(tab)', grid), v_ref):.1e} (tab V), "
          f"{rel_err(on_grid(check, 'i(L1)', grid), i_ref):.1e} (i(L1)).\n")
    chosen = []
    for k in range(len(targets)):
        ev, ei, _ = errs[k]
        ok = [s for s in sweep if s[3] <= ev and s[4] <= ei]
        pick = min(ok, key=lambda s: s[2]) if ok else min(sweep, key=lambda s: max(s[3] / ev, s[4] / ei))
        chosen.append((pick, bool(ok)))
        configs.append((f"ngspice {k}", ng_runner(pick[0], pick[1])))
    times = interleaved(configs, repeats)
    n = len(targets)

    print(f"At equal waveform error, both replaying the reference's switching instants (medians of {repeats} "
          f"interleaved rounds; per switching cycle: over the reference's {n_pulses}):\n")
    print("| dynsim rtol | tab V error | i(L1) error | dynsim [s] | per switching cycle [ms] | ngspice (max step, "
          "reltol) | its tab V / i(L1) error | ngspice [s] | per switching cycle [ms] | ngspice / dynsim |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k, rt in enumerate(targets):
        (ev, ei, _), (pick, ok) = errs[k], chosen[k]
        td, tn = times[k][0], times[2 * n + k][0]
        note = "" if ok else " (not reached; closest)"
        print(f"| {rt:.0e} | {ev:.2e} | {ei:.2e} | {td:.2f} | {td / n_pulses * 1e3:.1f} | "
              f"{pick[0]:.0e}, {pick[1]:.0e}{note} | {pick[3]:.2e} / {pick[4]:.2e} | {tn:.2f} | "
              f"{tn / n_pulses * 1e3:.1f} | {tn / td:.1f}x |")
    print("\ndynsim closing its own loop (the bcm_follower; its switching instants move with the tolerance, and a "
          "pulse that moves shifts the current trace):\n")
    print("| dynsim rtol | tab V error | i(L1) error | switching cycles | time [s] | per switching cycle [ms] |")
    print("|---|---|---|---|---|---|")
    for k, rt in enumerate(targets):
        ev, ei, npk = errs[n + k]
        td = times[n + k][0]
        print(f"| {rt:.0e} | {ev:.2e} | {ei:.2e} | {npk} | {td:.2f} | {td / max(npk, 1) * 1e3:.1f} |")
    print("\nPer actuation cycle: the times above (one cycle simulated).\n", flush=True)


# -- (b) averaged against switched -----------------------------------------------------------------------
REF_B = {"waveform": "square", "bias_V": 750.0, "amplitude_V": 750.0, "frequency_Hz": 200.0, "rise_s": 1e-3}


def plateaus(t: np.ndarray) -> np.ndarray:
    """Rows away from the reference's edges: the last 60 % of each plateau (high and low)."""
    T, tr = 1.0 / REF_B["frequency_Hz"], REF_B["rise_s"]
    x = t % T
    high = (x > tr + 0.4 * (0.5 * T - tr)) & (x < 0.5 * T)
    low = x > 0.5 * T + tr + 0.4 * (0.5 * T - tr)
    return high | low


def part_b(quick: bool, repeats: int) -> None:
    print("## (b) cycle-averaged against switched: VHB film, 4 segments, square 0 - 1.5 kV at 200 Hz, rtol 1e-6\n")
    print("| converter | cycles | switched [s] | averaged [s] | speed-up | round trip sw / avg | round-trip error "
          "| tab V on plateaus, max / peak | tab V RMS / peak | stretch, max / swing | switched transitions |")
    print("|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    peak = REF_B["bias_V"] + REF_B["amplitude_V"]
    for topology in ("buck_boost", "flyback"):
        for n in (1, 2) if quick else (1, 5):
            sc = vhb_film({"topology": topology, "reference": REF_B}, n / REF_B["frequency_Hz"], 1e-6, segments=4)

            def switched(sc=sc):
                r = Simulation(sc).run()
                return r, efficiency_summary(r)

            def averaged(sc=sc):
                r = Simulation(averaged_scene(sc)).run()
                return r, averaged_efficiency(r, sc)

            t_av, _ = timed(averaged, 1)  # warm-up (the averaged system's first build)
            t_sw, (sw, e_sw) = timed(switched, 1)
            t_av, (av, e_av) = timed(averaged, repeats)
            rt_sw, rt_av = e_sw["mean"]["round_trip_efficiency"], e_av["mean"]["round_trip_efficiency"]
            t = sw.t
            v_sw, v_av = sw["terminal_voltage_V"], np.interp(t, av.t, av["terminal_voltage_V"])
            m = plateaus(t)
            dv_max = np.max(np.abs(v_sw[m] - v_av[m])) / peak
            dv_rms = np.sqrt(np.mean((v_sw - v_av) ** 2)) / peak
            s_sw, s_av = sw["stretch"], np.interp(t, av.t, av["stretch"])
            ds = np.max(np.abs(s_sw - s_av)) / np.ptp(s_sw)
            print(f"| {topology} | {n} | {t_sw:.2f} | {t_av:.3f} | {t_sw / t_av:.0f}x | {rt_sw:.4f} / {rt_av:.4f} | "
                  f"{abs(rt_sw - rt_av):.4f} | {dv_max:.3f} | {dv_rms:.3f} | {ds:.3f} | "
                  f"{sw.stats['transitions']} |", flush=True)
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smaller ngspice sweep; 1 and 2 actuation cycles")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds (median)")
    ap.add_argument("--part", choices=("a", "b", "both"), default="both")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # the FidelityWarning of 2 and 4 segments: the film is chosen small on purpose
    t0 = time.perf_counter()
    if args.part in ("a", "both"):
        part_a(args.quick, args.repeats)
    if args.part in ("b", "both"):
        part_b(args.quick, args.repeats)
    print(f"Total {time.perf_counter() - t0:.0f} s.")


if __name__ == "__main__":
    main()
