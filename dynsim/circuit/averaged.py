"""The cycle-averaged model of the boundary-conduction converters (issue 10 item 5; docs/circuits.md section 8).

A :func:`~dynsim.circuit.controllers.bcm_follower` converter (the ``buck_boost`` and ``flyback`` presets) moves
charge in triangular pulses of peak ``I_pk``; between pulses it idles while the tab voltage is within its band.
Averaged over a switching period the tab voltage follows the reference, lagging by about half the band (the
controller fires when the voltage leaves ``ref -+ band`` and stops near ``ref -+ band/2``: a play operator),
as fast as the converter's largest average current allows (pulses back to back). For runs of many actuation
cycles that stand-in is a Thevenin scene (:func:`averaged_scene`): ``[drive]`` a PWL waveform (the played and
rate-limited reference), a small series resistance and ``current_limit_A`` = the largest average current, so
that the averaged run is a plain ``Simulation(scene).run()`` without switching events.

The converter's energy is a per-pulse closed form (:func:`pulse_energies`) as a function of the tab voltage:
on-time and off-time of a triangular pulse ``t = L I_pk / V``, each element's conduction ``I_pk**2 R t / 3``,
the flyback's snubbers ``C dV**2`` per pulse and its leakage ``L_lk I_pk**2 / 2``, and the off-state
conductances' ``G V**2`` over the whole run. :func:`averaged_efficiency` integrates them over the averaged
run's port energy flow (per joule moved at the tab voltage of each row) and returns the dict of
:func:`dynsim.efficiency.efficiency_summary`, with the same keys.

Bandwidths: :func:`averaging_admissible` compares the BCM switching frequency with the actuator's mechanical
resonance and the reference's edges (the ripple must be filtered) and gives an estimated relative error of
the tab voltage (lag and ripple over the swing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..scene import Scene
from .presets import BuckBoost, Flyback, preset

#: series resistance of the stand-in: its drop at the largest average current is this fraction of the band
_DROP_SHARE = 0.05
#: switching frequency over the fastest actuator or reference bandwidth needed to average
ADMISSIBLE_RATIO = 10.0


def converter_of(scene: Scene) -> BuckBoost | Flyback:
    """The scene's BCM converter preset; SceneError for any other drive."""
    topo = scene.driver.topology
    if topo not in ("buck_boost", "flyback"):
        raise SceneError("driver.topology", topo or None,
                         "buck_boost or flyback (a bcm_follower converter) for the cycle-averaged model")
    return preset(topo, **scene.driver.parameters)


# -- one pulse in closed form ---------------------------------------------------------------------------------
@dataclass
class Pulse:
    """One triangular BCM pulse at tab voltage ``V`` (arrays over ``V``): its duration [s], the charge [C] and
    energy [J] it moves at the tab, the tab current's peak [A] and the energy each element dissipates [J]."""

    period_s: np.ndarray
    tab_charge_C: np.ndarray
    tab_energy_J: np.ndarray
    tab_peak_A: float
    losses_J: dict


def pulse_energies(conv: BuckBoost | Flyback, V, charging: bool, supply_V=None) -> Pulse:
    """A full pulse (to the peak current, back to zero) at tab voltage ``V`` [V], charging or discharging.

    Buck-boost (storage ``supply_V``, default the preset's): charging ramps ``L1`` with ``V_s - V`` through
    ``S1`` for ``t_on = L I / (V_s - V)`` and returns through ``S2`` for ``t_off = L I / V``; the tab carries the
    inductor current throughout, so it moves ``I (t_on + t_off) / 2``; discharging mirrors it. Flyback (supply
    ``V_in``, turns ``n``): the primary ramps for ``L_p I / V_in``, the secondary returns ``I/n`` for
    ``n L_m I / V``; the primary's leakage ``lf L_m I**2 / 2`` goes to its snubber (the secondary's on
    discharge); each snubber swings by ``V_in + V/n`` (primary) or ``n V_in + V`` (secondary) twice per
    pulse: ``C dV**2``; the returning winding starts at ``I_r = I sqrt(1 - C_eq dV**2 / (L_m I**2))``, the
    magnetising energy less what swings the snubbers (``C_eq = C_p + n**2 C_s``). Each loop's voltage is reduced by the mean resistive drop ``I R / 2`` (which also
    keeps ``t = L I / V`` finite at ``V = 0``)."""
    V = np.maximum(np.asarray(V, float), 0.0)
    if isinstance(conv, BuckBoost):
        Vs = conv.storage_V if supply_V is None else np.asarray(supply_V, float)
        L, I, Rw, Rsw = conv.inductance_H, conv.peak_current_A, conv.winding_resistance_ohm, conv.switch.on_resistance_ohm
        drop = 0.5 * I * (Rw + Rsw)
        t_low = L * I / (V + drop)  # the phase whose loop holds the tab (S2's)
        t_high = L * I / np.maximum(Vs - V - drop, 1e-3 * conv.storage_V)  # the phase through S1 and the storage
        T = t_low + t_high
        i2 = I * I / 3.0
        losses = {"S1": i2 * Rsw * t_high, "S2": i2 * Rsw * t_low, "L1": i2 * Rw * T}
        q = 0.5 * I * T
        return Pulse(T, q, V * q, I, losses)
    n, Lm, lf, I = conv.turns_ratio, conv.magnetizing_H, conv.leakage_fraction, conv.peak_current_A
    Vin = conv.supply_V
    Rp = conv.primary_resistance_ohm + conv.primary_switch.on_resistance_ohm
    Rs = conv.secondary_resistance_ohm + conv.secondary_switch.on_resistance_ohm
    swing = Vin + V / n  # the primary switch node's swing; the secondary's is n times it
    C_eq = conv.primary_snubber_F + n * n * conv.secondary_snubber_F  # both snubbers, referred to the primary
    # at the turn-off the magnetising current first swings the snubbers: the returning winding starts lower
    I_r = I * np.sqrt(np.clip(1.0 - C_eq * swing**2 / (Lm * I * I), 0.0, 1.0))
    I_p, I_s = (I, I_r / n) if charging else (I_r, I / n)  # the primary's and the secondary's peaks
    t_p = Lm * (1.0 + lf) * I_p / (Vin - 0.5 * I_p * Rp if charging else Vin + 0.5 * I_p * Rp)
    t_s = n * n * Lm * (1.0 + lf) * I_s / (V + 0.5 * I_s * Rs)  # the secondary inductance n**2 L_m (1 + lf)
    i2p, i2s = I_p * I_p / 3.0, I_s * I_s / 3.0
    leak = 0.5 * lf * Lm * I * I
    losses = {"SP": i2p * conv.primary_switch.on_resistance_ohm * t_p,
              "LTP": i2p * conv.primary_resistance_ohm * t_p,
              "SS": i2s * conv.secondary_switch.on_resistance_ohm * t_s,
              "LTS": i2s * conv.secondary_resistance_ohm * t_s,
              "RSNP": conv.primary_snubber_F * swing**2 + (leak if charging else 0.0),
              "RSNS": conv.secondary_snubber_F * (n * swing) ** 2 + (0.0 if charging else leak)}
    q = 0.5 * I_s * t_s
    return Pulse(t_p + t_s, q, V * q, I / n, losses)


def leakage_powers(conv: BuckBoost | Flyback, V, supply_V=None) -> dict:
    """The off-state conductances' dissipation [W] at tab voltage ``V`` with the converter idle (the inductor
    without current, so the switch node sits at the tab): ``G V**2`` of each switch and diode."""
    V = np.asarray(V, float)
    if isinstance(conv, BuckBoost):
        Vs = conv.storage_V if supply_V is None else np.asarray(supply_V, float)
        gs, gd = conv.switch.off_conductance_S, conv.diode.off_conductance_S
        return {"S1": gs * (Vs - V) ** 2, "D1": gd * (Vs - V) ** 2, "S2": gs * V**2, "D2": gd * V**2}
    Vin = conv.supply_V
    return {"SP": conv.primary_switch.off_conductance_S * Vin**2 + 0.0 * V,
            "DP": conv.primary_diode.off_conductance_S * Vin**2 + 0.0 * V,
            "SS": conv.secondary_switch.off_conductance_S * V**2, "DS": conv.secondary_diode.off_conductance_S * V**2}


def max_average_current(conv: BuckBoost | Flyback, V, charging: bool = True) -> np.ndarray:
    """The largest average tab current [A] at tab voltage ``V`` (pulses back to back), charging or discharging:
    ``I_pk / 2`` for the buck-boost; ``(I_s / 2) t_s / (t_p + t_s)`` for the flyback, about
    ``I_pk V_in / (2 (V + n V_in))``."""
    p = pulse_energies(conv, V, charging)
    return p.tab_charge_C / p.period_s


# -- the Thevenin stand-in --------------------------------------------------------------------------------------
def _actuator(scene: Scene):
    """(mechanics, rest stretch, rest capacitance [F], line resistance at rest [ohm])."""
    from ..blocks.electrode import LineGeometry, SheetResistance
    from ..mechanics import Mechanics

    mech = Mechanics.from_scene(scene)
    lam0 = mech.rest_stretch() if scene.load.kind == "force" else \
        (scene.load.stretch if scene.load.kind == "clamp" else float(scene.load.stretches[0]))
    sheet = SheetResistance.from_scene(scene.electrodes, mech.mode, lam0)
    R = float(LineGeometry(1, False, mech.L0, mech.W0, mech.n, mech.mode).line_resistance(sheet.R_sq0, 0.0, lam0)[0])
    return mech, lam0, float(mech.capacitance(lam0)), R


def averaged_target(conv: BuckBoost | Flyback, t_end: float, capacitance, points_per_period: int = 2000):
    """The averaged tab voltage as a PWL ``(t [s], v [V], limited)``: the reference through a play operator of
    half-width ``band/2`` (the follower's lag), slewed no faster than ``max_average_current(v) / C(t)``
    (``capacitance`` [F], a number or a function of time), simplified to within 1 % of the band; ``limited``
    says whether the slew limit bound anywhere."""
    from ..blocks.drive import Waveform

    ref = Waveform(conv.reference)
    d = conv.reference
    C_of = capacitance if callable(capacitance) else (lambda t, c=float(capacitance): c)
    T = 1.0 / d.frequency_Hz if d.waveform in ("sine", "square") else t_end
    n = int(min(max(points_per_period * t_end / T, 200), 2_000_000))
    t = np.union1d(np.linspace(0.0, t_end, n + 1), np.fromiter(ref.iter_breakpoints(t_end), float))
    r = np.array([ref(x) for x in t])
    h = 0.5 * conv.band_V
    grid = np.linspace(0.0, 1.5 * max(np.max(np.abs(r)), 1.0), 301)  # the slew's voltage dependence, tabulated
    up, down = max_average_current(conv, grid, True), max_average_current(conv, grid, False)
    C = np.array([C_of(x) for x in t])
    v = np.empty_like(r)
    v[0] = p = min(max(0.0, r[0] - h), r[0] + h)
    limited = False
    for k in range(1, len(t)):
        p = min(max(p, r[k] - h), r[k] + h)
        dv = p - v[k - 1]
        step = float(np.interp(v[k - 1], grid, up if dv > 0 else down)) * (t[k] - t[k - 1]) / C[k]
        limited |= abs(dv) > step
        v[k] = v[k - 1] + min(max(dv, -step), step)
    keep = _simplify(t, v, 0.01 * max(conv.band_V, 1e-3 * float(np.ptp(r)) or 1.0))
    return t[keep], v[keep], limited


def _simplify(t: np.ndarray, v: np.ndarray, tol: float) -> np.ndarray:
    """Indices of a polyline within ``tol`` [V] of ``(t, v)`` (Ramer-Douglas-Peucker, vertical distance)."""
    keep = np.zeros(len(t), bool)
    keep[[0, -1]] = True
    stack = [(0, len(t) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        s = slice(a + 1, b)
        line = v[a] + (v[b] - v[a]) * (t[s] - t[a]) / (t[b] - t[a])
        dev = np.abs(v[s] - line)
        k = int(np.argmax(dev))
        if dev[k] > tol:
            m = a + 1 + k
            keep[m] = True
            stack += [(a, m), (m, b)]
    return np.nonzero(keep)[0]


def averaged_scene(scene: Scene) -> Scene:
    """The Thevenin stand-in of a scene whose ``[driver]`` is a BCM converter: ``[drive]`` the averaged tab
    voltage (:func:`averaged_target`) as a PWL behind ``R_s = 0.05 band / I_max`` with ``current_limit_A =
    I_max``, the largest average current at zero tab voltage (the buck-boost's ``I_pk / 2`` at any voltage).
    Where the converter's current limits the slew, the course depends on the actuator's capacitance, which
    grows with the stretch: the target is made with the rest capacitance, run once, and made again with the
    run's capacitance ``C(t)`` (one averaged run more). Everything else (actuator, analysis) is the scene's;
    the ledger is on (the efficiencies read it)."""
    from ..simulation import Simulation

    conv = converter_of(scene)
    _, _, C, _ = _actuator(scene)
    t_end = scene.analysis.t_end_s
    t, v, limited = averaged_target(conv, t_end, C)
    out = _stand_in(scene, conv, t, v)
    if limited:
        r = Simulation(out).run()
        t, v, _ = averaged_target(conv, t_end, lambda x, tr=r.t, cr=r["capacitance_F"]: float(np.interp(x, tr, cr)))
        out = _stand_in(scene, conv, t, v)
    return out


def _stand_in(scene: Scene, conv, t: np.ndarray, v: np.ndarray) -> Scene:
    I_max = float(max_average_current(conv, 0.0))
    data = scene.to_dict()
    data["driver"] = {}
    data["drive"] = {"waveform": "pwl", "times_s": [float(x) for x in t], "voltages_V": [float(x) for x in v],
                     "series_resistance_ohm": _DROP_SHARE * max(conv.band_V, 1.0) / I_max, "current_limit_A": I_max}
    data["analysis"] = {**data["analysis"], "ledger": True, "driver_model": "switched"}
    data["scene"] = {**data["scene"], "name": f"{data['scene']['name']} (cycle-averaged)"}
    return Scene.from_dict(data)


# -- bandwidths and the criterion -----------------------------------------------------------------------------
def switching_frequency_estimate(scene: Scene) -> float:
    """The BCM switching frequency [Hz] of back-to-back pulses at half the reference's peak voltage."""
    from ..blocks.drive import Waveform

    conv = converter_of(scene)
    V = 0.5 * Waveform(conv.reference).peak_abs_V(scene.analysis.t_end_s)
    return float(1.0 / pulse_energies(conv, V, True).period_s)


def actuator_bandwidths(scene: Scene) -> dict:
    """The actuator's electrical bandwidth (its line, ``1 / (2 pi (R/3) C)``) and mechanical bandwidth (the
    film's resonance with its equilibrium spring, load and branch springs, at rest) [Hz], and the reference's
    (``1 / rise_s`` of its edges, or its frequency)."""
    mech, lam0, C, R = _actuator(scene)
    from .. import constitutive as con

    conv = converter_of(scene)
    k = float(mech.elastic_stiffness(lam0) - mech.load_stiffness(lam0))
    k += sum(float(con.nominal_stiffness(mech.mode, 1.0, b.shear_modulus_Pa, b.lock_Jm)) / lam0**2
             for b in scene.elastomer.branches)
    f_mech = math.sqrt(max(k, 0.0) / mech.inertia) / (2 * math.pi) if scene.membrane.inertia else 0.0
    f_elec = 1.0 / (2 * math.pi * R / 3.0 * C) if R > 0 else math.inf
    d = conv.reference
    f_ref = max(1.0 / d.rise_s if d.waveform in ("square", "step", "ramp", "staircase") else 0.0,
                d.frequency_Hz if d.waveform in ("sine", "square") else 0.0)
    return {"electrical_Hz": f_elec, "mechanical_Hz": f_mech, "reference_Hz": f_ref}


def averaging_admissible(scene: Scene) -> tuple[bool, str, float]:
    """May the switched converter be replaced by its cycle-averaged model?

    Admissible when the switching frequency is at least ``ADMISSIBLE_RATIO`` times the film's mechanical
    resonance and the reference's bandwidth (the pulses' ripple is filtered by the mechanics and does not
    shape the voltage's course). The electrical line is faster than a pulse in the presets; there its ripple
    current is kept in the loss model (:func:`averaged_efficiency`), and a line slower than a pulse filters
    the ripple itself, so it does not bar averaging. The estimated error is the tab voltage's relative
    deviation from the averaged course: the voltage step of one pulse ``q / C`` (ripple) and the uncertainty
    of the lag (a quarter band), over the reference's peak."""
    from ..blocks.drive import Waveform

    conv = converter_of(scene)
    _, _, C, _ = _actuator(scene)
    f_sw = switching_frequency_estimate(scene)
    bw = actuator_bandwidths(scene)
    V_pk = Waveform(conv.reference).peak_abs_V(scene.analysis.t_end_s)
    dv = float(pulse_energies(conv, 0.5 * V_pk, True).tab_charge_C) / C
    err = (dv + 0.25 * conv.band_V) / V_pk if V_pk > 0 else math.inf
    slow = max(bw["mechanical_Hz"], bw["reference_Hz"])
    ok = f_sw >= ADMISSIBLE_RATIO * slow
    why = (f"switching ~{f_sw:.3g} Hz at half the reference peak; mechanical resonance {bw['mechanical_Hz']:.3g} Hz, "
           f"reference {bw['reference_Hz']:.3g} Hz, line {bw['electrical_Hz']:.3g} Hz; "
           + (f"ratio {f_sw / slow:.3g} >= {ADMISSIBLE_RATIO:g}" if ok else
              f"ratio {f_sw / slow:.3g} < {ADMISSIBLE_RATIO:g}: keep the switched model"))
    return ok, why, err


# -- efficiencies from the averaged run -------------------------------------------------------------------------
def _element_keys(conv) -> list[str]:
    from .elements import Diode, Inductor, Resistor, Switch

    return [el.name for el in conv.circuit().elements if isinstance(el, (Resistor, Switch, Diode, Inductor))]


def converter_losses(result, scene: Scene) -> dict:
    """Cumulative per-row arrays from the averaged run ``result`` of ``averaged_scene(scene)``: ``supplied_J``
    (the energy the supply has given: port energy plus every loss), per element ``<name>`` [J], the electrode
    line's pulse-ripple dissipation ``electrode_ripple_J`` and the port energy ``port_J``.

    Per row interval: the port energy ``dE`` (the Thevenin source's energy less its series resistance's) at the
    mean tab voltage ``v``; ``dE > 0`` is carried by charging pulses, ``dE < 0`` by discharging ones, each
    element losing ``loss(v) |dE| / E_tab(v)``; the off-state conductances lose ``G V**2 dt``; the line, faster
    than a pulse, dissipates ``(R/3) int i**2 = (R/3) (2/3) I_pk |dq|`` of the pulses (filtered by
    ``1 / (1 + (w_sw (R/3) C)**2)``) instead of the averaged current's ``(R/3) i_avg**2 dt``. For the buck-boost
    the storage voltage falls as it gives energy: ``V_s = sqrt(V_s0**2 - 2 S / C_st)``."""
    conv = converter_of(scene)
    sysm = result.system
    from ..system import LEDGER

    Y = result.solution.y
    q0 = sysm.sQ.start
    E_port = Y[:, q0 + LEDGER.index("E_source")] - Y[:, q0 + LEDGER.index("D_source")]
    t = result.t
    v = result["terminal_voltage_V"]
    Q = result["charge_C"]
    R = result["electrode_resistance_ohm"]
    C = result["capacitance_F"]
    keys = _element_keys(conv)
    n = len(t)
    cum = {k: np.zeros(n) for k in keys}
    ripple = np.zeros(n)
    S = np.zeros(n)
    bb = isinstance(conv, BuckBoost)
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        dE = E_port[k] - E_port[k - 1]
        vm = 0.5 * (v[k] + v[k - 1])
        Vs = math.sqrt(max(conv.storage_V**2 - 2.0 * S[k - 1] / conv.storage_F, 0.0)) if bb else None
        step = dict.fromkeys(keys, 0.0)
        for name, p in leakage_powers(conv, vm, Vs).items():
            step[name] += float(p) * dt
        extra = 0.0
        if dE != 0.0:
            pulse = pulse_energies(conv, vm, dE > 0.0, Vs)
            per_joule = abs(dE) / float(pulse.tab_energy_J) if pulse.tab_energy_J > 0 else 0.0
            for name, e in pulse.losses_J.items():
                step[name] += float(e) * per_joule
            Rm, Cm = 0.5 * (R[k] + R[k - 1]) / 3.0, 0.5 * (C[k] + C[k - 1])
            dq = abs(Q[k] - Q[k - 1])
            w_sw = 2 * math.pi / float(pulse.period_s)
            pulsed = Rm * (2.0 / 3.0) * pulse.tab_peak_A * dq / (1.0 + (w_sw * Rm * Cm) ** 2)
            extra = max(pulsed - Rm * (dq / dt) ** 2 * dt, 0.0) if dt > 0 else 0.0
        ripple[k] = ripple[k - 1] + extra
        for name in keys:
            cum[name][k] = cum[name][k - 1] + step[name]
        S[k] = S[k - 1] + dE + sum(step.values()) + extra
    return {"supplied_J": S, "port_J": E_port - E_port[0], "electrode_ripple_J": ripple, **cum}


def averaged_efficiency(result, scene: Scene, period_s: float | None = None) -> dict:
    """The averaged run's efficiencies, shaped like :func:`dynsim.efficiency.efficiency_summary` (same keys): per
    actuation cycle ``[k T, (k + 1) T]`` the supply's drawn and returned energy (from :func:`converter_losses`),
    the energy stored at the discharge start (the row of largest electrostatic energy), the charging, recovery
    and round-trip efficiencies, the loss table (each converter element, the electrode line with its pulse
    ripple, viscous, damping), the mechanical work and the V-Q and F-x loop areas."""
    from ..efficiency import actuation_period, actuator_losses, cycles_from_books, mean_of_cycles, supply_element

    conv = converter_of(scene)
    circuit = conv.circuit()
    supply = supply_element(circuit)
    T = period_s if period_s is not None else actuation_period(circuit)
    books = converter_losses(result, scene)
    losses = {f"{k}_J": books[k] for k in _element_keys(conv)}
    losses.update(actuator_losses(result))
    losses["electrode_J"] = losses["electrode_J"] + books["electrode_ripple_J"]  # the pulses' ripple in the line
    cycles = cycles_from_books(result, books["supplied_J"], losses, books["port_J"], T)
    return {"supply": supply, "period_s": T, "cycles": [cy.to_dict() for cy in cycles], "mean": mean_of_cycles(cycles)}
