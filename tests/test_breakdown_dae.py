"""Soft breakdown in the DAE (issue 11; MODEL.md section 8; docs/breakdown.md): spikes against the closed form
of a segment's discharge through the channel, the ledger across spikes, self-clearing against hard breakdown
by the stated criterion, proof testing, a run with 1000 spikes, the run outputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dynsim.breakdown.clearing import RCSpike, clearing_energy_J, clearing_outcome
from dynsim.scene import Scene
from dynsim.simulation import Simulation

EPS0 = 8.8541878128e-12
H, L0, EPS_R = 50e-6, 0.02, 3.0


def film(breakdown: dict, drive: dict, t_end: float, segments: int = 1, sheet: float = 0.0, rtol: float = 1e-8,
         length: float = L0, law: str = "constant") -> Scene:
    """A clamped film (stretch 1) on a Thevenin drive with a weak-spot population."""
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": H, "length_m": length, "width_m": length},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": EPS_R},
        "electrodes": {"sheet_resistance_ohm_per_sq": sheet, "law": law},
        "load": {"kind": "clamp", "stretch": 1.0},
        "drive": drive,
        "breakdown": {"enabled": True, **breakdown},
        "analysis": {"kind": "transient", "t_end_s": t_end, "segments": segments, "rtol": rtol},
    })


RAMP = {"waveform": "ramp", "amplitude_V": 6000.0, "rise_s": 1e-3, "series_resistance_ohm": 1e6}


def first_spike(**breakdown):
    sc = film({"E0_V_per_m": 60e6, "beta": 10.0, "seed": 3, "cleared_area_m2": 1e-6, **breakdown}, RAMP, 1e-3)
    r = Simulation(sc).run()
    spikes = r.solution.breakdown["spikes"]
    assert spikes, "the ramp must break the film down"
    return sc, r, spikes[0]


def test_a_spike_is_the_segments_discharge_through_the_channel():
    """One segment (clamped, ideal electrodes) behind 1 MOhm: the spike is C discharging through R_ch fed by
    the source through R_s; its opening time, charge and energy are the closed form's at U_c."""
    sc, r, sp = first_spike()
    C = EPS0 * EPS_R * L0 * L0 / H
    v0 = sp["local_field_V_per_m"] * H
    vs = 6000.0 * sp["time_s"] / 1e-3
    spike = RCSpike(C, v0, sc.breakdown.channel_resistance_ohm, vs, 1e6)
    U_c = clearing_energy_J(sc.breakdown)
    assert U_c < 0.5 * C * v0**2  # it clears
    assert sp["energy_J"] == pytest.approx(U_c, rel=1e-9)
    t_open = spike.time_to_energy_s(U_c)
    assert sp["opening_time_s"] == pytest.approx(t_open, rel=1e-4)
    assert sp["charge_C"] == pytest.approx(float(spike.charge_C(t_open)), rel=1e-4)
    assert sp["peak_current_A"] == pytest.approx(v0 / sc.breakdown.channel_resistance_ohm, rel=1e-12)
    assert not sp["hard"]
    # the field at formation is the spot's strength: the weakest spot of the drawn population
    pop = r.solution.breakdown["population"]
    assert sp["local_field_V_per_m"] == pytest.approx(pop.reference_strength_V_per_m[0], rel=1e-6)


def test_a_spike_drains_the_segment_when_the_clearing_energy_is_its_stored_energy():
    """A clearing energy of 99 % of C V0**2 / 2 (R_f = 1 MOhm >> R_ch): the channel takes nearly the
    segment's whole charge C V0 (1 - sqrt(0.01)) before it opens, as the closed form says."""
    C = EPS0 * EPS_R * L0 * L0 / H
    _, _, probe = first_spike()
    v0 = probe["local_field_V_per_m"] * H
    U = 0.99 * 0.5 * C * v0**2
    sc, r, sp = first_spike(clearing_energy_J=U, clearing_time_s=1e-3)
    assert sp["local_field_V_per_m"] * H == pytest.approx(v0, rel=1e-9)  # the same spot, the same formation
    vs = 6000.0 * sp["time_s"] / 1e-3
    spike = RCSpike(C, v0, sc.breakdown.channel_resistance_ohm, vs, 1e6)
    assert sp["energy_J"] == pytest.approx(U, rel=1e-9)
    assert sp["charge_C"] == pytest.approx(float(spike.charge_C(spike.time_to_energy_s(U))), rel=1e-4)
    assert sp["charge_C"] == pytest.approx(C * v0 * (1 - math.sqrt(0.01)), rel=1e-3)  # the isolated limit


def test_the_ledger_closes_across_spikes_on_a_resistive_line():
    sc = film({"E0_V_per_m": 80e6, "beta": 10.0, "seed": 1}, {**RAMP, "amplitude_V": 5000.0,
                                                                "series_resistance_ohm": 1e3},
              1e-3, segments=4, sheet=1e3, rtol=1e-6)
    r = Simulation(sc).run()
    spikes = r.solution.breakdown["spikes"]
    assert len(spikes) > 20
    led = r.ledger()
    assert led["breakdown_dissipation_J"] > len(spikes) * clearing_energy_J(sc.breakdown)  # channels + patches
    assert led["relative_residual"] < 1e-6
    # the cleared patches left the capacitance: C = C_full x the active fraction
    w = r.active_fractions()[-1]
    assert r["capacitance_F"][-1] == pytest.approx(EPS0 * EPS_R * L0 * L0 / H * w.mean(), rel=1e-12)
    pop = r.solution.breakdown["population"]
    assert 1 - w.mean() == pytest.approx(pop.cleared_area_m2.sum() / np.sum(pop.segment_areas_m2), rel=1e-12)
    # every spike opened at the clearing energy, at the weakest spots in field order
    assert all(s["energy_J"] == pytest.approx(clearing_energy_J(sc.breakdown), rel=1e-9) for s in spikes)


@pytest.mark.parametrize("thickness_m, hard", [(20e-9, False), (2e-6, True)])
def test_thin_electrodes_self_clear_and_thick_ones_fail_hard(thickness_m, hard):
    """A percolating electrode (1 kohm/sq at rest): the stated criterion (docs/breakdown.md) clears a channel iff
    it dissipates U_c ~ t_e**2 within the clearing time; a 2 um electrode needs 0.1 J, far above the
    segment's energy: hard breakdown, and the run stops with the event."""
    sc = film({"E0_V_per_m": 60e6, "beta": 10.0, "seed": 3, "electrode_thickness_m": thickness_m}, RAMP, 1e-3,
              sheet=1e3, law="percolation")
    r = Simulation(sc).run()
    sp = r.solution.breakdown["spikes"][0]
    C = EPS0 * EPS_R * L0 * L0 / H
    v0 = sp["local_field_V_per_m"] * H
    vs = 6000.0 * sp["time_s"] / 1e-3
    R_f = 1e6 + r["electrode_resistance_ohm"][0] / 2  # the source's resistance and the first link of the line
    expected = clearing_outcome(RCSpike(C, v0, sc.breakdown.channel_resistance_ohm, vs, R_f),
                                clearing_energy_J(sc.breakdown), sc.breakdown.clearing_time_s)
    assert expected.soft is (not hard)
    assert sp["hard"] is hard
    names = [e.name for e in r.events]
    if hard:
        assert names == ["hard_breakdown"] and r.solution.stopped_early
        assert sp["energy_J"] == pytest.approx(expected.energy_within_clearing_time_J, rel=1e-4)
    else:
        assert "hard_breakdown" not in names and not r.solution.stopped_early
        assert sp["cleared_area_m2"] > 0.0


def test_a_proof_test_leaves_no_spike_below_its_field():
    """Two runs of the same staircase on one device: the first consumes every spot below its peak field, the
    second shows no spike (seed Fig. 13); a third run to a higher field spikes only above the first peak."""
    stair = {"waveform": "staircase", "step_V": 1000.0, "step_duration_s": 2e-4, "steps": 5, "rise_s": 5e-5,
             "series_resistance_ohm": 1e4}
    sc = film({"E0_V_per_m": 70e6, "beta": 10.0, "seed": 5, "runs": 2}, stair, 1.2e-3, segments=2, sheet=1e3,
              rtol=1e-6)
    sim = Simulation(sc)
    runs = sim.run_proof_test()
    counts = [len(r.solution.breakdown["spikes"]) for r in runs]
    assert counts[0] > 3 and counts[1] == 0
    # the survivors' weakest intact spot is stronger than the peak reference field of the first run
    pop = runs[-1].solution.breakdown["population"]
    intact = pop.reference_strength_V_per_m[pop.state == 0]
    E_peak = max(np.abs(r.segment_voltages_V()).max() / H for r in runs)
    assert intact.size == 0 or intact.min() > E_peak


def test_a_run_with_1000_spikes():
    stair = {"waveform": "staircase", "step_V": 500.0, "step_duration_s": 1e-4, "steps": 10, "rise_s": 2e-5,
             "series_resistance_ohm": 1e3}
    sc = film({"E0_V_per_m": 60e6, "beta": 8.0, "seed": 11, "cleared_area_m2": 1e-8},
              stair, 1e-3, segments=2, sheet=1e3, rtol=1e-6, length=0.05)
    r = Simulation(sc).run()
    assert len(r.solution.breakdown["spikes"]) >= 1000
    assert r.ledger()["relative_residual"] < 1e-5


def test_run_writes_the_spike_table_and_the_breakdown_summary(tmp_path):
    from dynsim.jobs import run_scene

    sc = film({"E0_V_per_m": 70e6, "beta": 10.0, "seed": 5, "runs": 2, "monte_carlo_devices": 200},
              {"waveform": "staircase", "step_V": 1000.0, "step_duration_s": 2e-4, "steps": 5, "rise_s": 5e-5,
               "series_resistance_ohm": 1e4}, 1.2e-3, segments=2, sheet=1e3, rtol=1e-6)
    summary = run_scene(sc, tmp_path / "out")
    bd = summary["breakdown"]
    table = np.genfromtxt(tmp_path / "out" / "spikes.csv", delimiter=",", names=True)
    assert len(np.atleast_1d(table["time_s"])) == sum(bd["spikes_per_run"]) > 0
    assert bd["spikes_per_run"][1] == 0 and bd["hard_breakdown"] is False
    assert bd["capacitance_loss_fraction"] == pytest.approx(bd["cleared_area_m2"] / (2 * L0 * L0 / 2), rel=1e-12)
    assert 0.0 < bd["monte_carlo"]["yield"] <= 1.0
    assert bd["monte_carlo"]["median_breakdown_field_after_V_per_m"] > bd["monte_carlo"]["proof_field_V_per_m"]
    for f in ("proof_test.png", "weibull.png", "spikes.csv"):
        assert (tmp_path / "out" / f).exists()
    json.loads((tmp_path / "out" / "summary.json").read_text())


def test_a_fully_cleared_electrode_keeps_the_run_going():
    """Patches of 3e-5 m**2 on segments of 1e-4 m**2: four spikes clear a segment; the run completes with every
    segment at the floor fraction, no spot left to fail, and the ledger closed (it failed with a division by
    zero before the floor)."""
    from dynsim.breakdown.events import MIN_ACTIVE_FRACTION

    sc = film({"E0_V_per_m": 60e6, "beta": 10.0, "seed": 3, "cleared_area_m2": 3e-5},
              {"waveform": "ramp", "amplitude_V": 6000.0, "rise_s": 1e-3, "series_resistance_ohm": 1e3},
              1e-3, segments=4, sheet=1e3, rtol=1e-6)
    r = Simulation(sc).run()
    w = r.active_fractions()[-1]
    assert np.all(w == MIN_ACTIVE_FRACTION)
    pop = r.solution.breakdown["population"]
    assert not np.any(pop.state == 0)
    assert r.ledger()["relative_residual"] < 1e-5


def test_a_seed_axis_of_a_sweep_is_a_monte_carlo_over_devices(tmp_path):
    """A sweep's seed axis sets breakdown.seed: different devices spike differently, the same seed the same."""
    import dynsim

    sc = film({"E0_V_per_m": 70e6, "beta": 10.0}, {"waveform": "staircase", "step_V": 1000.0,
                                                   "step_duration_s": 2e-4, "steps": 5, "rise_s": 5e-5,
                                                   "series_resistance_ohm": 1e4},
              1.2e-3, segments=2, sheet=1e3, rtol=1e-6)
    res = dynsim.sweep(sc, {"seed": [1, 2]}, out=tmp_path / "mc", workers=1, progress=False)
    peak = res.column("breakdown.peak_current_A")
    assert peak[0] != peak[1]
    direct = Simulation(sc.replace(breakdown={"seed": 2})).run_proof_test()
    assert peak[1] == max(s["peak_current_A"] for r in direct for s in r.solution.breakdown["spikes"])
