"""Frequency responses: small signal against large signal, ngspice .ac, closed forms; blocking force."""

import math

import numpy as np
import pytest

from dynsim.analysis.blocking import LINE_3DB_wRC, blocking_force
from dynsim.analysis.frequency import large_signal, small_signal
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
    assert list(df.columns) == ["complex", "magnitude", "phase_deg", "dB"] and df.index.name == "f_Hz"
    path = fr.to_csv(tmp_path / "z.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert np.allclose(data["f_Hz"], fr.f_Hz)
    sysfrd = fr.to_control()
    assert np.allclose(np.asarray(sysfrd.omega), fr.omega_rad_per_s)
    ts = fr.to_touchstone(tmp_path / "act", kind="Z")
    import skrf

    back = skrf.Network(str(ts))
    assert np.allclose(back.z[:, 0, 0], fr.data, rtol=1e-6)
    fig = fr.bode()
    assert len(fig.axes) == 2
    assert fr.nyquist().axes


def test_unbiased_sine_moves_the_film_at_twice_the_drive_frequency():
    """The Maxwell stress goes as v**2: without bias the stretch has no first harmonic, a second one, and a
    mean above rest."""
    sc = membrane(drive={"bias_V": 0.0, "amplitude_V": 1000.0}, analysis={"periodic_tol": 1e-5})
    (st,) = large_signal(sc, np.array([20.0])).states
    X = st.harmonics["stretch"]
    assert st.converged
    assert abs(X[1]) < 1e-3 * abs(X[2])
    assert X[0].real > Mechanics.from_scene(sc).rest_stretch()
