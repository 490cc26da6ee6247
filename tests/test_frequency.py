"""Frequency responses: small signal against large signal, ngspice .ac, closed forms; blocking force."""

import math

import numpy as np
import pytest

from dynsim.analysis.blocking import LINE_3DB_wRC, blocking_force
from dynsim.analysis.frequency import DEFAULT_TRANSFER as DEFAULT_NAMES, large_signal, small_signal
from dynsim.plan import planned_system as _system
from dynsim.mechanics import EPS0, Mechanics
from dynsim.scene import Scene
from dynsim.spice.export import small_signal_deck
from dynsim.spice.ngspice import run_ngspice


def membrane(**over):
    data = {
        "device": {"mode": "equibiaxial", "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"preset": "VHB4910_Wang2016"},
        "electrodes": {"law": "percolation", "sheet_resistance_ohm_per_sq": 1e7, "density_ratio": 3.0, "memory": False},
        "drive": {"waveform": "sine", "bias_V": 2000.0, "amplitude_V": 20.0, "series_resistance_ohm": 1e4},
        "load": {"prestretch": 3.0},
        "analysis": {"kind": "small_signal", "segments": 8, "rtol": 1e-8, "f_start_Hz": 5.0, "f_stop_Hz": 2000.0,
                     "frequency_points": 60},
    }
    for k, v in over.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


def test_small_and_large_signal_agree_at_small_amplitude():
    sc = membrane()
    f = np.array([8.0, 40.0, 150.0, 230.0, 400.0, 1500.0])  # across viscoelastic lag, resonance and roll-off
    ls = large_signal(sc, f)
    ss = small_signal(sc, f, ["stretch", "current_A"])
    for name in ("stretch", "current_A"):
        ratio = ls.fundamental(name, "").data / ss[name].data
        assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01, (name, ratio)
        assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 1.0, (name, ratio)
    for st in ls.states:
        assert st.periods >= 2
        assert st.thd("stretch") < 0.02  # 1 % amplitude: nearly linear
        if st.converged:  # a periodic orbit: the mean no longer drifts
            assert abs(st.mean_drift_per_period["stretch"]) < 1e-4 * np.ptp(st.series["stretch"])


def test_small_signal_agrees_with_ngspice_ac_on_the_exported_deck():
    sc = membrane()
    s = _system(sc)
    ac = run_ngspice(small_signal_deck(s, 5.0, 2000.0, 10)).plot("AC")
    f = ac["frequency"].real
    ss = small_signal(sc, f, ["stretch", "current_A"])
    assert np.max(np.abs(ac["v(lam)"] / ss["stretch"].data - 1)) < 1e-6
    assert np.max(np.abs(-ac["i(vsrc)"] / ss["current_A"].data - 1)) < 1e-6


def clamped_line(R_sq=1e6, R_s=0.0, N=64):
    return Scene.from_dict({
        "device": {"mode": "pure_shear", "layers": 4, "layer_thickness_m": 40e-6, "length_m": 0.02, "width_m": 0.01},
        "elastomer": {"shear_modulus_Pa": 2e5, "relative_permittivity": 3.0},
        "electrodes": {"law": "constant", "sheet_resistance_ohm_per_sq": R_sq},
        "drive": {"waveform": "sine", "bias_V": 500.0, "amplitude_V": 5.0, "series_resistance_ohm": R_s},
        "load": {"kind": "clamp", "stretch": 1.2},
        "analysis": {"kind": "blocking", "segments": N, "f_start_Hz": 1.0, "f_stop_Hz": 1e5, "frequency_points": 80,
                     "large_signal_points": 3},
    })


def test_clamped_electrical_response_matches_rc_line_closed_form():
    sc = clamped_line().replace(analysis={"f_stop_Hz": 1e4})  # up to w R C ~ 60
    lad = small_signal(sc, names=["admittance_S", "blocked_force_N"])
    ex = small_signal(sc, names=["admittance_S", "blocked_force_N"], exact_line=True)
    s = _system(sc)
    lam = 1.2
    R, _ = s.line.line_resistance(1e6, 0.0, lam)
    C = float(s.mech.capacitance(lam))
    w = 2 * np.pi * lad["admittance_S"].f_Hz
    Y = np.sqrt(1j * w * C / R) * np.tanh(np.sqrt(1j * w * R * C))
    assert np.allclose(ex["admittance_S"].data, Y, rtol=1e-12)
    assert np.max(np.abs(lad["admittance_S"].data / Y - 1)) < 2e-3  # the 64-segment ladder
    # blocked force: the mean segment voltage of the line per tab volt is tanh(s)/s
    sq = np.sqrt(1j * w * R * C)
    norm = lad["blocked_force_N"].data / lad["blocked_force_N"].data[0]
    assert np.max(np.abs(norm - np.tanh(sq) / sq)) < 2e-3


def test_lumped_membrane_resonance_matches_linearized_force_balance():
    """docs/frequency.md: w_n**2 = (s_el' - s_load' - e' V_b**2) / (rho L0**2 / kappa) with the voltage held."""
    sc = membrane(elastomer={"preset": None, "shear_modulus_Pa": 50e3, "lock_Jm": 80.0, "relative_permittivity": 4.8,
                             "density_kg_per_m3": 1000.0, "branches": []},
                  electrodes={"law": "constant", "sheet_resistance_ohm_per_sq": 10.0},
                  membrane={"damping_Pa_s": 0.5}, drive={"series_resistance_ohm": 1.0},
                  analysis={"segments": 1, "electrode_model": "lumped"})
    mech = Mechanics.from_scene(sc)
    from dynsim.linearize import operating_point

    s = _system(sc)
    lam = operating_point(s, 2000.0)[s.iL] + s.lam0
    k = mech.elastic_stiffness(lam) - mech.load_stiffness(lam) - mech.maxwell_coefficient_slope(lam) * 2000.0**2
    f_n = math.sqrt(k / mech.inertia) / (2 * math.pi)
    f = np.linspace(0.9 * f_n, 1.1 * f_n, 4001)
    ss = small_signal(sc, f, ["stretch"])["stretch"]
    f_peak = f[np.argmax(ss.magnitude)]
    assert f_peak == pytest.approx(f_n, rel=0.01)
    assert abs(f_peak / f_n - 1) < 2e-3  # lightly damped: the peak sits at w_n sqrt(1 - 2 zeta**2)


def test_blocking_force_dc_is_eps_E2_times_area_and_bandwidth_follows_the_line():
    sc = clamped_line(R_sq=1e6).replace(load={"stretch": 1.0})
    b = blocking_force(sc)
    E = 500.0 / 40e-6
    eps = 3.0 * EPS0
    W0, n, H, _L0 = 0.01, 4, 40e-6, 0.02
    # in-plane force on the face W0 n H: the blocking stress eps E**2 times that area (seed Eq. 3)
    assert b.blocking_force_dc_N == pytest.approx(eps * E**2 * W0 * n * H, rel=1e-12)
    # the Maxwell pressure eps E**2 on the electroded area L0 W0, per layer, is the same stress on another face
    assert b.blocking_force_dc_N / (W0 * n * H) == pytest.approx(eps * E**2, rel=1e-12)
    # large signal (1 % amplitude) on the small-signal curve
    ss_at = small_signal(sc, b.large_signal.f_Hz, ["blocked_force_N"])["blocked_force_N"].data
    ss_at = ss_at / ss_at[0] * (b.small_signal.data[0])
    assert np.max(np.abs(b.large_signal.data / ss_at - 1)) < 0.01
    # the bandwidth is the RC line's: |tanh(s)/s| = 1/sqrt(2) at w R C = 2.608 (R_s = 0, 64 segments)
    s3 = np.sqrt(1j * LINE_3DB_wRC)
    assert abs(np.tanh(s3) / s3) == pytest.approx(2**-0.5, rel=1e-10) and 2.5 < LINE_3DB_wRC < 2.7
    assert b.bandwidth_3db_Hz == pytest.approx(b.line_bandwidth_3db_Hz, rel=0.01)
    # ten times the sheet resistance, a tenth of the bandwidth
    b10 = blocking_force(sc.replace(electrodes={"sheet_resistance_ohm_per_sq": 1e7}), large=False)
    assert b10.bandwidth_3db_Hz == pytest.approx(b.bandwidth_3db_Hz / 10, rel=0.01)


def test_frequency_response_exports(tmp_path):
    fr = small_signal(clamped_line(N=8), names=["impedance_ohm"])["impedance_ohm"]
    df = fr.to_pandas()
    assert df.index.name == "f_Hz" and np.allclose(df.index, fr.f_Hz)
    # the same column names as the CSV, plus the complex value; name and unit kept
    assert list(df.columns) == ["tab_voltage_V_per_current_A_complex_ohm", *list(fr.columns())[1:]]
    assert df.attrs["name"] == "impedance_ohm" and df.attrs["unit"] == "ohm"
    assert df.attrs["output"] == "tab_voltage_V" and df.attrs["input"] == "current_A"
    assert np.allclose(df["tab_voltage_V_per_current_A_complex_ohm"].to_numpy(), fr.data)
    path = fr.to_csv(tmp_path / "z.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert np.allclose(data["f_Hz"], fr.f_Hz)
    assert np.allclose(data["tab_voltage_V_per_current_A_re_ohm"], fr.data.real, rtol=1e-9)
    ts = fr.to_touchstone(tmp_path / "act", kind="Z")
    import skrf

    back = skrf.Network(str(ts))
    assert np.allclose(back.z[:, 0, 0], fr.data, rtol=1e-6)
    fig = fr.bode()
    assert len(fig.axes) == 2
    assert fr.nyquist().axes


def test_to_control_names_its_signals_plots_with_bode_plot_and_evaluates_on_the_grid():
    """python-control's own tools take the export: named input and output (with units), bode_plot draws it,
    and the FRD evaluates to the data at the grid frequencies."""
    import matplotlib

    matplotlib.use("Agg")  # the test chooses the backend (the library never does)
    import control
    import matplotlib.pyplot as plt

    frs = small_signal(membrane(), np.geomspace(5.0, 2000.0, 40), ["stretch", "admittance_S"])
    for fr in frs.values():
        frd = fr.to_control()
        assert frd.input_labels == [fr.input_name] and frd.output_labels == [fr.output_name]
        for k in (0, 17, 39):
            assert complex(frd.eval(fr.omega_rad_per_s[k])) == pytest.approx(complex(fr.data[k]), rel=1e-12)
        cplt = control.bode_plot(frd)
        assert cplt.lines.size >= 2
        plt.close("all")
    assert frs["admittance_S"].to_control().input_labels == ["tab_voltage_V"]
    assert frs["admittance_S"].to_control().output_labels == ["current_A"]


@pytest.mark.parametrize("variant", ["inertial", "quasi_static", "clamped"])
def test_statespace_export_has_the_small_signal_response(variant):
    """The StateSpace (algebraic states eliminated by Kron reduction) has the small-signal sweep's response."""
    from dynsim.analysis.frequency import statespace

    if variant == "inertial":
        sc, names = membrane(), ["stretch", "displacement_m", "thickness_strain", "current_A"]
    elif variant == "quasi_static":  # no inertia, no damping: the force balance is an algebraic row
        sc, names = membrane(membrane={"inertia": False}), ["stretch", "current_A"]
    else:  # the prescribed stretch is an algebraic row
        sc, names = clamped_line(N=8), ["current_A", "blocked_force_N"]
    s = _system(sc)
    n_algebraic = len(s.algebraic_idx)
    assert n_algebraic == (0 if variant == "inertial" else 1)
    ss = statespace(sc, names)
    assert ss.nstates == s.n - n_algebraic and ss.input_labels == ["source_voltage_V"] and ss.output_labels == names
    f = np.geomspace(2.0, 5e3, 25)
    ref = small_signal(sc, f, names)
    H = ss(2j * np.pi * f)  # (outputs, inputs, frequencies)
    for k, n in enumerate(names):
        assert np.max(np.abs(H[k, 0] / ref[n].data - 1)) < 1e-9, n


def _fine_peak(sc, name, f_lo, f_hi):
    f = np.linspace(f_lo, f_hi, 40001)
    fr = small_signal(sc, f, [name])[name]
    return fr.dB.max(), f[np.argmax(fr.dB)]


def test_default_grid_resolves_the_resonance_peak_and_reports_the_pole():
    """vhb_small_signal: the default grid's peak of the stretch response is within 0.1 dB of a very fine grid's
    (log points alone missed it by 2.6 dB), and the resonance reported from the pencil's eigenvalues sits at
    the peak (lightly damped: the peak is at f0 sqrt(1 - 2 zeta**2))."""
    from dynsim import builtin

    sc = builtin.load("vhb_small_signal")
    ss = small_signal(sc, names=["stretch", "current_A"])
    fr = ss["stretch"]
    assert len(fr.f_Hz) == sc.analysis.frequency_points and np.all(np.diff(fr.f_Hz) > 0)
    (res,) = [r for r in fr.meta["resonances"] if 1.0 < r["f_Hz"] < 1e4]
    f0, z = res["f_Hz"], res["damping_ratio"]
    assert 0 < z < 0.1 and res["quality_factor"] == pytest.approx(1 / (2 * z), rel=1e-12)
    peak_dB, f_peak = _fine_peak(sc, "stretch", 0.9 * f0, 1.1 * f0)
    assert abs(fr.dB.max() - peak_dB) < 0.1
    assert abs(f_peak - f0 * math.sqrt(1 - 2 * z**2)) < 0.1 * z * f0
    # the current's local maximum near the resonance is on the grid too
    near = (ss["current_A"].f_Hz > f0 * (1 - 3 * z)) & (ss["current_A"].f_Hz < f0 * (1 + 3 * z))
    peak_i, _ = _fine_peak(sc, "current_A", f0 * (1 - 3 * z), f0 * (1 + 3 * z))
    assert abs(ss["current_A"].dB[near].max() - peak_i) < 0.1


def _gent_equibiaxial_stiffness(lam, mu, Jm):
    """d/dlam of MODEL.md section 2's s = mu (lam - lam**-5) / (1 - (2 lam**2 + lam**-4 - 3)/Jm), central
    difference of the closed form."""
    def s(x):
        return mu * (x - x**-5) / (1 - (2 * x**2 + x**-4 - 3) / Jm)
    h = 1e-6 * lam
    return (s(lam + h) - s(lam - h)) / (2 * h)


@pytest.mark.parametrize("c_d", [0.0, 12.0])
def test_resonance_of_an_unbiased_elastic_membrane_is_the_lumped_oscillator(c_d):
    """Without bias the film decouples from the charges: (rho L0**2/kappa) lam'' + c_d lam' + k dlam = 0 with
    k the Gent stiffness at the prestretch (dead load: no load stiffness). Pole pair: w0**2 = k / (rho L0**2 /
    kappa), zeta = c_d / (2 sqrt(k rho L0**2 / kappa))."""
    from dynsim.analysis.frequency import resonances

    mu, Jm, rho, L0, lam_p = 50e3, 80.0, 1000.0, 0.02, 2.0
    sc = membrane(elastomer={"preset": None, "shear_modulus_Pa": mu, "lock_Jm": Jm, "relative_permittivity": 4.8,
                             "density_kg_per_m3": rho, "branches": []},
                  membrane={"damping_Pa_s": c_d}, load={"prestretch": lam_p}, drive={"bias_V": 0.0})
    m = rho * L0**2 / 12.0
    k = _gent_equibiaxial_stiffness(lam_p, mu, Jm)
    w0 = math.sqrt(k / m)
    (r,) = resonances(sc)
    assert r.f_Hz == pytest.approx(w0 / (2 * math.pi), rel=1e-7)
    assert r.damping_ratio == pytest.approx(c_d / (2 * math.sqrt(k * m)), abs=1e-9)


def test_resonances_of_a_large_model_refined_from_a_coarse_one_match_the_dense_eigenvalues():
    """Above 200 states the coarse model's poles seed an inverse iteration on the full pencil: the same
    resonance as the dense eigen-solve of that pencil; and the sparse-path response peaks there."""
    from dynsim.linearize import Resonance, linearize, operating_point
    from dynsim.analysis.frequency import resonances

    sc = membrane(analysis={"segments": 240})
    s = _system(sc)
    lm = linearize(s, 0.0, operating_point(s, 2000.0))
    assert len(lm.M) > 200
    poles = lm.poles()
    dense = sorted((Resonance.from_pole(p) for p in poles if p.imag > 1e-6 * abs(p)
                    and 2.5 <= abs(p) / (2 * np.pi) <= 4000.0), key=lambda r: r.f_Hz)
    refined = resonances(sc, lm)  # seeded by the 64-segment model
    assert len(refined) == len(dense) >= 1
    for a, b, c in zip(refined, dense, lm.resonances((5.0, 2000.0), guesses=None)):  # c: seeded by QZ
        assert a.f_Hz == pytest.approx(b.f_Hz, rel=1e-7) and a.damping_ratio == pytest.approx(b.damping_ratio, rel=1e-5)
        assert a.f_Hz == pytest.approx(c.f_Hz, rel=1e-11) and a.damping_ratio == pytest.approx(c.damping_ratio, rel=1e-9)
    r = refined[0]
    f = np.linspace(0.95 * r.f_Hz, 1.05 * r.f_Hz, 801)
    fr = small_signal(sc, f, ["stretch"])["stretch"]  # the sparse solves (j w M - A) x = B
    assert abs(f[np.argmax(fr.magnitude)] - r.f_Hz * math.sqrt(1 - 2 * r.damping_ratio**2)) < 0.2 * r.damping_ratio * r.f_Hz


def test_column_names_follow_one_rule():
    """{output}_per_{input}_{re|im|mag}_{unit} and {output}_per_{input}_phase_deg, dimensionless written 1,
    in the small-signal and the blocking CSV columns."""
    import re

    from dynsim.frequency_response import unit_tag

    assert unit_tag("1/V") == "1_per_V" and unit_tag("A/V") == "A_per_V" and unit_tag("-") == "1"
    frs = small_signal(membrane(), np.geomspace(5.0, 2000.0, 5), DEFAULT_NAMES)
    expect = {"stretch": "stretch_per_source_voltage_V_re_1_per_V",
              "current_A": "current_A_per_source_voltage_V_re_A_per_V",
              "admittance_S": "current_A_per_tab_voltage_V_re_S",
              "impedance_ohm": "tab_voltage_V_per_current_A_re_ohm",
              "displacement_m": "displacement_m_per_source_voltage_V_re_m_per_V",
              "thickness_strain": "thickness_strain_per_source_voltage_V_re_1_per_V"}
    b = blocking_force(clamped_line(N=8).replace(analysis={"f_stop_Hz": 1e3, "frequency_points": 5}), large=False)
    responses = [*frs.values(), b.small_signal]
    for fr in responses:
        names = list(fr.columns())
        assert names[0] == "f_Hz"
        for col in names[1:]:
            m = re.fullmatch(r"(\w+?)_per_(\w+?)(_normalized)?_(?:(re|im|mag)_(\w+)|phase_deg)", col)
            assert m and m.group(1) == fr.output_name and m.group(2) == fr.input_name, col
            assert m.group(5) in (None, unit_tag(fr.unit)), col
    for n, col in expect.items():
        assert col in frs[n].columns()
    assert "blocked_force_N_per_source_voltage_V_normalized_mag_1" in b.small_signal.columns()


def test_plot_helpers_leave_the_matplotlib_backend_alone():
    """A user's backend survives every plot helper (they used to switch it to Agg)."""
    import os
    import subprocess
    import sys

    code = """
import matplotlib, numpy as np
before = matplotlib.get_backend()
from dynsim import plots
from dynsim.analysis.frequency import small_signal
from dynsim.analysis.quasistatic import solve_quasistatic
from tests.test_frequency import clamped_line
from conftest import film
fr = small_signal(clamped_line(N=4), np.geomspace(1.0, 1e3, 5), ["admittance_S"])["admittance_S"]
fr.bode(); fr.nyquist()
plots.plot_timeseries(np.arange(3.0), {"a": np.arange(3.0)})
plots.plot_quasistatic(solve_quasistatic(film(Jm=20.0)))
print(before, matplotlib.get_backend())
"""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "MPLBACKEND": "template", "PYTHONPATH": os.pathsep.join([root, os.path.join(root, "tests")])}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["template", "template"]


def test_unbiased_sine_moves_the_film_at_twice_the_drive_frequency():
    """The Maxwell stress goes as v**2: without bias the stretch has no first harmonic, a second one, and a
    mean above rest."""
    sc = membrane(drive={"bias_V": 0.0, "amplitude_V": 1000.0}, analysis={"periodic_tol": 1e-5})
    (st,) = large_signal(sc, np.array([20.0])).states
    X = st.harmonics["stretch"]
    assert st.converged
    assert abs(X[1]) < 1e-3 * abs(X[2])
    assert X[0].real > Mechanics.from_scene(sc).rest_stretch()


def test_strong_drive_gives_a_bounded_admissible_periodic_state_like_a_plain_transient():
    """vhb_sine at 209.6 Hz (2 kV + 1.5 kV): the linear start (swing +-2.1 about 3.22, second-order terms far
    larger) is rejected, the iteration warms up from the operating point and stays inside the Gent lock; its
    orbit lies within a plain transient's range from rest and has its swing (the old code returned a
    'steady state' at stretch 1e6)."""
    from dynsim import builtin
    from dynsim.analysis.frequency import periodic_steady_state
    from dynsim.simulation import Simulation

    f = 209.6
    sc = builtin.load("vhb_sine").replace(drive={"frequency_Hz": f})
    st = periodic_steady_state(sc.replace(analysis={"max_periods": 100}), f, ["stretch"])
    assert st.start.startswith("warm-up") and "linear start was rejected" in st.start
    lam = st.series["stretch"]
    lock = Mechanics.from_scene(sc).lock_stretch
    assert np.all(np.isfinite(lam)) and lam.min() > 1.0 and lam.max() < lock
    assert st.last_change < sc.analysis.periodic_tol or not st.converged
    r = Simulation(sc.replace(analysis={"t_end_s": 0.3, "output_points": 3001, "ledger": False})).run()
    lam_tr, t = r["stretch"], r["time_s"]
    last = t > t[-1] - 1 / f
    swing_tr = np.ptp(lam_tr[last])
    assert lam_tr.min() - 0.02 * swing_tr < lam.min() and lam.max() < lam_tr.max() + 0.02 * swing_tr
    assert np.ptp(lam) == pytest.approx(swing_tr, rel=0.1)


def test_a_linear_start_outside_the_domain_raises_with_the_frequency():
    """Insisting on the linear start where it is not admissible: a DynsimError naming the frequency, never a
    non-physical periodic state."""
    from dynsim import builtin
    from dynsim.analysis.frequency import periodic_steady_state
    from dynsim.errors import DynsimError

    sc = builtin.load("vhb_sine").replace(analysis={"max_periods": 5})
    with pytest.raises(DynsimError, match="209.6 Hz"):
        periodic_steady_state(sc, 209.6, ["stretch"], start="linear")


def test_domain_check_is_the_gent_lock_closed_form():
    """The admissible domain of an iterate ends where I1 - 3 reaches 99 % of Jm (the lock event's threshold),
    I1 = 2 lam**2 + lam**-4 (equibiaxial, MODEL.md section 1)."""
    from scipy.optimize import brentq

    from dynsim import builtin
    from dynsim.analysis.frequency import _domain_violation

    sc = builtin.load("vhb_sine")
    s = _system(sc)
    Jm = sc.elastomer.lock_Jm

    def at(used):
        lam = brentq(lambda x: (2 * x**2 + x**-4 - 3) / Jm - used, 1.0, 100.0, xtol=1e-14)
        y = np.zeros(s.n)
        y[s.iL] = lam - s.lam0
        y[s.sX] = lam - s.lam0  # branches relaxed
        return y

    assert _domain_violation(s, at(0.985)) is None
    assert "Gent lock" in _domain_violation(s, at(0.995))
    y = at(0.5)
    y[s.iL] = -s.lam0 - 0.1
    assert "<= 0" in _domain_violation(s, y)


def test_unconverged_points_are_marked_in_csv_summary_object_and_plot(tmp_path):
    """A large-signal point that does not converge within max_periods says so everywhere it shows."""
    import json

    from dynsim import builtin
    from dynsim.jobs import run_scene

    sc = builtin.load("vhb_small_signal").replace(analysis={
        "kind": "large_signal", "f_start_Hz": 50.0, "f_stop_Hz": 500.0, "large_signal_points": 2,
        "max_periods": 2, "periodic_tol": 1e-12, "pss_extrapolation": False})
    summary = run_scene(sc, tmp_path / "out")
    fr = json.loads((tmp_path / "out" / "summary.json").read_text())["frequency"]
    assert fr["converged"] == [False, False]
    assert [r["converged"] for r in fr["harmonics"]["stretch"]] == [False, False]
    assert all(r["periods"] == 2 and r["last_change"] > 1e-12 for r in fr["harmonics"]["stretch"])
    data = np.genfromtxt(tmp_path / "out" / "frequency.csv", delimiter=",", names=True)
    assert list(data["converged"]) == [0.0, 0.0]
    assert summary["frequency"]["resonances"] and (tmp_path / "out" / "bode_stretch.png").exists()
    sweep = large_signal(sc, np.array([50.0]))
    fund = sweep.fundamental("stretch", "1/V")
    assert fund.converged.tolist() == [False] and sweep.converged.tolist() == [False]
    fig = fund.bode()
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any("not converged" in lab for lab in labels)
