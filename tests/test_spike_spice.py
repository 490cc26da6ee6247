"""A breakdown spike's waveform against ngspice (issue 11 item 5; docs/breakdown.md, "A spike in ngspice").

dynsim forms the channel by its own root finding and opens it at the clearing energy; the ngspice deck has no
breakdown dynamics: it replays the logged channel (R_ch across the segment between the logged formation and
opening) and the cleared patch. What agrees is the line, the drive and the film around the channel, solved
by two different integrators."""

from __future__ import annotations

import re

import pytest

from dynsim.circuit.netlist import parse_value
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.spice.spike import crosscheck_spike, spike_deck, spike_window

H, L0 = 50e-6, 0.02
TOL = 1e-3  # of the swings in the window, farther than ten gate edges from the replayed instants


def clamped_film(**breakdown) -> Scene:
    """A clamped film, 4 segments of a 1 kOhm/sq line, behind 1 kOhm on a 6 kV/ms ramp; the first spike forms
    at 0.425 ms in segment 0 (next to the tab). A clearing energy of 100 uJ (about 60 % of the segment's
    energy) makes the spike last 2.3 ns, 0.4 of the channel's 5.3 ns R_ch C_seg, so that the gates' 10 ps
    edges are short against it."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": H, "length_m": L0, "width_m": L0},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": 3.0},
        "electrodes": {"sheet_resistance_ohm_per_sq": 1e3},
        "load": {"kind": "clamp", "stretch": 1.0},
        "drive": {"waveform": "ramp", "amplitude_V": 6000.0, "rise_s": 1e-3, "series_resistance_ohm": 1e3},
        "breakdown": {"enabled": True, "E0_V_per_m": 60e6, "beta": 10.0, "seed": 3, "cleared_area_m2": 1e-6,
                      "clearing_energy_J": 1e-4, **breakdown},
        "analysis": {"kind": "transient", "t_end_s": 0.43e-3, "segments": 4, "rtol": 1e-8},
    })


def test_the_deck_replays_the_logged_channel_and_nothing_else():
    sc = clamped_film()
    r = Simulation(sc).run()
    sp = r.solution.breakdown["spikes"][0]
    deck = spike_deck(sc, r)
    # one channel per spike formed before the window's end, across the spike's segment node, R_ch = 100 ohm
    t0, t1 = spike_window(r)
    n = sum(s["time_s"] < t1 for s in r.solution.breakdown["spikes"])
    channels = re.findall(r"^Bbdc\d+ v(\d+) ret I=v\(v\1,ret\)\*v\(bdg\d+\)/100\.0$", deck, re.M)
    assert len(channels) == n >= 1 and channels[0] == str(sp["segment"] + 1)
    # its gate crosses 0.5 V at the logged formation and opening: the PWL corners straddle them
    gate = re.search(r"^Vbdg0 bdg0 0 PWL\(([^)]*)\)", deck, re.M).group(1).split()
    corners = [parse_value(x) for x in gate[0::2]]
    assert (corners[1] + corners[2]) / 2 == pytest.approx(sp["time_s"], rel=1e-15)
    assert (corners[3] + corners[4]) / 2 == pytest.approx(sp["time_s"] + sp["opening_time_s"], rel=1e-15)
    assert ".tran" in deck and f" {t1!r} {t0!r} " in deck


def test_a_spikes_waveform_agrees_with_ngspice():
    """The terminal current (the spike through the 1 kOhm drive, shaped by the line) and the spiking
    segment's voltage over the spike's window, within 1e-3 of their swings away from the gate edges."""
    cc = crosscheck_spike(clamped_film())
    s = cc.summary()
    assert s["points_away_from_edges"] > 1000
    assert s["current_swing_A"] > 0.1 and s["segment_voltage_swing_V"] > 500.0  # the spike is in the window
    assert s["max_rel_dev_current_away_from_edges"] < TOL
    assert s["max_rel_dev_segment_voltage_away_from_edges"] < TOL
    assert s["max_rel_dev_current"] < 10 * TOL and s["max_rel_dev_segment_voltage"] < 10 * TOL  # on the edges


def test_the_comparison_resolves_a_one_percent_wrong_channel():
    """The deck's channel 1 % too resistive (101 ohm, dynsim's 100 ohm): outside the tolerance (measured
    7.8e-3), so the agreement above is a statement about the channel."""
    s = crosscheck_spike(clamped_film(), channel_resistance_ohm=101.0).summary()
    assert s["max_rel_dev_current_away_from_edges"] > 3 * TOL
    assert s["max_rel_dev_segment_voltage_away_from_edges"] > 3 * TOL
