"""The electrode as an RC line (MODEL.md section 6): ladder against the closed form, lumped limit, and the
stretch-dependent sheet resistance with its memory (section 5, seed Fig. 10b)."""

import numpy as np
import pytest

from dynsim.linearize import linearize
from dynsim.scene import Scene
from dynsim.simulation import Simulation
from dynsim.system import DeaSystem

R_SQ = 1e6


def clamped(N=8, lumped=False, law="constant", **drive):
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": 50e-6, "length_m": 0.02, "width_m": 0.01, "layers": 2},
        "elastomer": {"shear_modulus_Pa": 1e5, "relative_permittivity": 3.0},
        "electrodes": {"law": law, "sheet_resistance_ohm_per_sq": R_SQ},
        "drive": {"series_resistance_ohm": 0.0, **drive},
        "load": {"kind": "clamp", "stretch": 1.0},
        "analysis": {"kind": "transient", "segments": N, "electrode_model": "lumped" if lumped else "ladder",
                     "ledger": False},
    })


def line_RC(system):
    R, _ = system.line.line_resistance(R_SQ, 0.0, 1.0)
    C = system.C0 * system.N
    return R, C


def closed_form_Y(w, R, C):
    return np.sqrt(1j * w * C / R) * np.tanh(np.sqrt(1j * w * R * C))


def ladder_Y(N, w, lumped=False):
    s = DeaSystem.from_scene(clamped(N, lumped), ledger=False)
    y = np.zeros(s.n)
    return s, linearize(s, 0.0, y).admittance(w)


def test_line_resistance_and_capacitance_from_geometry():
    s, _ = ladder_Y(4, 1.0)
    R, C = line_RC(s)
    # top + bottom electrode in series, two layers in parallel: 2 R_sq L0 / (W0 n)
    assert R == pytest.approx(2 * R_SQ * 0.02 / (0.01 * 2), rel=1e-12)
    assert C == pytest.approx(2 * 3.0 * 8.8541878128e-12 * 0.02 * 0.01 / 50e-6, rel=1e-12)


@pytest.mark.parametrize("wRC", [1.0, 10.0, 100.0])
def test_ladder_admittance_converges_at_second_order(wRC):
    s, _ = ladder_Y(4, 1.0)
    R, C = line_RC(s)
    w = wRC / (R * C)
    exact = closed_form_Y(w, R, C)
    errs = []
    Ns = [8, 16, 32, 64]
    for N in Ns:
        _, Y = ladder_Y(N, w)
        errs.append(abs(Y[0] - exact) / abs(exact))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 1.8), (errs, orders)


def test_lumped_single_segment_is_C_in_series_with_R_over_3():
    s, _ = ladder_Y(1, 1.0, lumped=True)
    R, C = line_RC(s)
    for wRC in (1e-3, 1e-2, 1.0):
        w = wRC / (R * C)
        _, Y = ladder_Y(1, w, lumped=True)
        Z = 1.0 / Y[0]
        assert Z.real == pytest.approx(R / 3, rel=1e-8)
        assert Z.imag == pytest.approx(-1.0 / (w * C), rel=1e-10)
    # and it is the line's low-frequency limit: Z_line = 1/(jwC) + R/3 + O(w)
    w = 1e-3 / (R * C)
    Z_line = 1.0 / closed_form_Y(w, R, C)
    assert Z_line.real == pytest.approx(R / 3, rel=1e-5)


def test_transient_clamped_sine_matches_ladder_admittance():
    """IDA on the clamped line driven by a sine: the steady current's fundamental equals the ladder's Y."""
    s, _ = ladder_Y(8, 1.0)
    R, C = line_RC(s)
    f = 3.0 / (2 * np.pi * R * C)
    V = 100.0
    periods = 12
    scene = clamped(8, waveform="sine", amplitude_V=V, frequency_Hz=f)
    # the last two periods on exact sample times
    scene = scene.replace(analysis={"t_end_s": periods / f, "rtol": 1e-8, "output_points": periods * 400 + 1,
                                    "output_grid": "uniform"})
    r = Simulation(scene).run()
    _, Y = ladder_Y(8, 2 * np.pi * f)
    t, i = r["time_s"], r["current_A"]
    last = np.arange(len(t)) >= (periods - 2) * 400
    ph = np.exp(-2j * np.pi * f * t[last])
    I1 = 2 * np.trapezoid(i[last] * ph, t[last]) / (t[last][-1] - t[last][0])
    # the source is V sin(w t) = Im(V e^{jwt}): phasor -jV
    expected = Y[0] * (-1j * V)
    assert abs(I1 - expected) / abs(expected) < 2e-4
    # along the line the voltage lags and shrinks away from the tab (an RC line charging from one end)
    vseg = r.segment_voltages_V()[last]
    amp = np.ptp(vseg, axis=0)
    assert vseg.shape[1] == 8 and np.all(np.diff(amp) < 0)


def prescribed(stretches, times, memory=True, D=3.0, t=1.8):
    return Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": 50e-6},
        "elastomer": {"shear_modulus_Pa": 1e5, "lock_Jm": 50.0},
        "electrodes": {"law": "percolation", "sheet_resistance_ohm_per_sq": R_SQ, "density_ratio": D,
                       "exponent": t, "memory": memory},
        "drive": {"waveform": "dc", "amplitude_V": 0.0, "series_resistance_ohm": 1e3},
        "load": {"kind": "prescribed", "times_s": times, "stretches": stretches},
        "analysis": {"kind": "transient", "t_end_s": times[-1], "segments": 2, "ledger": False},
    })


def test_resistance_hysteresis_remembers_maximum_stretch():
    D, t, lam_max = 3.0, 1.8, 1.5
    r = Simulation(prescribed([1.0, lam_max, 1.0], [0.0, 1.0, 2.0], D=D, t=t)).run()
    lam = r["stretch"]
    R = r["sheet_resistance_ohm_per_sq"]
    time = r.t
    loading, unloading = time <= 1.0, time > 1.0
    # seed Sec. V: rho = rho0 / lam**2 against rho_c (loading) and rho_c lam_max / lam (unloading)
    R_load = R_SQ * ((D - 1) / (D / lam**2 - 1)) ** t
    R_unload = R_SQ * ((D - 1) / (D / lam**2 - lam_max / lam)) ** t
    assert np.allclose(R[loading], R_load[loading], rtol=1e-9)
    assert np.allclose(R[unloading], R_unload[unloading], rtol=1e-6)
    # the resistance does not return: at the end (stretch 1) it is above its rest value
    assert lam[-1] == pytest.approx(1.0, abs=1e-9)
    assert R[-1] / R_SQ == pytest.approx(((D - 1) / (D - lam_max)) ** t, rel=1e-6)
    assert R[-1] > 1.5 * R_SQ
    # without memory the resistance retraces the loading curve
    r2 = Simulation(prescribed([1.0, lam_max, 1.0], [0.0, 1.0, 2.0], memory=False, D=D, t=t)).run()
    assert r2["sheet_resistance_ohm_per_sq"][-1] == pytest.approx(R_SQ, rel=1e-9)


def test_loss_of_percolation_is_an_event_not_a_nan():
    D, t = 3.0, 1.8
    r = Simulation(prescribed([1.0, 2.0], [0.0, 1.0], D=D, t=t)).run()
    (ev,) = [e for e in r.events if e.name == "percolation_loss"]
    assert ev.action == "stop" and r.solution.stopped_early
    # fires where R reaches 1e4 R0: D / lam**2 - 1 = (D - 1) 1e-4**(1/t)
    lam_ev = np.sqrt(D / (1 + (D - 1) * 1e-4 ** (1 / t)))
    assert ev.stretch == pytest.approx(lam_ev, rel=1e-6)
    assert lam_ev < np.sqrt(D)
    for name in ("stretch", "sheet_resistance_ohm_per_sq", "current_A"):
        assert np.all(np.isfinite(r[name]))


def test_ideal_electrodes_are_one_segment_behind_the_source_resistance():
    """Sheet resistance 0: the plan takes one segment; the film charges as C behind R_s (tau = R_s C)."""
    from dynsim.mechanics import Mechanics

    sc = clamped(16).replace(electrodes={"sheet_resistance_ohm_per_sq": 0.0},
                             drive={"waveform": "dc", "amplitude_V": 100.0, "series_resistance_ohm": 1e5})
    C = float(Mechanics.from_scene(sc).capacitance(1.0))
    tau = 1e5 * C
    r = Simulation(sc.replace(analysis={"t_end_s": 5 * tau, "rtol": 1e-8})).run()
    assert r.system.N == 1
    t, v = r["time_s"], r["terminal_voltage_V"]
    assert np.max(np.abs(v - 100.0 * (1 - np.exp(-t / tau)))) < 1e-5 * 100.0
