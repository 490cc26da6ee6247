"""Breakpoints generated lazily (issue 13 item 3; MODEL.md section 7): every corner of a drive, once, in time
order, in O(1) memory, and the memory estimate counts the edges as the rows they are, not a list of them."""

from __future__ import annotations

import itertools
import time
import tracemalloc

import numpy as np
import pytest

from dynsim import builtin
from dynsim.blocks.drive import NextBreakpoint, Waveform
from dynsim.errors import SceneError
from dynsim.scene import Drive, Scene
from dynsim.simulation import Simulation
from dynsim.solve import _refuse_oversized, memory_estimate

WAVES = [
    {"waveform": "dc"},
    {"waveform": "sine", "frequency_Hz": 300.0},
    {"waveform": "step", "start_s": 1e-3, "rise_s": 1e-4},
    {"waveform": "ramp", "start_s": 0.0, "rise_s": 4e-3},
    {"waveform": "square", "frequency_Hz": 730.0, "duty": 0.3, "start_s": 2e-4, "rise_s": 1e-4},
    {"waveform": "square", "frequency_Hz": 1e4, "rise_s": 1e-3},  # edges cut to a quarter period
    # the high time ends before the rise: the corners of a period out of order
    {"waveform": "square", "frequency_Hz": 1e3, "duty": 0.01, "rise_s": 2e-4},
    {"waveform": "square", "frequency_Hz": 1e3, "duty": 0.95, "rise_s": 2e-4},  # the fall runs into the next period
    {"waveform": "square", "frequency_Hz": 1e3, "duty": 0.75, "rise_s": 2.5e-4},  # the fall ends on the next rise
    {"waveform": "staircase", "steps": 7, "step_duration_s": 1e-3, "rise_s": 1e-4, "start_s": 5e-4},
    {"waveform": "staircase", "steps": 5, "step_duration_s": 1e-3, "rise_s": 1.5e-3},  # ramps longer than a stair
    {"waveform": "pwl", "times_s": [0.0, 1e-3, 2e-3, 0.5], "voltages_V": [0.0, 1.0, -2.0, 3.0]},
]
T_END = 0.01


def listed(d: Drive, t_end: float) -> list[float]:
    """The corners as the list the code built before (the set of every period's corners, sorted)."""
    pts: list[float] = []
    if d.waveform in ("step", "ramp"):
        pts = [d.start_s, d.start_s + d.rise_s]
    elif d.waveform == "square":
        T = 1.0 / d.frequency_Hz
        tr = min(d.rise_s, 0.25 * T)
        k = 0
        while d.start_s + k * T < t_end:
            base = d.start_s + k * T
            pts += [base, base + tr, base + d.duty * T, base + d.duty * T + tr]
            k += 1
    elif d.waveform == "staircase":
        for k in range(d.steps):
            base = d.start_s + k * d.step_duration_s
            pts += [base, base + d.rise_s]
    elif d.waveform == "pwl":
        pts = [float(x) for x in d.times_s]
    return sorted({p for p in pts if 0.0 < p < t_end})


@pytest.mark.parametrize("wave", WAVES, ids=lambda w: w["waveform"])
def test_the_iterator_yields_the_listed_corners_in_order_and_the_waveform_is_linear_between_them(wave):
    """The same float values as the list (so that the runs restart at the same times, bitwise), increasing,
    inside (0, t_end); and the piecewise-linear waveforms are straight between consecutive edges (a missing
    corner bends a piece: its quarter and three-quarter points leave the chord)."""
    d = Drive(amplitude_V=100.0, **wave)
    w = Waveform(d)
    got = list(w.iter_breakpoints(T_END))
    assert [x.hex() for x in got] == [x.hex() for x in listed(d, T_END)]
    assert all(type(x) is float for x in got) and np.all(np.diff(got) > 0) and all(0.0 < x < T_END for x in got)
    assert w.breakpoints(T_END) == got
    if d.waveform in ("dc", "sine"):
        assert got == []
        return
    f = np.linspace(0.001, 0.999, 11)
    for a, b in itertools.pairwise([0.0, *got, T_END]):
        x = a + f * (b - a)
        v = np.array([w(t) for t in x])
        line = np.polyval(np.polyfit(x - a, v, 1), x - a)
        assert np.abs(v - line).max() < 1e-6, (a, b)  # [V] of a 100 V waveform


def test_a_square_wave_of_1e7_periods_yields_its_first_edges_at_once_in_constant_memory():
    """4e7 corners before t_end: the list would be ~1.3 GB and take tens of seconds; the iterator's first edges
    cost microseconds, and reading 10**5 of them holds no more memory than reading 10."""
    sc = Scene.from_dict({"drive": {"waveform": "square", "frequency_Hz": 1e7, "rise_s": 1e-9},
                          "analysis": {"kind": "transient", "t_end_s": 1.0}})
    system = Simulation(sc).system
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        first = list(itertools.islice(system.iter_breakpoints(1.0), 8))
        wall = time.perf_counter() - t0
        peak_few = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        it = system.iter_breakpoints(1.0)
        last = None
        for last in itertools.islice(it, 10**5):
            pass
        peak_many = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    T = 1e-7
    # corners at k T, k T + rise, k T + T/2, k T + T/2 + rise (the first rise at t = 0 is not a restart)
    assert first == pytest.approx([1e-9, 0.5 * T, 0.5 * T + 1e-9, T, T + 1e-9, 1.5 * T, 1.5 * T + 1e-9, 2 * T],
                                  rel=1e-12)
    assert last == pytest.approx(25000 * T, rel=1e-9)  # four corners per period: the 10**5-th ends period 25000
    assert wall < 0.5
    assert peak_few < 64 * 1024 and peak_many < 64 * 1024, (peak_few, peak_many)  # a list of 1e5 floats: 3.2 MB


def test_next_breakpoint_reads_each_edge_once_for_a_growing_time():
    nb = NextBreakpoint(iter([1.0, 2.0, 3.0]), default=10.0)
    assert [nb.after(t) for t in (0.0, 0.5, 1.0, 1.5, 2.9, 3.0, 7.0)] == [1.0, 1.0, 2.0, 2.0, 3.0, 10.0, 10.0]


def test_the_estimate_counts_every_edge_as_a_row_and_no_breakpoint_list():
    """65535 restart edges (below the cap of 1e5): each is a stored row, so the rows' memory names the key
    that makes the edges (drive.frequency_Hz), not output_points; the estimate has no item for a list."""
    f_Hz = 2.0**14  # a period exact in binary: the count is exact
    sc = builtin.load("vhb_step").replace(drive={"waveform": "square", "frequency_Hz": f_Hz, "rise_s": 1e-6,
                                                 "start_s": 0.0},
                                          analysis={"t_end_s": 1.0, "memory_limit_bytes": 1e6})
    sim = Simulation(sc)
    system, rows = sim.system, sc.analysis.output_points
    n_bp = sum(1 for _ in system.iter_breakpoints(1.0))
    assert n_bp == 4 * 2**14 - 1  # four corners a period; the rise at t = 0 is the start
    # the refusal's count is the edges themselves, 0 and t_end included
    assert _refuse_oversized(system, 1.0, sim.plan.storage, rows, None, 1e12) == n_bp + 2
    est = memory_estimate(system, sim.plan.storage, rows + n_bp + 2)
    assert set(est) == {"jacobian", "outputs"}
    per_row = memory_estimate(system, sim.plan.storage, 1)["outputs"]
    assert est["outputs"] == pytest.approx((rows + n_bp + 2) * per_row)
    with pytest.raises(SceneError) as err:
        sim.run()
    assert err.value.key == "drive.frequency_Hz" and f"{n_bp} restart edges" in str(err.value)


def test_the_spice_deck_writes_every_corner_and_refuses_more_than_a_run_could_take():
    """The deck's PWL source has a corner at 0, at every breakpoint and at t_end; a 1 GHz square wave over a
    second (4e9 corners, a deck of ~100 GB) is refused before any is listed, naming the frequency."""
    from dynsim.spice.export import transient_deck

    sc = builtin.load("vhb_step").replace(drive={"waveform": "square", "frequency_Hz": 1e3, "start_s": 0.0},
                                          analysis={"t_end_s": 0.01})
    system = Simulation(sc).system
    deck = transient_deck(system)
    lines = deck.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("Vsrc"))
    stmt = " ".join([lines[k], *itertools.takewhile(lambda line: line.startswith("+"), lines[k + 1:])])
    pairs = stmt[stmt.index("PWL(") + 4:stmt.rindex(")")].replace("+", " ").split()  # "(-4e3)" is one token
    times = [float(x) for x in pairs[::2]]
    assert times == [0.0, *system.iter_breakpoints(0.01), 0.01]
    big = Simulation(sc.replace(drive={"frequency_Hz": 1e9}, analysis={"t_end_s": 1.0})).system
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as err:
        transient_deck(big)
    assert err.value.key == "drive.frequency_Hz" and time.perf_counter() - t0 < 1.0
