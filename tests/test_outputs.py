"""Every named output against an independent relation written here from MODEL.md (issue 9 items 1 and 13).

Transient outputs (``dynsim.result.OUTPUTS`` plus ``viscous_stretch_k``) and small-signal outputs
(``dynsim.linearize.TRANSFER_UNITS``) each have an entry in a table that names the relation it must satisfy;
a test fails when an output has no entry, so a new output must bring its relation. The physics below is
written from MODEL.md with the kinematics of section 1 (``lambda1 lambda2 lambda3 = 1``), not from dynsim's
helpers, so a wrong factor, exponent, unit or sign in an output shows up as a failed relation.

Kinetic energy factor (MODEL.md section 4). A membrane whose centre is fixed stretches homogeneously: the
material point at reference position ``x`` in ``[-L0/2, L0/2]`` moves to ``lam x`` at velocity ``x dlam/dt``.
The kinetic energy of the film (section ``n H W0``) moving in direction 1 is
``(1/2) rho n H W0 int x**2 dx (dlam/dt)**2 = (1/2) rho V (L0**2/12) (dlam/dt)**2``, so ``kappa = 12``; the
equibiaxial film moves the same way in direction 2, so ``T = (m/2) V (rho L0**2/kappa) (dlam/dt)**2`` with
``m = 2`` (equibiaxial) or ``1`` (pure shear). It is the energy whose rate is the inertial term's power:
``dT/dt = m V (rho L0**2/kappa) dlam/dt d2lam/dt2``, the force balance's inertia times the stress power
``m V s dlam/dt``. ``kinetic_energy`` below computes ``int x**2 dx`` by quadrature.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, simpson
from scipy.optimize import brentq

from dynsim.analysis.frequency import small_signal
from dynsim.linearize import TRANSFER_UNITS
from dynsim.result import OUTPUTS
from dynsim.scene import Scene
from dynsim.simulation import Simulation

EPS0 = 8.8541878128e-12
MODES = ("equibiaxial", "pure_shear")

# -- independent physics (MODEL.md), in terms of the principal stretches -----------------------------------


def lam2_of(mode, lam):
    return lam if mode == "equibiaxial" else 1.0 + 0.0 * lam


def lam3_of(mode, lam):
    return 1.0 / (lam * lam2_of(mode, lam))  # incompressible


def multiplicity(mode):
    return 2 if mode == "equibiaxial" else 1


def I1_of(mode, lam):
    return lam**2 + lam2_of(mode, lam) ** 2 + lam3_of(mode, lam) ** 2


def gent_W(I1, mu, Jm):
    """MODEL.md section 2: Gent (neo-Hookean for Jm = inf) energy per reference volume [J/m^3]."""
    return 0.5 * mu * (I1 - 3.0) if math.isinf(Jm) else -0.5 * mu * Jm * np.log(1.0 - (I1 - 3.0) / Jm)


def gent_s(mode, lam, mu, Jm):
    """MODEL.md section 2: nominal stress conjugate to lam [Pa]."""
    g = 1.0 - (I1_of(mode, lam) - 3.0) / Jm
    if mode == "equibiaxial":
        return mu * (lam - lam**-5) / g
    return mu * (lam - lam**-3) / g


def branch_s(mode, lam, xi, mu, Jm):
    """MODEL.md section 3: Maxwell branch stress. Equibiaxial as written there; pure shear from the same
    energy with the spring at lam / xi: s = (1/xi) dW/dlam_e."""
    le = lam / xi
    if mode == "equibiaxial":
        g = 1.0 - (2 * le**2 + le**-4 - 3.0) / Jm
        return mu * (lam / xi**2 - xi**4 / lam**5) / g
    g = 1.0 - (le**2 + le**-2 - 2.0) / Jm
    return mu * (le - le**-3) / g / xi


def branch_flow(mode, lam, xi, mu, Jm, eta):
    """MODEL.md section 3: dxi/dt. Pure shear derived from the power balance: the spring releases
    -dW/dt|lam = lam_e W'(lam_e) d (d = xi'/xi) into a dashpot dissipating 2 eta D:D = 4 eta d**2
    (D = d diag(1, 0, -1)), so d = mu (lam_e**2 - lam_e**-2) / (4 eta g)."""
    le = lam / xi
    if mode == "equibiaxial":
        g = 1.0 - (2 * le**2 + le**-4 - 3.0) / Jm
        return xi / (6 * eta) * mu * (le**2 - le**-4) / g
    g = 1.0 - (le**2 + le**-2 - 2.0) / Jm
    return xi * mu * (le**2 - le**-2) / (4 * eta * g)


def permittivity(sc):
    return EPS0 * sc.elastomer.relative_permittivity


def capacitance(sc, lam):
    """n kappa_c eps (current area) / (current thickness): MODEL.md sections 1 and 5 [F]."""
    d, mode = sc.device, sc.device.mode
    area = d.length_m * d.width_m * lam * lam2_of(mode, lam)
    return d.layers * sc.electrodes.capacitance_factor * permittivity(sc) * area / (d.layer_thickness_m * lam3_of(mode, lam))


def maxwell_s(sc, lam, v2):
    """Nominal electrical stress from the true Maxwell stress eps E**2 (E = phi / (H lam3)) on the current
    face W0 lam2 n H lam3, per reference face W0 n H; kappa_c scales the co-energy (section 5)."""
    mode, H = sc.device.mode, sc.device.layer_thickness_m
    E2 = v2 / (H * lam3_of(mode, lam)) ** 2
    return sc.electrodes.capacitance_factor * permittivity(sc) * E2 * lam2_of(mode, lam) * lam3_of(mode, lam)


def electrode_weight(sc):
    """n + 1 electrode layers of thickness t_p add their stress weighted by t_p / H per layer (seed Eq. 29)."""
    return (sc.device.layers + 1) * sc.electrodes.thickness_m / (sc.device.layers * sc.device.layer_thickness_m)


def elastic_s(sc, lam):
    mode = sc.device.mode
    s = gent_s(mode, lam, sc.elastomer.shear_modulus_Pa, sc.elastomer.lock_Jm)
    return s + electrode_weight(sc) * gent_s(mode, lam, sc.electrodes.shear_modulus_Pa, math.inf)


def face_area(sc):
    return sc.device.width_m * sc.device.layers * sc.device.layer_thickness_m


def volume(sc):
    d = sc.device
    return d.layers * d.layer_thickness_m * d.length_m * d.width_m


def load_s(sc, lam):
    """Force-type loads (MODEL.md section 4): dead load F / (W0 n H); a true stress on the current section
    (elastomer plus electrodes) W0 lam2 lam3 (n H + (n + 1) t_p), per W0 n H; an edge spring k L0 dlam."""
    ld, mode = sc.load, sc.device.mode
    s = ld.dead_load_N / face_area(sc)
    s = s + ld.true_stress_Pa * lam2_of(mode, lam) * lam3_of(mode, lam) * (1.0 + electrode_weight(sc))
    rest = ld.spring_rest_stretch if ld.spring_rest_stretch is not None else 1.0
    return s - ld.spring_N_per_m * sc.device.length_m * (lam - rest) / face_area(sc)


def line_resistance(sc, R_sq, lam):
    """MODEL.md section 5: each electrode R_sq L0 lam1 / (W0 lam2); top and bottom in series, n layers in
    parallel."""
    d = sc.device
    return 2.0 * R_sq * d.length_m * lam / (d.width_m * lam2_of(d.mode, lam) * d.layers)


def percolation_R_sq(sc, lam, lam_max, lam_dep):
    """MODEL.md section 5: R_sq ~ 1/(rho - rho_c_eff)**t, rho = rho0 / (lam1 lam2) relative to the state the
    mat was deposited in (R_sq = R_sq0 there), threshold rho_c lam_max / lam when unloading below lam_max."""
    e, mode = sc.electrodes, sc.device.mode
    D = e.density_ratio
    A_rel = lam * lam2_of(mode, lam) / (lam_dep * lam2_of(mode, lam_dep))
    threshold = np.maximum(1.0, lam_max / lam) if e.memory else 1.0
    return e.sheet_resistance_ohm_per_sq * ((D - 1.0) / (D / A_rel - threshold)) ** e.exponent


def kinetic_energy(sc, rate):
    """(m/2) V (rho L0**2 / kappa) (dlam/dt)**2 from the velocity field x dlam/dt (module docstring)."""
    d = sc.device
    L0 = d.length_m
    x = np.linspace(-L0 / 2, L0 / 2, 11)
    int_x2 = simpson(x**2, x=x)  # = L0**3 / 12 (Simpson: exact for x**2): the centre-fixed membrane, kappa = 12
    assert sc.membrane.kappa == 12.0
    film = 0.5 * sc.elastomer.density_kg_per_m3 * d.layers * d.layer_thickness_m * d.width_m * int_x2 * rate**2
    return multiplicity(d.mode) * film


def step_voltage(sc, t):
    dr = sc.drive
    return dr.bias_V + dr.amplitude_V * np.clip((t - dr.start_s) / dr.rise_s, 0.0, 1.0)


def equilibrium_stretch(sc, V, lo=1.0, hi=3.0):
    """Relaxed stretch at tab voltage V: s_load + s_e = s_elastic (MODEL.md section 4), first root above lo."""
    def f(lam):
        return load_s(sc, lam) + maxwell_s(sc, lam, V**2) - elastic_s(sc, lam)
    grid = np.linspace(lo, hi, 20001)
    vals = f(grid)
    k = int(np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0][0])
    return brentq(f, grid[k], grid[k + 1], xtol=1e-15, rtol=1e-15)


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def d_dt(r, name):
    """Second-order finite difference of an output on the (non-uniform) output grid."""
    return np.gradient(r[name], r.t)


def away_from_corners(r, sc, width=2):
    """Mask of output samples at least ``width`` samples from a drive corner (rates have kinks there)."""
    keep = np.ones(len(r.t), bool)
    corners = [sc.drive.start_s, sc.drive.start_s + sc.drive.rise_s, *sc.load.times_s]
    for c in corners:
        k = int(np.searchsorted(r.t, c))
        keep[max(k - width, 0):k + width + 1] = False
    keep[:width] = keep[-width:] = False
    return keep


# -- the scenes --------------------------------------------------------------------------------------------
def film(mode, **over):
    """Two layers of a Gent film with stiff electrodes and partial coverage: every factor is not 1."""
    data = {
        "device": {"mode": mode, "layers": 2, "layer_thickness_m": 50e-6, "length_m": 0.01, "width_m": 0.008},
        "elastomer": {"shear_modulus_Pa": 50e3, "lock_Jm": 30.0, "relative_permittivity": 4.5,
                      "density_kg_per_m3": 1100.0},
        "electrodes": {"law": "constant", "sheet_resistance_ohm_per_sq": 1e4, "thickness_m": 2e-6,
                       "shear_modulus_Pa": 1e5, "capacitance_factor": 0.85},
        "drive": {"waveform": "step", "amplitude_V": 700.0, "start_s": 1e-5, "rise_s": 1e-4,
                  "series_resistance_ohm": 1e3},
        "analysis": {"kind": "transient", "segments": 8, "rtol": 1e-8, "output_points": 2001, "output_grid": "uniform"},
    }
    return Scene.from_dict(data).replace(**over)  # replace: a new waveform drops the step's keys


def dc_scene(mode):
    """Quasi-static film under a dead load, a true stress and a spring, stepped to 700 V through 300 kOhm
    and left to settle (RC ~ 35 us, resolved by the 1 us samples; t_end 2 ms): a DC equilibrium at the end."""
    return film(mode, membrane={"inertia": False}, drive={"series_resistance_ohm": 3e5},
                load={"dead_load_N": 0.01, "true_stress_Pa": 4e3, "spring_N_per_m": 1.0, "spring_rest_stretch": 1.05},
                analysis={"t_end_s": 2e-3})


def ring_scene(mode):
    """Inertial film with a Maxwell branch and damping on percolating electrodes that remember their
    maximum stretch, prestretched, stepped through a resistive line: it rings at ~1 kHz and relaxes."""
    return film(mode, elastomer={"branches": [{"shear_modulus_Pa": 20e3, "relaxation_time_s": 2e-3, "lock_Jm": 40.0}]},
                electrodes={"law": "percolation", "sheet_resistance_ohm_per_sq": 3e5, "density_ratio": 3.0,
                            "exponent": 1.8, "memory": True},
                membrane={"inertia": True, "damping_Pa_s": 2.0}, load={"prestretch": 1.1},
                analysis={"t_end_s": 8e-3})


def clamp_scene(mode):
    """Film clamped at stretch 1 (blocking), the tab driven directly (R_s = 0) through a 32-segment line of
    RC ~ 0.1 ms: the far end follows the exact RC-line solution."""
    return film(mode, electrodes={"sheet_resistance_ohm_per_sq": 1e6},
                drive={"series_resistance_ohm": 0.0, "start_s": 0.0, "rise_s": 2e-5},
                load={"kind": "clamp", "stretch": 1.0}, analysis={"segments": 32, "t_end_s": 6e-4})


def prescribed_scene(mode):
    """Stretch history 1 -> 1.3 -> 1.15 with a Maxwell branch under 500 V (reaction force, viscous flow)."""
    return film(mode, elastomer={"branches": [{"shear_modulus_Pa": 30e3, "relaxation_time_s": 1e-3}]},
                drive={"amplitude_V": 500.0},
                load={"kind": "prescribed", "times_s": [0.0, 2e-3, 4e-3], "stretches": [1.0, 1.3, 1.15]},
                analysis={"t_end_s": 5e-3})


SCENES = {"dc": dc_scene, "ring": ring_scene, "clamp": clamp_scene, "prescribed": prescribed_scene}


@pytest.fixture(scope="module")
def runs():
    """(kind, mode) -> (scene, TransientResult), each run once for the module."""
    cache = {}

    def get(kind, mode):
        if (kind, mode) not in cache:
            sc = SCENES[kind](mode)
            cache[kind, mode] = (sc, Simulation(sc).run())
        return cache[kind, mode]

    return get


# -- the relations, one per output -------------------------------------------------------------------------
def check_time(runs, mode):
    for kind in SCENES:
        sc, r = runs(kind, mode)
        t = r["time_s"]
        assert t[0] == 0.0 and t[-1] == pytest.approx(sc.analysis.t_end_s, rel=1e-12) and np.all(np.diff(t) > 0)
        assert np.array_equal(t, r.t)


def check_stretch(runs, mode):
    # the DC equilibrium of MODEL.md section 4 at the settled tab voltage
    sc, r = runs("dc", mode)
    V = r["terminal_voltage_V"][-1]
    assert V == pytest.approx(700.0, rel=1e-9)
    assert r["stretch"][-1] == pytest.approx(equilibrium_stretch(sc, V), rel=1e-8)
    # at rest (no voltage): the zero-voltage equilibrium under the loads
    assert r["stretch"][0] == pytest.approx(equilibrium_stretch(sc, 0.0), rel=1e-10)
    # the clamp and the prescribed history hold the stretch
    sc, r = runs("prescribed", mode)
    assert np.allclose(r["stretch"], np.interp(r.t, sc.load.times_s, sc.load.stretches), rtol=1e-10, atol=0)


def check_stretch_rate(runs, mode):
    # every branch of the rate: inertial state, algebraic (IDA's y'), prescribed slope; against d(stretch)/dt
    for kind in ("ring", "dc", "prescribed"):
        sc, r = runs(kind, mode)
        keep = away_from_corners(r, sc)
        rate = r["stretch_rate_per_s"]
        assert np.ptp(rate[keep]) > 0
        assert rel_err(rate[keep], d_dt(r, "stretch")[keep]) < 2e-3, kind


def check_thickness_stretch(runs, mode):
    sc, r = runs("ring", mode)
    lam = r["stretch"]
    assert np.allclose(r["thickness_stretch"] * lam * lam2_of(mode, lam), 1.0, rtol=1e-13)


def check_thickness(runs, mode):
    sc, r = runs("ring", mode)
    assert np.allclose(r["thickness_m"], sc.device.layer_thickness_m * lam3_of(mode, r["stretch"]), rtol=1e-13)
    # a volume-preserving layer: thickness times area is the reference volume of one layer
    A0H = sc.device.length_m * sc.device.width_m * sc.device.layer_thickness_m
    assert np.allclose(r["thickness_m"] * r["area_m2"], A0H, rtol=1e-13)


def check_area(runs, mode):
    sc, r = runs("ring", mode)
    lam = r["stretch"]
    A = sc.device.length_m * lam * sc.device.width_m * lam2_of(mode, lam)
    assert np.allclose(r["area_m2"], A, rtol=1e-13)


def check_source_voltage(runs, mode):
    for kind in ("dc", "ring", "clamp"):
        sc, r = runs(kind, mode)
        assert np.allclose(r["source_voltage_V"], step_voltage(sc, r.t), rtol=1e-13, atol=0)


def check_terminal_voltage(runs, mode):
    # the tab sits behind the source resistance: v_tab = v_s - R_s i
    for kind in ("dc", "ring", "prescribed"):
        sc, r = runs(kind, mode)
        expect = r["source_voltage_V"] - sc.drive.series_resistance_ohm * r["current_A"]
        assert rel_err(r["terminal_voltage_V"], expect) < 1e-8, kind
    sc, r = runs("clamp", mode)  # R_s = 0: the tab is the source
    assert rel_err(r["terminal_voltage_V"], r["source_voltage_V"]) < 1e-8


def check_current(runs, mode):
    # Kirchhoff at the tab: the terminal current is the rate of the total charge; at DC it is gone
    for kind in ("dc", "clamp", "prescribed"):
        sc, r = runs(kind, mode)
        keep = away_from_corners(r, sc)
        assert rel_err(r["current_A"][keep], d_dt(r, "charge_C")[keep]) < 3e-3, kind
    sc, r = runs("dc", mode)
    assert abs(r["current_A"][-1]) < 1e-9 * np.max(np.abs(r["current_A"]))


def check_charge(runs, mode):
    # at the DC equilibrium the charge is C(lam) V (MODEL.md section 1 with kappa_c, n layers)
    sc, r = runs("dc", mode)
    assert r["charge_C"][-1] == pytest.approx(capacitance(sc, r["stretch"][-1]) * 700.0, rel=1e-8)
    assert r["charge_C"][0] == 0.0
    # and it is the integral of the current
    sc, r = runs("dc", mode)

    q = cumulative_trapezoid(r["current_A"], r.t, initial=0.0)
    assert rel_err(q, r["charge_C"]) < 1e-4


def check_capacitance(runs, mode):
    # charge over voltage at a DC equilibrium, and n kappa_c eps A0 c(lam) / H at every stretch
    sc, r = runs("dc", mode)
    assert r["capacitance_F"][-1] == pytest.approx(r["charge_C"][-1] / r["terminal_voltage_V"][-1], rel=1e-8)
    for kind in ("dc", "ring", "prescribed"):
        sc, r = runs(kind, mode)
        assert np.allclose(r["capacitance_F"], capacitance(sc, r["stretch"]), rtol=1e-13), kind
    # it grows with the stretch
    sc, r = runs("prescribed", mode)
    up = np.diff(r["stretch"]) > 0
    assert np.all(np.diff(r["capacitance_F"])[up] > 0)


def check_sheet_resistance(runs, mode):
    # constant law
    sc, r = runs("dc", mode)
    assert np.all(r["sheet_resistance_ohm_per_sq"] == sc.electrodes.sheet_resistance_ohm_per_sq)
    # percolation with dilution from the deposition (rest) state; the memory from the sampled maximum
    sc, r = runs("ring", mode)
    lam = r["stretch"]
    lam_max = np.maximum.accumulate(lam)
    R = percolation_R_sq(sc, lam, lam_max, lam[0])
    assert r["sheet_resistance_ohm_per_sq"][0] == pytest.approx(sc.electrodes.sheet_resistance_ohm_per_sq, rel=1e-12)
    loading = lam >= lam_max
    assert np.any(~loading) and np.any(loading[1:])
    assert rel_err(r["sheet_resistance_ohm_per_sq"][loading], R[loading]) < 1e-12
    # unloading: the remembered maximum between samples is a little above the sampled one
    assert rel_err(r["sheet_resistance_ohm_per_sq"], R) < 1e-4
    # and the memory is real: unloading keeps the resistance above the no-memory law
    R_free = percolation_R_sq(sc.replace(electrodes={"memory": False}), lam, lam, lam[0])
    ratio = r["sheet_resistance_ohm_per_sq"] / R_free
    assert np.min(ratio[~loading]) > 1.0 - 1e-12
    unloaded = lam < lam_max * (1.0 - 1e-6)  # clearly below the maximum, not within its rounding
    assert np.any(unloaded) and np.min(ratio[unloaded]) > 1.0


def check_electrode_resistance(runs, mode):
    for kind in ("dc", "ring"):
        sc, r = runs(kind, mode)
        expect = line_resistance(sc, r["sheet_resistance_ohm_per_sq"], r["stretch"])
        assert np.allclose(r["electrode_resistance_ohm"], expect, rtol=1e-13), kind


def check_far_end_voltage(runs, mode):
    # at DC the whole line sits at the source voltage
    sc, r = runs("dc", mode)
    assert r["far_end_voltage_V"][-1] == pytest.approx(700.0, rel=1e-9)
    # clamped, tab driven by a ramp of rise tr to V: the open RC line's exact solution at the last
    # segment's centre x = (1 - 1/2N) L (the ladder is second order in 1/N):
    #   v(x, t) = V [r(t) - (4/pi) sum_k sin(a_k x/L)/(2k+1) (E_k(t) - E_k(t - tr))/(b_k tr)],
    #   a_k = (2k+1) pi/2, b_k = a_k**2 / (R C), E_k(t) = 1 - exp(-b_k t) for t > 0
    sc, r = runs("clamp", mode)
    R = line_resistance(sc, sc.electrodes.sheet_resistance_ohm_per_sq, 1.0)
    C = capacitance(sc, 1.0)
    N, V, tr = sc.analysis.segments, sc.drive.amplitude_V, sc.drive.rise_s
    t = r.t
    x = 1.0 - 0.5 / N
    k = np.arange(400)[:, None]
    a = (2 * k + 1) * np.pi / 2
    b = a**2 / (R * C)

    def E(tt):
        return np.where(tt > 0, -np.expm1(-b * np.maximum(tt, 0.0)), 0.0)

    ramp = np.clip(t / tr, 0.0, 1.0)
    v = V * (ramp - (4 / np.pi) * np.sum(np.sin(a * x) / (2 * k + 1) * (E(t) - E(t - tr)) / (b * tr), axis=0))
    assert np.max(np.abs(r["far_end_voltage_V"] - v)) < 2e-3 * V
    assert r["far_end_voltage_V"][-1] == pytest.approx(V, rel=1e-3)


def check_mean_square_voltage(runs, mode):
    # at DC every segment sits at the tab voltage
    sc, r = runs("dc", mode)
    assert r["mean_square_voltage_V2"][-1] == pytest.approx(700.0**2, rel=1e-9)
    # a line charging from the tab: the near segments lead, the far end lags, the mean lies between
    sc, r = runs("clamp", mode)
    ms, tab, far = r["mean_square_voltage_V2"], r["terminal_voltage_V"] ** 2, r["far_end_voltage_V"] ** 2
    assert np.all(ms <= tab * (1 + 1e-9)) and np.all(ms >= far * (1 - 1e-9))
    assert np.max(tab - ms) > 0.1 * 700.0**2


def check_maxwell_stress(runs, mode):
    for kind in ("dc", "ring", "clamp", "prescribed"):
        sc, r = runs(kind, mode)
        expect = maxwell_s(sc, r["stretch"], r["mean_square_voltage_V2"])
        assert np.allclose(r["maxwell_stress_Pa"], expect, rtol=1e-12), kind
    # MODEL.md section 4 as written: eps lam**3 <phi**2>/H**2 (equibiaxial), eps lam <phi**2>/H**2 (pure shear)
    sc, r = runs("prescribed", mode)
    lam = r["stretch"]
    power = 3 if mode == "equibiaxial" else 1
    H, kc = sc.device.layer_thickness_m, sc.electrodes.capacitance_factor
    assert np.allclose(r["maxwell_stress_Pa"], kc * permittivity(sc) * lam**power * r["mean_square_voltage_V2"] / H**2,
                       rtol=1e-12)


def check_elastic_stress(runs, mode):
    for kind in ("dc", "ring", "prescribed"):
        sc, r = runs(kind, mode)
        assert np.allclose(r["elastic_stress_Pa"], elastic_s(sc, r["stretch"]), rtol=1e-12), kind
    # at the DC equilibrium the loads and the Maxwell stress carry it (force balance)
    sc, r = runs("dc", mode)
    assert r["elastic_stress_Pa"][-1] == pytest.approx(r["load_stress_Pa"][-1] + r["maxwell_stress_Pa"][-1], rel=1e-8)


def check_viscous_stress(runs, mode):
    for kind in ("ring", "prescribed"):
        sc, r = runs(kind, mode)
        expect = sum(branch_s(mode, r["stretch"], r[f"viscous_stretch_{k}"], b.shear_modulus_Pa, b.lock_Jm)
                     for k, b in enumerate(sc.elastomer.branches))
        assert np.ptp(expect) > 0
        assert rel_err(r["viscous_stress_Pa"], expect) < 1e-12, kind
    sc, r = runs("dc", mode)
    assert np.all(r["viscous_stress_Pa"] == 0.0)


def check_load_stress(runs, mode):
    sc, r = runs("dc", mode)
    assert np.allclose(r["load_stress_Pa"], load_s(sc, r["stretch"]), rtol=1e-12)
    # the prestretch's dead load holds the relaxed film at the prestretch with no voltage
    sc, r = runs("ring", mode)
    assert r["load_stress_Pa"][0] == pytest.approx(elastic_s(sc, 1.1), rel=1e-12)
    sc, r = runs("prescribed", mode)
    assert np.all(r["load_stress_Pa"] == 0.0)


def check_reaction_force(runs, mode):
    # clamped at stretch 1: the clamp holds back the blocking stress eps E**2 (MODEL.md section 4) on the
    # face W0 n H (the force on the film, pushing against its expansion)
    sc, r = runs("clamp", mode)
    E2 = r["mean_square_voltage_V2"] / sc.device.layer_thickness_m**2
    eps = sc.electrodes.capacitance_factor * permittivity(sc)
    assert np.allclose(r["reaction_force_N"], -eps * E2 * face_area(sc), rtol=1e-12)
    assert r["reaction_force_N"][-1] == pytest.approx(-eps * (700.0 / sc.device.layer_thickness_m) ** 2 * face_area(sc),
                                                      rel=1e-3)
    # a prescribed history: the clamp carries springs plus branches minus the Maxwell stress
    sc, r = runs("prescribed", mode)
    lam = r["stretch"]
    b = sc.elastomer.branches[0]
    s = elastic_s(sc, lam) + branch_s(mode, lam, r["viscous_stretch_0"], b.shear_modulus_Pa, b.lock_Jm) \
        - maxwell_s(sc, lam, r["mean_square_voltage_V2"])
    assert rel_err(r["reaction_force_N"], s * face_area(sc)) < 1e-12
    # force loads: no clamp
    sc, r = runs("ring", mode)
    assert np.all(r["reaction_force_N"] == 0.0)


def check_electrostatic_energy(runs, mode):
    # Q**2 / 2C at the DC equilibrium
    sc, r = runs("dc", mode)
    Q = r["charge_C"][-1]
    assert r["electrostatic_energy_J"][-1] == pytest.approx(Q**2 / (2 * capacitance(sc, r["stretch"][-1])), rel=1e-8)
    # a charging line stores less than Q**2 / 2C: the far segments lag (sum q_j**2 / 2C_j >= (sum q_j)**2 / 2C)
    sc, r = runs("clamp", mode)
    W = r["charge_C"] ** 2 / (2 * capacitance(sc, 1.0))
    assert np.all(r["electrostatic_energy_J"] >= W * (1 - 1e-12))
    check_ledger(runs, mode)


def check_elastic_energy(runs, mode):
    for kind in ("dc", "ring", "prescribed"):
        sc, r = runs(kind, mode)
        lam = r["stretch"]
        I1 = I1_of(mode, lam)
        el, ed, d = sc.elastomer, sc.electrodes, sc.device
        U = volume(sc) * gent_W(I1, el.shear_modulus_Pa, el.lock_Jm)
        U = U + (d.layers + 1) * ed.thickness_m * d.length_m * d.width_m * gent_W(I1, ed.shear_modulus_Pa, math.inf)
        for k, b in enumerate(el.branches):
            U = U + volume(sc) * gent_W(I1_of(mode, lam / r[f"viscous_stretch_{k}"]), b.shear_modulus_Pa, b.lock_Jm)
        assert rel_err(r["elastic_energy_J"], U) < 1e-12, kind
    check_ledger(runs, mode)


def check_kinetic_energy(runs, mode):
    sc, r = runs("ring", mode)
    T = kinetic_energy(sc, r["stretch_rate_per_s"])
    assert np.max(T) > 0 and rel_err(r["kinetic_energy_J"], T) < 1e-12
    sc, r = runs("dc", mode)
    assert np.all(r["kinetic_energy_J"] == 0.0)
    check_ledger(runs, mode)


def check_ledger(runs, mode):
    """The energies close the balance of MODEL.md section 9 with every term at work."""
    sc, r = runs("ring", mode)
    led = r.ledger()
    assert led["relative_residual"] < 1e-6, led
    for k in ("electrostatic_change_J", "elastic_change_J", "electrode_dissipation_J", "viscous_dissipation_J",
              "damping_dissipation_J", "source_resistance_dissipation_J", "work_on_load_J"):
        assert abs(led[k]) > 1e-4 * led["source_energy_J"], k


def check_viscous_stretch(runs, mode):
    # MODEL.md section 3 flow rule against the finite-difference rate; relaxed at rest
    for kind in ("ring", "prescribed"):
        sc, r = runs(kind, mode)
        b = sc.elastomer.branches[0]
        xi = r["viscous_stretch_0"]
        assert xi[0] == pytest.approx(r["stretch"][0], rel=1e-14)
        flow = branch_flow(mode, r["stretch"], xi, b.shear_modulus_Pa, b.lock_Jm, b.shear_modulus_Pa * b.relaxation_time_s)
        keep = away_from_corners(r, sc)
        assert rel_err(d_dt(r, "viscous_stretch_0")[keep], flow[keep]) < 1e-3, kind


TRANSIENT_RELATIONS = {
    "time_s": (check_time, "starts at 0, ends at t_end, increasing"),
    "stretch": (check_stretch, "DC equilibrium of MODEL.md 4; the prescribed history"),
    "stretch_rate_per_s": (check_stretch_rate, "finite difference of the stretch"),
    "thickness_stretch": (check_thickness_stretch, "1 / (lambda1 lambda2)"),
    "thickness_m": (check_thickness, "H lambda3; thickness x area = A0 H"),
    "area_m2": (check_area, "A0 lambda1 lambda2"),
    "source_voltage_V": (check_source_voltage, "the step waveform"),
    "terminal_voltage_V": (check_terminal_voltage, "v_s - R_s i"),
    "current_A": (check_current, "d(charge)/dt; zero at DC"),
    "charge_C": (check_charge, "C V at DC; integral of the current"),
    "capacitance_F": (check_capacitance, "Q / V at DC; n kappa_c eps A0 c(lam) / H"),
    "electrode_resistance_ohm": (check_electrode_resistance, "2 R_sq L0 lam1 / (W0 lam2 n)"),
    "sheet_resistance_ohm_per_sq": (check_sheet_resistance, "percolation law with dilution and memory"),
    "far_end_voltage_V": (check_far_end_voltage, "exact RC line; the source at DC"),
    "mean_square_voltage_V2": (check_mean_square_voltage, "V**2 at DC; between far end and tab"),
    "maxwell_stress_Pa": (check_maxwell_stress, "eps lam**3 <phi**2>/H**2 resp. eps lam <phi**2>/H**2"),
    "elastic_stress_Pa": (check_elastic_stress, "Gent plus electrodes; DC force balance"),
    "viscous_stress_Pa": (check_viscous_stress, "sum of MODEL.md 3 branch stresses"),
    "load_stress_Pa": (check_load_stress, "dead load, true stress, spring; prestretch"),
    "reaction_force_N": (check_reaction_force, "-eps E**2 W0 n H at stretch 1; springs + branches - Maxwell"),
    "electrostatic_energy_J": (check_electrostatic_energy, "Q**2/2C at DC; ledger"),
    "elastic_energy_J": (check_elastic_energy, "V W_Gent + electrodes + branches; ledger"),
    "kinetic_energy_J": (check_kinetic_energy, "(m/2) V rho L0**2/kappa w**2; ledger"),
    "viscous_stretch_k": (check_viscous_stretch, "MODEL.md 3 flow rule"),
}


def test_every_transient_output_has_a_relation(runs):
    assert set(TRANSIENT_RELATIONS) == set(OUTPUTS) | {"viscous_stretch_k"}
    _, r = runs("ring", "equibiaxial")
    named = {("viscous_stretch_k" if n.startswith("viscous_stretch_") else n) for n in r.available()}
    assert named == set(TRANSIENT_RELATIONS)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", list(TRANSIENT_RELATIONS))
def test_transient_output(name, mode, runs):
    TRANSIENT_RELATIONS[name][0](runs, mode)


# -- small-signal outputs at low frequency against DC closed forms ---------------------------------------
LOADS = {"dead_load_N": 0.01, "true_stress_Pa": 4e3, "spring_N_per_m": 1.0, "spring_rest_stretch": 1.05}
BIAS_V = 500.0
F_LOW_HZ = 1e-2  # w / w_n ~ 1e-6 and w R C ~ 1e-7: the response is the quasi-static one to ~1e-7
F_MID_HZ = 10.0  # w R C ~ 1e-3: Re Z is the line's resistance to ~1e-7 (at F_LOW it drowns in rounding)


def ss_scene(mode, clamp):
    """The DC film's loads at a 500 V bias through 1 kOhm on a resistive 8-segment line; or clamped at 1.2."""
    load = {"kind": "clamp", "stretch": 1.2} if clamp else LOADS
    return film(mode, load=load, electrodes={"sheet_resistance_ohm_per_sq": 1e5},
                drive={"waveform": "sine", "bias_V": BIAS_V, "amplitude_V": 5.0, "series_resistance_ohm": 1e3},
                analysis={"kind": "small_signal"})


@pytest.fixture(scope="module")
def small():
    """(mode, clamped) -> (scene, operating stretch, {name: data at [F_LOW_HZ, F_MID_HZ]})."""
    cache = {}

    def get(mode, clamp):
        if (mode, clamp) not in cache:
            sc = ss_scene(mode, clamp)
            names = [n for n in TRANSFER_UNITS if clamp or n != "blocked_force_N"]
            ss = small_signal(sc, np.array([F_LOW_HZ, F_MID_HZ]), names)
            lam = 1.2 if clamp else equilibrium_stretch(sc, BIAS_V)
            assert ss[names[0]].meta["operating_stretch"] == pytest.approx(lam, rel=1e-10)
            cache[mode, clamp] = (sc, lam, {n: fr.data for n, fr in ss.items()})
        return cache[mode, clamp]

    return get


def quasi_static_slope(sc, lam):
    """dlam/dV of the relaxed curve V(lam) = sqrt((s_elastic - s_load) / (s_e per V**2)) (MODEL.md section 4)."""
    def V(x):
        return np.sqrt((elastic_s(sc, x) - load_s(sc, x)) / maxwell_s(sc, x, 1.0))
    h = 1e-6
    return 2 * h / (V(lam + h) - V(lam - h))


def differential_capacitance(sc, lam, dlam_dV):
    """dQ/dV of Q = C(lam(V)) V along the relaxed curve [F]."""
    h = 1e-6
    return capacitance(sc, lam) + BIAS_V * (capacitance(sc, lam + h) - capacitance(sc, lam - h)) / (2 * h) * dlam_dV


def ladder_resistance(sc, lam):
    """Low-frequency series resistance of the midpoint ladder: the current through link k is the share
    (N - k + 1)/N of the terminal current (uniform charging), so sum_k r_k ((N - k + 1)/N)**2 with
    r_1 = R/2N, r_k = R/N gives R (1/3 + 1/(6 N**2)) -> R/3, the continuous line's (MODEL.md section 6)."""
    N = sc.analysis.segments
    R = line_resistance(sc, sc.electrodes.sheet_resistance_ohm_per_sq, lam)
    share = np.arange(N, 0, -1) / N
    r = np.full(N, R / N)
    r[0] = R / (2 * N)
    assert np.sum(r * share**2) == pytest.approx(R * (1 / 3 + 1 / (6 * N**2)), rel=1e-12)
    return float(np.sum(r * share**2))


def ss_check_stretch(small, mode):
    sc, lam, d = small(mode, False)
    assert d["stretch"][0] == pytest.approx(quasi_static_slope(sc, lam), rel=1e-6)
    assert abs(small(mode, True)[2]["stretch"][0]) == 0.0


def ss_check_displacement(small, mode):
    sc, lam, d = small(mode, False)
    assert d["displacement_m"][0] == pytest.approx(sc.device.length_m * quasi_static_slope(sc, lam), rel=1e-6)


def ss_check_thickness_strain(small, mode):
    # lambda3 = 1 / (lambda1 lambda2): d lambda3 / lambda3 = -(d lambda1 / lambda1 + d lambda2 / lambda2)
    sc, lam, d = small(mode, False)
    h = 1e-7
    dlog_lam2 = (np.log(lam2_of(mode, lam + h)) - np.log(lam2_of(mode, lam - h))) / (2 * h)
    expect = -(1 / lam + dlog_lam2) * quasi_static_slope(sc, lam)
    assert d["thickness_strain"][0] == pytest.approx(expect, rel=1e-6)


def ss_check_current(small, mode):
    # per source volt: i = 1 / (R_s + Z_tab) -> j w dQ/dV at low frequency, and Re(1/i) -> R_s + R_ladder
    sc, lam, d = small(mode, False)
    w = 2 * np.pi * np.array([F_LOW_HZ, F_MID_HZ])
    Cd = differential_capacitance(sc, lam, quasi_static_slope(sc, lam))
    assert d["current_A"][0].imag / w[0] == pytest.approx(Cd, rel=1e-6)
    R_series = sc.drive.series_resistance_ohm + ladder_resistance(sc, lam)
    assert (1 / d["current_A"][1]).real == pytest.approx(R_series, rel=1e-6)
    sc, lam, d = small(mode, True)
    assert d["current_A"][0].imag / w[0] == pytest.approx(capacitance(sc, lam), rel=1e-6)


def ss_check_admittance(small, mode):
    # at the tab: Y -> j w dQ/dV (the film's motion adds V dC/dlam dlam/dV); clamped, j w C
    w = 2 * np.pi * F_LOW_HZ
    sc, lam, d = small(mode, False)
    assert d["admittance_S"][0].imag / w == pytest.approx(differential_capacitance(sc, lam, quasi_static_slope(sc, lam)),
                                                          rel=1e-6)
    sc, lam, d = small(mode, True)
    assert d["admittance_S"][0].imag / w == pytest.approx(capacitance(sc, lam), rel=1e-6)


def ss_check_impedance(small, mode):
    # at the tab (v_tab = v_s - R_s i, so R_s is not in it): Z ~ 1/(j w C) + R/3 (ladder: + R/6N**2)
    w = 2 * np.pi * np.array([F_LOW_HZ, F_MID_HZ])
    for clamp in (False, True):
        sc, lam, d = small(mode, clamp)
        C = capacitance(sc, lam) if clamp else differential_capacitance(sc, lam, quasi_static_slope(sc, lam))
        assert -1 / (w[0] * d["impedance_ohm"][0].imag) == pytest.approx(C, rel=1e-6)
        assert d["impedance_ohm"][1].real == pytest.approx(ladder_resistance(sc, lam), rel=1e-6)


def ss_check_blocked_force(small, mode):
    # d/dV of the blocking force: the Maxwell stress eps E**2 on the current face, per reference face W0 n H
    sc, lam, d = small(mode, True)
    h = 1e-3
    F = [face_area(sc) * maxwell_s(sc, lam, V**2) for V in (BIAS_V - h, BIAS_V + h)]
    assert d["blocked_force_N"][0] == pytest.approx((F[1] - F[0]) / (2 * h), rel=1e-6)


SMALL_SIGNAL_RELATIONS = {
    "stretch": (ss_check_stretch, "slope of the relaxed curve dlam/dV; 0 when clamped"),
    "displacement_m": (ss_check_displacement, "L0 dlam/dV"),
    "thickness_strain": (ss_check_thickness_strain, "-(dlam1/lam1 + dlam2/lam2) per V"),
    "current_A": (ss_check_current, "j w dQ/dV; Re 1/i = R_s + R(1/3 + 1/6N**2)"),
    "admittance_S": (ss_check_admittance, "j w dQ/dV at the tab; j w C clamped"),
    "impedance_ohm": (ss_check_impedance, "1/(j w C) + R(1/3 + 1/6N**2) at the tab"),
    "blocked_force_N": (ss_check_blocked_force, "d(eps E**2 x face)/dV"),
}


def test_every_small_signal_output_has_a_relation():
    assert set(SMALL_SIGNAL_RELATIONS) == set(TRANSFER_UNITS)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", list(SMALL_SIGNAL_RELATIONS))
def test_small_signal_output_at_low_frequency(name, mode, small):
    SMALL_SIGNAL_RELATIONS[name][0](small, mode)
