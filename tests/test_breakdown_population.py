"""Weak-spot populations, self-clearing closed forms and proof testing (MODEL.md section 8, issue 11).

Every expectation comes from the laws (Weibull statistics, Poisson processes, the RC discharge, the stated
clearing laws), never from dynsim's own output.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import solve_ivp

from dynsim.breakdown import (CLEARED, INTACT, ISOLATED, BreakdownSpec, ClampedDevice, RCSpike,
                              cleared_area_law_m2, clearing_energy_law_J, clearing_outcome, cumulative_hazard,
                              draw_spots, monte_carlo, proof_test, strength_factor, weibull_cdf)
from dynsim.errors import SceneError

SPEC = BreakdownSpec(E0_V_per_m=100e6, beta=10.0, reference_area_m2=1e-4)


# -- Weibull area scaling -------------------------------------------------------------------------------------
def test_characteristic_field_scales_with_area_as_weibull_predicts():
    """100x the area at beta = 10: the Monte Carlo characteristic field drops to 100**(-1/10) = 0.631 (seed
    Eq. 32), within 4 standard errors of the maximum-likelihood fit (Var ln(eta) = 1.109 / (beta**2 n))."""
    n = 2000
    scales, shapes = [], []
    for area, seed in ((1e-4, 11), (1e-2, 12)):
        r = monte_carlo(SPEC, area, n, 1.0, seed=seed)  # a proof field of 1 V/m consumes nothing
        assert r.spikes.sum() == 0
        shape, _, scale = stats.weibull_min.fit(r.breakdown_field_before_V_per_m, floc=0.0)
        scales.append(scale)
        shapes.append(shape)
    ratio = scales[1] / scales[0]
    sigma = math.sqrt(2.0 * 1.109 / (SPEC.beta**2 * n))  # of ln(ratio)
    assert abs(math.log(ratio / 100.0 ** (-1.0 / SPEC.beta))) < 4.0 * sigma, ratio
    assert abs(ratio - 0.631) < 0.01
    for shape in shapes:  # the modulus does not change with area; Var(beta_hat/beta) = 0.608 / n
        assert abs(shape / SPEC.beta - 1.0) < 4.0 * math.sqrt(0.608 / n)


# -- proof testing --------------------------------------------------------------------------------------------
def _survivor_uniforms(spec, result, device):
    """The survivors' breakdown fields through their own truncated law (over their remaining area): U(0, 1)."""
    return weibull_cdf(spec, result.active_area_after_m2, result.breakdown_field_after_V_per_m, device.thickness_m,
                       device.stretch, result.proof_field_V_per_m)


def test_proof_test_truncates_the_weibull_law():
    """After a proof test to E_p every survivor breaks down above E_p, and the survivors follow the Weibull law
    truncated at E_p (Kolmogorov-Smirnov), not the untruncated one. The film is twice the reference thickness
    with VHB's a = 0.25, so the strength factor 2**-0.25 must enter the test's field."""
    spec = BreakdownSpec(E0_V_per_m=100e6, beta=10.0, reference_area_m2=1e-4, material="vhb",
                         cleared_area_m2=2e-6)
    device = ClampedDevice(1e-4, segments=4, thickness_m=100e-6, relative_permittivity=3.0)
    eta = 100e6 * 2.0**-0.25
    e_p = 0.9 * eta  # 29 % of the devices spike
    r = monte_carlo(spec, 1e-4, 1000, e_p, seed=5, device=device)
    assert r.survived.all()  # a thin electrode clears every spot (section below)
    assert 0.2 < np.mean(r.spikes > 0) < 0.4
    assert (r.breakdown_field_before_V_per_m < e_p).sum() == (r.spikes > 0).sum()
    assert r.breakdown_field_after_V_per_m.min() > e_p
    # each spike cleared one 2 mm**2 patch: cleared area and capacitance loss follow
    np.testing.assert_allclose(r.cleared_area_m2, 2e-6 * r.spikes, rtol=1e-12)
    np.testing.assert_allclose(r.capacitance_loss_fraction, 2e-6 * r.spikes / 1e-4, rtol=1e-12)
    u = _survivor_uniforms(spec, r, device)
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    untruncated = weibull_cdf(spec, 1e-4, r.breakdown_field_after_V_per_m, device.thickness_m)
    assert stats.kstest(untruncated, "uniform").pvalue < 1e-6


def test_after_a_proof_test_later_runs_spike_only_above_the_proof_field():
    """The population carried to a second run to the same field shows no spike; a run to a higher field
    spikes only above E_p."""
    device = ClampedDevice(1e-2, segments=8, thickness_m=SPEC.reference_thickness_m)
    pop = draw_spots(SPEC, device.segment_areas_m2, 80e6, seed=9)
    pop, first = proof_test(pop, device, 80e6)
    assert first.spike_fields_V_per_m.size > 3 and not first.hard  # Lambda(80 MV/m) = 10.7 spots expected
    assert np.all(np.diff(first.spike_fields_V_per_m) > 0) and first.spike_fields_V_per_m.max() <= 80e6
    pop = pickle.loads(pickle.dumps(pop))  # carried from run to run as plain data
    pop, second = proof_test(pop, device, 80e6)
    assert second.spike_fields_V_per_m.size == 0 and second.cleared_area_m2 == 0.0
    _, third = proof_test(pop, device, 95e6)
    assert third.spike_fields_V_per_m.size > 0 and third.spike_fields_V_per_m.min() > 80e6


# -- lazy draws and extension ---------------------------------------------------------------------------------
def _below(pop, field):
    keep = pop.reference_strength_V_per_m < field
    return pop.reference_strength_V_per_m[keep]


def test_lazy_draw_has_the_law_of_a_full_draw():
    """Drawing only the spots below the peak gives what a full draw to a high cutoff gives below the peak:
    the same spots for one seed, and across seeds a Poisson count of mean Lambda(E1) with strengths i.i.d. in
    (E/E1)**beta (Kolmogorov-Smirnov, and a two-sample test between lazy and full draws of other seeds)."""
    areas, e1, e_hi = (2.5e-5,) * 4, 90e6, 140e6
    lam1 = float(cumulative_hazard(SPEC, 1e-4, e1))  # 0.349
    n = 3000
    lazy = [draw_spots(SPEC, areas, e1, seed=k) for k in range(n)]
    full = [draw_spots(SPEC, areas, e_hi, seed=n + k) for k in range(n)]
    same = draw_spots(SPEC, areas, e_hi, seed=7)
    np.testing.assert_array_equal(_below(same, e1), draw_spots(SPEC, areas, e1, seed=7).reference_strength_V_per_m)
    for draws in (lazy, [_below(p, e1) for p in full]):
        counts = np.array([len(d.reference_strength_V_per_m) if hasattr(d, "state") else len(d) for d in draws])
        assert abs(counts.mean() - lam1) < 4.0 * math.sqrt(lam1 / n)
        assert abs(counts.var() / counts.mean() - 1.0) < 0.1  # Poisson: variance = mean
    lazy_e = np.concatenate([p.reference_strength_V_per_m for p in lazy])
    full_e = np.concatenate([_below(p, e1) for p in full])
    assert stats.kstest((lazy_e / e1) ** SPEC.beta, "uniform").pvalue > 1e-3
    assert stats.ks_2samp(lazy_e, full_e).pvalue > 1e-3
    seg = np.concatenate([p.segment for p in lazy])  # equal areas: equal shares
    assert stats.chisquare(np.bincount(seg, minlength=4)).pvalue > 1e-3


def test_extension_reveals_the_same_poisson_process():
    """A population drawn to E1 and extended to E2 is the one drawn to E2 (spot by spot), and across seeds the
    spots between E1 and E2 number Poisson(Lambda(E2) - Lambda(E1)) with the law truncated to [E1, E2]."""
    areas, e1, e2 = (1e-3 / 3, 2e-3 / 3), 80e6, 110e6
    direct = draw_spots(SPEC, areas, e2, seed=3)
    stepped = draw_spots(SPEC, areas, e1, seed=3).extend(95e6).extend(e2)
    np.testing.assert_array_equal(stepped.reference_strength_V_per_m, direct.reference_strength_V_per_m)
    np.testing.assert_array_equal(stepped.segment, direct.segment)
    assert direct.reference_strength_V_per_m.size > 10  # Lambda(E2) = 25.9
    n = 2000
    lam = float(cumulative_hazard(SPEC, 1e-3, e2) - cumulative_hazard(SPEC, 1e-3, e1))
    new = [draw_spots(SPEC, areas, e1, seed=100 + k).extend(e2).reference_strength_V_per_m for k in range(n)]
    new = [e[e >= e1] for e in new]
    counts = np.array([e.size for e in new])
    assert abs(counts.mean() - lam) < 4.0 * math.sqrt(lam / n)
    e = np.concatenate(new)
    u = (e**SPEC.beta - e1**SPEC.beta) / (e2**SPEC.beta - e1**SPEC.beta)
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    seg = np.concatenate([p.segment for p in [draw_spots(SPEC, areas, e2, seed=k) for k in range(400)]])
    assert abs(np.mean(seg == 1) - 2.0 / 3.0) < 4.0 * math.sqrt(2.0 / 9.0 / seg.size)  # shares follow the areas


def test_cleared_patches_isolate_the_spots_under_them():
    """A segment half cleared: its spots, drawn already or revealed later, are isolated with probability 1/2;
    the other segment's spots are untouched."""
    spec = BreakdownSpec(E0_V_per_m=100e6, beta=10.0, reference_area_m2=1e-4, max_spots=10**6)
    drawn = draw_spots(spec, (1e-4, 1e-4), 220e6, seed=2)
    first = drawn.weakest_intact()
    seg = drawn.segment[first]
    cleared = drawn.with_cleared(first, 0.5e-4)
    rest = np.arange(drawn.state.size) != first
    mine = cleared.state[rest & (drawn.segment == seg)]
    assert mine.size > 2000 and set(np.unique(mine)) == {INTACT, ISOLATED}
    assert abs(np.mean(mine == ISOLATED) - 0.5) < 4.0 * math.sqrt(0.25 / mine.size)
    assert np.all(cleared.state[drawn.segment != seg] == INTACT)
    pop, i = draw_spots(spec, (1e-4,), 60e6, seed=1).reveal_weakest_intact()
    pop = pop.with_cleared(i, 0.5e-4)
    assert pop.state[i] == CLEARED and pop.active_area_m2[0] == pytest.approx(0.5e-4)
    pop = pop.extend(220e6)  # Lambda = 2.2**10 = 2656 spots
    later = pop.state[pop.reference_strength_V_per_m > pop.reference_strength_V_per_m[i]]
    assert later.size > 2000
    frac = np.mean(later == ISOLATED)
    assert abs(frac - 0.5) < 4.0 * math.sqrt(0.25 / later.size)
    assert set(np.unique(later)) == {INTACT, ISOLATED}


# -- the strength law -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("material, a, g", [("vhb", 0.25, 0.63), ("silicone", 0.25, 0.77)])
def test_strength_scales_with_thickness_and_stretch(material, a, g):
    """E_B ~ H**-a lam**g with the seed's exponents: the log-log slopes of the strength law."""
    spec = BreakdownSpec(material=material, reference_thickness_m=50e-6)
    h = np.array([25e-6, 50e-6, 200e-6])
    slope_h = np.diff(np.log(strength_factor(spec, h, 1.0))) / np.diff(np.log(h))
    np.testing.assert_allclose(slope_h, -a, rtol=1e-12)
    lam = np.array([1.0, 1.5, 3.0])
    slope_lam = np.diff(np.log(strength_factor(spec, 50e-6, lam))) / np.diff(np.log(lam))
    np.testing.assert_allclose(slope_lam, g, rtol=1e-12)
    assert strength_factor(spec, 100e-6, 2.0) == pytest.approx(2.0**-a * 2.0**g, rel=1e-12)
    assert BreakdownSpec(material=material, stretch_exponent=0.5).g == 0.5  # a stated exponent wins
    assert BreakdownSpec().a == 0.0 and BreakdownSpec().g == 0.0


# -- the spike and the clearing criterion ---------------------------------------------------------------------
@pytest.mark.parametrize("feed_ohm, source_V", [(math.inf, 0.0), (5e3, 3000.0)])
def test_spike_closed_form_matches_numerical_integration(feed_ohm, source_V):
    """C dv/dt = (V_s - v)/R_f - v/R_ch integrated by solve_ivp with the channel charge, energy and the source
    charge as quadratures: the closed forms agree; the isolated spike carries the stored charge C V0 and energy
    C V0**2 / 2, and peaks at V0 / R_ch."""
    c, v0, r = 2e-9, 3000.0, 100.0
    spike = RCSpike(c, v0, r, source_V, feed_ohm)
    feed = 0.0 if math.isinf(feed_ohm) else 1.0 / feed_ohm

    def rhs(t, y):
        v = y[0]
        return [((source_V - v) * feed - v / r) / c, v / r, v * v / r, (source_V - v) * feed]

    t = np.array([0.05, 0.2, 1.0, 3.0, 10.0]) * spike.time_constant_s
    sol = solve_ivp(rhs, (0.0, t[-1]), [v0, 0.0, 0.0, 0.0], method="DOP853", t_eval=t, rtol=1e-12, atol=1e-20)
    assert sol.success
    np.testing.assert_allclose(spike.voltage_V(t), sol.y[0], rtol=1e-8, atol=1e-9 * v0)
    np.testing.assert_allclose(spike.charge_C(t), sol.y[1], rtol=1e-8)
    np.testing.assert_allclose(spike.energy_J(t), sol.y[2], rtol=1e-8)
    np.testing.assert_allclose(spike.source_charge_C(t), sol.y[3], rtol=1e-8, atol=1e-12 * c * v0)
    assert spike.peak_current_A == pytest.approx(max(abs(spike.current_A(0.0)), abs(sol.y[0][0] / r)))
    u = 0.3 * float(spike.energy_J(10.0 * spike.time_constant_s))
    assert float(spike.energy_J(spike.time_to_energy_s(u))) == pytest.approx(u, rel=1e-10)
    if spike.isolated:
        assert spike.total_charge_C == pytest.approx(c * v0, rel=1e-14)
        assert spike.total_energy_J == pytest.approx(0.5 * c * v0**2, rel=1e-14)
        assert float(spike.charge_C(50 * spike.time_constant_s)) == pytest.approx(c * v0, rel=1e-12)
        # stopped at U: e^(-t/tau) = sqrt(1 - U/W), so the charge passed is C V0 (1 - sqrt(1 - U/W))
        w = 0.5 * c * v0**2
        assert float(spike.charge_C(spike.time_to_energy_s(0.5 * w))) == pytest.approx(c * v0 * (1 - math.sqrt(0.5)))


def test_clearing_laws_have_their_stated_reference_points():
    """U_c = 10 uJ (t_e / 20 nm)**2 and S_c = 1 mm**2 (1 kOhm/sq / R_sq) (seed Sec. V F scalings)."""
    assert clearing_energy_law_J(20e-9) == pytest.approx(10e-6, rel=1e-14)
    assert clearing_energy_law_J(60e-9) == pytest.approx(90e-6, rel=1e-14)
    assert cleared_area_law_m2(1e3) == pytest.approx(1e-6, rel=1e-14)
    assert cleared_area_law_m2(100.0) == pytest.approx(1e-5, rel=1e-14)


def test_hard_breakdown_switches_at_the_stated_thickness():
    """A segment of 10 pF at 4 kV holds W = 80 uJ; it clears iff U_c(t_e) <= W within the clearing time, so the
    switch is at t_e* = 20 nm sqrt(80 uJ / 10 uJ) = 56.6 nm. A slow channel (tau >> clearing time) delivers
    less in time and fails hard where the fast one clears."""
    c, v = 10e-12, 4000.0
    w = 0.5 * c * v * v
    t_star = 20e-9 * math.sqrt(w / 10e-6)
    assert t_star == pytest.approx(56.57e-9, rel=1e-3)
    for thickness, soft in ((0.99 * t_star, True), (1.01 * t_star, False)):
        spec = BreakdownSpec(electrode_thickness_m=thickness)
        out = clearing_outcome(RCSpike(c, v, spec.channel_resistance_ohm), clearing_energy_law_J(thickness),
                               spec.clearing_time_s)
        assert out.soft is soft, thickness
        assert math.isfinite(out.opening_time_s) is soft
    slow = RCSpike(c, v, 1e6)  # tau = 10 us = the clearing time: 1 - e**-2 = 86 % of W in time
    assert not clearing_outcome(slow, clearing_energy_law_J(0.95 * t_star), 10e-6).soft
    assert clearing_outcome(slow, clearing_energy_law_J(0.90 * t_star), 10e-6).soft


def test_thin_electrode_self_clears_thick_one_fails_hard_in_proof_tests():
    """Proof tests of 300 devices: with a 20 nm electrode every spike clears; with 1 um (U_c = 25 mJ, far above
    the ~0.5 mJ a 1 cm**2 film at 90 MV/m holds) every device that spikes is shorted and lost."""
    e_p = 90e6
    thin = monte_carlo(BreakdownSpec(electrode_thickness_m=20e-9), 1e-4, 300, e_p, seed=2)
    thick = monte_carlo(BreakdownSpec(electrode_thickness_m=1e-6), 1e-4, 300, e_p, seed=2)
    assert thin.survived.all() and thin.spikes.sum() > 50
    np.testing.assert_array_equal(thick.survived, thick.spikes == 0)
    assert thick.yield_fraction < 0.85
    np.testing.assert_array_equal(thin.breakdown_field_before_V_per_m, thick.breakdown_field_before_V_per_m)


# -- the [breakdown] table ------------------------------------------------------------------------------------
@pytest.mark.parametrize("table, key, words", [
    ({"bet": 10.0}, "breakdown.bet", "did you mean 'beta'"),
    ({"beta": "ten"}, "breakdown.beta", "a number"),
    ({"beta": 0.0}, "breakdown.beta", "0 < value <= 1000"),
    ({"E0_V_per_m": -1e8}, "breakdown.E0_V_per_m", "[V/m]"),
    ({"reference_area_m2": float("nan")}, "breakdown.reference_area_m2", "NaN"),
    ({"seed": 1.5}, "breakdown.seed", "whole number"),
    ({"seed": -1}, "breakdown.seed", "0 <= value"),
    ({"material": "rubber"}, "breakdown.material", "'vhb'"),
    ({"on_hard_breakdown": "explode"}, "breakdown.on_hard_breakdown", "'stop'"),
    ({"clearing_energy_J": 0.0}, "breakdown.clearing_energy_J", "0 < value"),
    ({"stretch_exponent": True}, "breakdown.stretch_exponent", "a number"),
    ({"runs": 0}, "breakdown.runs", "1 <= value"),
])
def test_bad_breakdown_tables_raise_scene_errors_naming_the_key(table, key, words):
    with pytest.raises(SceneError) as err:
        BreakdownSpec.from_table(table)
    assert err.value.key == key
    assert words in str(err.value)


def test_breakdown_table_round_trips_and_refuses_a_population_too_large():
    spec = BreakdownSpec.from_table({"material": "silicone", "beta": 20, "seed": 4, "clearing_energy_J": 5e-6})
    assert spec.beta == 20.0 and isinstance(spec.beta, float) and spec.g == 0.77
    assert BreakdownSpec.from_table(spec.to_table()) == spec == pickle.loads(pickle.dumps(spec))
    with pytest.raises(SceneError) as err:  # Lambda(300 MV/m) on 1 m**2 is 6e8 spots
        draw_spots(SPEC, (1.0,), 300e6)
    assert err.value.key == "breakdown.max_spots"


def test_weibull_plot_is_a_straight_line_of_slope_beta_and_leaves_pyplot_alone():
    """On Weibull axes the before-sample lies on a line of slope beta (seed Fig. 8); the figure is returned,
    not registered with pyplot."""
    import matplotlib.pyplot as plt

    from dynsim.breakdown.plots import weibull_plot

    before = plt.get_fignums()
    r = monte_carlo(SPEC, 1e-4, 500, 90e6, seed=8)
    fig = weibull_plot(r, SPEC, 1e-4)
    assert plt.get_fignums() == before
    x, y = fig.axes[0].lines[0].get_data()
    middle = slice(50, 450)  # median ranks are noisy in the tails
    slope = np.polyfit(x[middle], y[middle], 1)[0]
    assert abs(slope / SPEC.beta - 1.0) < 0.15
    xa, _ = fig.axes[0].lines[1].get_data()
    assert np.all(xa > math.log(90.0))  # survivors, in ln(E / (1 V/um))
