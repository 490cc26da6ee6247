"""The dynamic core against closed forms: quasi-static limit, linear viscoelasticity, creep, the analytic
Jacobian, convergence with rtol, pull-in, and the failure policy."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from dynsim import SolverError
from dynsim.analysis.quasistatic import solve_quasistatic
from dynsim.mechanics import Mechanics
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.system import DeaSystem

BRANCHES = [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05}, {"shear_modulus_Pa": 20e3, "relaxation_time_s": 0.5}]


def scene(mode="equibiaxial", **sections):
    data = {
        "device": {"mode": mode, "layer_thickness_m": 50e-6, "length_m": 0.01, "width_m": 0.01},
        "elastomer": {"shear_modulus_Pa": 50e3, "lock_Jm": 40.0, "relative_permittivity": 4.0},
        "electrodes": {"law": "constant", "sheet_resistance_ohm_per_sq": 1e3},
        "drive": {"series_resistance_ohm": 1e3},
        "analysis": {"kind": "transient", "segments": 4},
    }
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


@pytest.mark.parametrize("mode", ["equibiaxial", "pure_shear"])
def test_slow_ramp_without_inertia_follows_equilibrium_curve(mode):
    sc = scene(mode, membrane={"inertia": False}, drive={"waveform": "ramp", "amplitude_V": 800.0, "rise_s": 1.0},
               analysis={"t_end_s": 1.0, "rtol": 1e-8})
    r = Simulation(sc).run()
    mech = Mechanics.from_scene(sc)
    lam = r["stretch"]
    v2 = r["mean_square_voltage_V2"]
    lam_c = 4 ** (1 / 6) if mode == "equibiaxial" else 2.0
    lam_eq = np.array([1.0 if x == 0 else brentq(lambda z: mech.voltage_squared(z) - x, 1.0, lam_c) for x in v2])
    assert lam[-1] > 1.02
    # quasi-static: at every step the stretch is the relaxed equilibrium of its voltage (issue 2's curve)
    assert np.max(np.abs(lam - lam_eq)) < 1e-8
    qs = solve_quasistatic(sc.replace(analysis={"points": 200000}))
    first = qs.stretch < (qs.emi.stretch if qs.emi else np.inf)  # the first stable branch
    assert np.interp(np.sqrt(v2[-1]), qs.voltage_V[first], qs.stretch[first]) == pytest.approx(lam[-1], rel=1e-7)


@pytest.mark.parametrize("mode, factor", [("equibiaxial", 6.0), ("pure_shear", 4.0)])
def test_small_strain_step_relaxes_as_prony_sum(mode, factor):
    """Linear limit: s(t) = factor [mu_a eps + sum_k mu_k eps_k(t)], each eps_k relaxing with tau_k."""
    eps, t_r, t_end = 1e-5, 1e-3, 12.0
    sc = scene(mode, elastomer={"branches": BRANCHES},
               load={"kind": "prescribed", "times_s": [0.0, t_r, t_end], "stretches": [1.0, 1.0 + eps, 1.0 + eps]},
               drive={"waveform": "dc", "amplitude_V": 0.0}, analysis={"t_end_s": t_end, "rtol": 1e-9, "ledger": False})
    r = Simulation(sc).run()
    t = r.t
    s = r["reaction_force_N"] / Mechanics.from_scene(sc).face_area
    mu_a = 50e3
    expected = factor * mu_a * eps * np.minimum(t / t_r, 1.0)
    for b in BRANCHES:
        mu, tau = b["shear_modulus_Pa"], b["relaxation_time_s"]
        # ramp of rate eps/t_r into a Maxwell branch, then hold
        e_end = eps / t_r * tau * (1 - math.exp(-t_r / tau))
        e_k = np.where(t <= t_r, eps / t_r * tau * (1 - np.exp(-t / tau)), e_end * np.exp(-(t - t_r) / tau))
        expected = expected + factor * mu * e_k
    late = t > t_r
    assert np.max(np.abs(s[late] - expected[late])) < 2e-4 * np.max(np.abs(expected))
    assert s[-1] == pytest.approx(factor * mu_a * eps, rel=2e-3)


def test_creep_under_voltage_step_ends_at_relaxed_equilibrium():
    sc = scene(elastomer={"branches": BRANCHES}, membrane={"damping_Pa_s": 50.0},
               drive={"waveform": "step", "amplitude_V": 600.0, "rise_s": 1e-3},
               analysis={"t_end_s": 15.0, "rtol": 1e-8})
    r = Simulation(sc).run()
    lam = r["stretch"]
    mech = Mechanics.from_scene(sc)
    lam_eq = [x for x in np.linspace(1.0, 1.5, 200001) if mech.voltage_squared(x) <= 600.0**2][-1]
    assert lam[-1] == pytest.approx(lam_eq, abs=2e-5)
    # and it creeps: the stretch right after the edge is well below the relaxed one (branches unrelaxed)
    early = lam[np.searchsorted(r.t, 0.01)]
    assert early - 1.0 < 0.6 * (lam_eq - 1.0)


JAC_CASES = [
    dict(mode="equibiaxial", membrane={"inertia": True, "damping_Pa_s": 3.0}),
    dict(mode="pure_shear", membrane={"inertia": True}),
    dict(mode="equibiaxial", membrane={"inertia": False, "damping_Pa_s": 5.0}),
    dict(mode="pure_shear", membrane={"inertia": False}),
    dict(mode="equibiaxial", load={"kind": "clamp", "stretch": 1.2}),
    dict(mode="equibiaxial", drive={"current_limit_A": 1e-3}, load={"spring_N_per_m": 20.0, "true_stress_Pa": 5e3}),
]


@pytest.mark.parametrize("case", JAC_CASES, ids=[str(i) for i in range(len(JAC_CASES))])
@pytest.mark.parametrize("below_max", [False, True])
def test_analytic_jacobian_equals_finite_differences(case, below_max, make_state):
    case = dict(case)
    mode = case.pop("mode")
    sc = scene(mode, elastomer={"branches": BRANCHES},
               electrodes={"law": "percolation", "sheet_resistance_ohm_per_sq": 1e5, "density_ratio": 3.0},
               drive={"waveform": "sine", "amplitude_V": 500.0, "frequency_Hz": 50.0,
                      "series_resistance_ohm": 2e3, **case.pop("drive", {})},
               analysis={"segments": 6, "ledger": False}, **case)
    s = DeaSystem.from_scene(sc, ledger=False)
    rng = np.random.default_rng(1)
    for _ in range(3):
        y = make_state(s, rng)
        s.lam_max = s.lam0 + (0.2 if below_max else -0.2)
        t = 0.0037
        J = s.jacobian_dense(t, y)
        Jfd = np.empty_like(J)
        for k in range(s.n):
            h = 1e-6 * max(1.0, abs(y[k])) if k in range(s.sU.start, s.sU.stop) else 1e-7
            yp_, ym = y.copy(), y.copy()
            yp_[k] += h
            ym[k] -= h
            Jfd[:, k] = (s.rhs(t, yp_) - s.rhs(t, ym)) / (2 * h)
        scale = np.abs(Jfd).max(axis=1, keepdims=True) + 1e-300
        assert np.max(np.abs(J - Jfd) / scale) < 1e-6


def reference_sine(rtol, N=8):
    return scene(elastomer={"branches": BRANCHES[:1]},
                 electrodes={"law": "percolation", "sheet_resistance_ohm_per_sq": 3e5, "density_ratio": 3.0},
                 drive={"waveform": "sine", "bias_V": 300.0, "amplitude_V": 200.0, "frequency_Hz": 200.0},
                 analysis={"t_end_s": 0.02, "rtol": rtol, "segments": N, "output_points": 2001,
                           "output_grid": "uniform"})  # runs compared sample by sample


def test_errors_against_tight_reference_fall_with_rtol():
    ref = Simulation(reference_sine(1e-11)).run()
    errs = []
    for rtol in (1e-4, 1e-6, 1e-8):
        d = Simulation(reference_sine(rtol)).run()
        errs.append((np.abs(d["stretch"] - ref["stretch"]).max() / np.ptp(ref["stretch"]),
                     np.abs(d["current_A"] - ref["current_A"]).max() / np.ptp(ref["current_A"])))
    e = np.array(errs)
    assert np.all(e[1:] < e[:-1] / 5), e
    assert e[-1, 0] < 1e-5 and e[-1, 1] < 1e-5


def link_current(result):
    """(v_s - v_1) / (R_s + r_1) at every output, state by state through the blocks."""
    s, sol = result.system, result.solution
    out = []
    for t, y, lam_max in zip(sol.t, sol.y, sol.lam_max):
        s.lam_max = lam_max  # the electrode's memory as it was at t
        out.append(s.context(t, y).el["I"][0])
    return np.array(out)


def test_terminal_current_is_the_rate_of_charge_and_beats_the_link_current():
    # Kirchhoff at the tab: the rate of the total charge equals the current through the feed, and at a loose
    # tolerance it is the more accurate of the two (the link current is a small difference of kilovolts)
    # a thick film on a stiff feed (the benchmark's): v_s - v_1 is ~1e-3 of the kilovolts across the film
    def kilovolt(rtol):
        return scene(device={"layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
                     elastomer={"branches": BRANCHES[:1]},
                     electrodes={"law": "percolation", "sheet_resistance_ohm_per_sq": 1e6, "memory": False},
                     drive={"waveform": "sine", "bias_V": 1500.0, "amplitude_V": 1000.0, "frequency_Hz": 200.0},
                     load={"prestretch": 1.5},
                     analysis={"t_end_s": 0.01, "rtol": rtol, "segments": 32, "output_points": 1001,
                               "output_grid": "uniform"})  # runs compared sample by sample

    ref_sim = Simulation(kilovolt(1e-11))
    assert ref_sim.plan.current_output == "rate_of_charge"
    ref = ref_sim.run()
    amp = np.ptp(ref["current_A"])
    assert np.abs(ref["current_A"] - link_current(ref)).max() / amp < 1e-6
    loose = Simulation(kilovolt(1e-4)).run()
    err_rate = np.abs(loose["current_A"] - ref["current_A"]).max() / amp
    err_link = np.abs(link_current(loose) - ref["current_A"]).max() / amp
    assert err_rate < err_link / 5, (err_rate, err_link)


def test_terminal_current_is_the_link_current_where_the_feed_drop_is_large():
    # the VHB step example: the feed drop is ~0.1 of the drive, no cancellation; and a limiter takes up the
    # drop whenever it acts
    from dynsim import builtin

    for sc in (builtin.load("vhb_step"), reference_sine(1e-6).replace(drive={"current_limit_A": 1e-4})):
        sim = Simulation(sc)
        assert sim.plan.current_output == "link"
        r = sim.run()
        i = r["current_A"]
        assert np.abs(i - link_current(r)).max() < 1e-12 * np.abs(i).max()


def test_pull_in_is_reported_with_time_and_stretch():
    from dynsim import builtin

    sc = builtin.load("vhb_pull_in")
    sim = Simulation(sc)
    r = sim.run()
    (ev,) = [e for e in r.events if e.name == "pull_in"]
    assert ev.action == "stop" and r.solution.stopped_early
    assert ev.stretch >= sim.plan.pull_in_stretch * (1 - 1e-9)
    assert 0 < ev.time_s < 1e-3  # within a millisecond
    assert ev.voltage_V > 2000.0
    for name in r.available():
        assert np.all(np.isfinite(r[name])), name


def test_solver_failure_raises_with_time_state_and_hint():
    from dynsim import builtin

    # absurd accuracy targets: IDA cannot converge, and says so through a SolverError (never success=False)
    sc = builtin.load("vhb_sine").replace(analysis={"rtol": 1e-14, "atol_stretch": 1e-300, "atol_voltage_V": 1e-300,
                                                    "t_end_s": 0.01})
    with pytest.raises(SolverError) as err:
        Simulation(sc).run()
    msg = str(err.value)
    assert "at t =" in msg and "stretch =" in msg and "hint:" in msg
    assert err.value.time_s is not None and 0.0 <= err.value.time_s < 0.01
    assert "stretch" in err.value.state


def test_runaway_without_events_runs_past_the_emi_without_nan():
    """A neo-Hookean film stepped far past its instability: with the pull-in event on, the run stops at the
    equibiaxial EMI stretch 4**(1/6) (MODEL.md section 4); with every event off, the same trajectory goes on
    through that point and runs away to many times the EMI stretch with the energy ledger closed. An IDA
    failure after the instability would be acceptable; a non-finite state is not (that is a bug, and it
    used to pass this test as a SolverError)."""
    from dynsim import builtin

    base = builtin.load("vhb_pull_in").replace(elastomer={"lock_Jm": math.inf, "branches": []},
                                               electrodes={"law": "constant"}, analysis={"t_end_s": 0.02})
    sim_ev = Simulation(base.replace(events={"pull_in": "stop", "percolation_loss": "off", "gent_lock": "off"}))
    emi = 4 ** (1 / 6)
    assert sim_ev.plan.pull_in_stretch == pytest.approx(emi, rel=1e-9)
    (ev,) = sim_ev.run().events
    assert ev.name == "pull_in" and ev.stretch == pytest.approx(emi, rel=1e-6) and 0 < ev.time_s < 1e-3

    sim = Simulation(base.replace(events={"pull_in": "off", "percolation_loss": "off", "gent_lock": "off"}))
    times = np.union1d(np.linspace(0.0, 0.02, 1001), [ev.time_s])
    try:
        r = sim.run(output_times=times)
    except SolverError as err:
        assert str(err).startswith("IDA failed"), err  # not "the solution became non-finite"
        assert err.time_s > ev.time_s and err.state["stretch"] > emi
        return
    lam = r["stretch"]
    # the event changes nothing before it: the free run passes the EMI where the event fired
    k = int(np.searchsorted(r.t, ev.time_s))
    assert r.t[k] == ev.time_s and lam[k] == pytest.approx(ev.stretch, rel=1e-9)
    assert lam.max() > 10 * emi  # it really ran away
    for name in r.available():
        assert np.all(np.isfinite(r[name])), name
    assert r.ledger()["relative_residual"] < 1e-6


@pytest.mark.parametrize("policy", ["stop", "flag"])
def test_gent_lock_event_stops_or_flags_as_the_scene_says(policy):
    from dynsim.kinematics import MODES, gent_lock_stretch

    Jm = 10.0
    lock = gent_lock_stretch(Jm, MODES["equibiaxial"])
    sc = scene(elastomer={"lock_Jm": Jm}, drive={"waveform": "dc", "amplitude_V": 0.0},
               load={"kind": "prescribed", "times_s": [0.0, 1.0], "stretches": [1.0, 1.0 + 0.995 * (lock - 1.0)]},
               events={"gent_lock": policy}, analysis={"t_end_s": 1.0, "ledger": False})
    r = Simulation(sc).run()
    (ev,) = [e for e in r.events if e.name == "gent_lock"]
    # fires where 1 % of the lock is left: I1 - 3 = 0.99 Jm
    assert MODES["equibiaxial"].I1(ev.stretch) - 3 == pytest.approx(0.99 * Jm, rel=1e-6)
    assert ev.action == policy
    if policy == "stop":
        assert r.solution.stopped_early and r.t[-1] == pytest.approx(ev.time_s)
    else:
        assert not r.solution.stopped_early and r.t[-1] == pytest.approx(1.0)
