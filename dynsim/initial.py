"""The start of a transient: the named ``[initial]`` values mapped onto the solver's layout, in one place.

The layout (:mod:`dynsim.system`) holds offsets from the rest stretch and scaled charges; a user names
physical values. :func:`start_state` maps an :class:`~dynsim.scene.Initial` section onto it:

    stretch_dev          lam - lam0                     (initial.stretch, default the rest stretch lam0)
    stretch_rate         dlam/dt                        (initial.stretch_rate_per_s, inertia only, default 0)
    viscous_stretch_dev  xi_k - lam0                    (initial.viscous_stretches, default lam0: unrelaxed)
    u_j                  q_j / C0 = v c(lam) / c(lam0)  (initial.voltage_V: every segment at it), or
                         Q / (N C0)                     (initial.charge_C: the same, by the total charge)
    energies             0                              (the ledger counts from the start)

``biased_equilibrium`` is :func:`dynsim.linearize.operating_point`: the relaxed equilibrium at the bias
(``xi_k = lam``, every segment at the bias, at rest). Then the algebraic rows are solved for the algebraic
states (:meth:`DeaSystem.consistent`: a quasi-static stretch, a prescribed stretch, the charge that an ideal
source imposes); a value the user gave for an algebraic state must agree with it. Last, the state is
checked for admissibility (:func:`check_state`, shared with ``Simulation.run(y0=...)``): every stretch
inside its domain, the electrodes conducting. Errors are :class:`~dynsim.errors.SceneError` naming the key.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import SceneError
from .scene import Initial, Scene, gent_domain

# an algebraic value the user gave agrees with the one the rows impose to this relative accuracy
_AGREE_RTOL = 1e-9


def as_initial(system, initial) -> Initial:
    """An ``Initial`` section validated against the system's scene: a section, or a dict of its keys (a
    complete ``[initial]`` table: keys left out take their defaults)."""
    data = dataclasses.asdict(initial) if isinstance(initial, Initial) else initial
    if not isinstance(data, dict):
        raise SceneError("initial", initial, "an Initial section or a table of its keys")
    return Scene.from_dict({**system.scene.to_dict(), "initial": data}).initial


def start_state(system, initial) -> np.ndarray:
    """The layout vector of ``initial`` (an :class:`~dynsim.scene.Initial` or a dict of its keys) at t = 0,
    consistent with the algebraic rows, admissible; sets the electrode's remembered maximum stretch."""
    ini = as_initial(system, initial)
    lam0, mode = system.lam0, system.mech.mode
    system.lam_max = system.sheet.lam_dep  # a fresh start: the electrode remembers its deposition
    given = {}  # user values of states the rows may fix: key -> (slot, value in the layout)
    if ini.kind == "biased_equilibrium":
        from .linearize import operating_point

        V = system.waveform(0.0) if ini.voltage_V is None else ini.voltage_V
        try:
            y = operating_point(system, V)
        except SceneError as exc:
            raise SceneError("initial.voltage_V", V, exc.valid, "the bias of initial.kind = 'biased_equilibrium'"
                             + ("" if ini.voltage_V is not None else "; default: the source at t = 0")) from None
        if ini.voltage_V is not None:
            given["voltage_V"] = (system.sU.start, float(y[system.sU.start]))
    else:
        y = np.zeros(system.n)
        if ini.kind == "state":
            lam = lam0 if ini.stretch is None else ini.stretch
            y[system.iL] = lam - lam0
            if system.iW is not None and ini.stretch_rate_per_s is not None:
                y[system.iW] = ini.stretch_rate_per_s
            xi = ini.viscous_stretches or [lam0] * system.K
            y[system.sX] = np.asarray(xi, float) - lam0
            if ini.voltage_V is not None:
                y[system.sU] = ini.voltage_V * mode.cap(lam) / system.c0
                given["voltage_V"] = (system.sU.start, float(y[system.sU.start]))
            elif ini.charge_C is not None:
                y[system.sU] = ini.charge_C / (system.N * system.C0)  # equal segments: uniform voltages
                given["charge_C"] = (system.sU.start, float(y[system.sU.start]))
    if system.circuit is not None:  # the circuit's capacitor voltages and inductor currents (IC=)
        c = system.circuit
        y[c.offset:c.offset + c.n] = c.initial_state()[c.offset:]
    y, converged = system.consistent(0.0, y)
    if not converged:
        raise SceneError("initial.kind", ini.kind, "a start that the algebraic rows can meet",
                         f"no quasi-static force balance near stretch {y[system.iL] + lam0:.6g} with the source at "
                         f"{system.waveform(0.0):g} V at t = 0")
    for key, (slot, value) in given.items():
        if abs(y[slot] - value) > _AGREE_RTOL * max(abs(y[slot]), 1.0):
            held = y[slot] * system.c0 / mode.cap(y[system.iL] + lam0)
            want = held if key == "voltage_V" else held * float(system.mech.capacitance(y[system.iL] + lam0))
            raise SceneError(f"initial.{key}", getattr(ini, key),
                             f"{want:.9g} or omitted: an ideal source on ideal electrodes holds the film at "
                             f"v_s(0) = {system.waveform(0.0):g} V")
    system.lam_max = max(system.lam_max, y[system.iL] + lam0)
    check_state(system, y, _INITIAL_NAMES)
    return y


_INITIAL_NAMES = {"stretch": "initial.stretch", "viscous": "initial.viscous_stretches[{k}]", "state": "initial"}
_VECTOR_NAMES = {"stretch": "y0[{i}] + rest stretch", "viscous": "y0[{i}] + rest stretch", "state": "y0"}


def start_vector(system, y0) -> np.ndarray:
    """``Simulation.run(y0=...)``: a named start (an ``Initial`` or a dict of its keys) mapped by
    :func:`start_state`, or a vector in the system's layout (``system.layout``), checked: its length, finite
    entries and an admissible state (:func:`check_state`). Raises SceneError naming ``y0``."""
    if isinstance(y0, (Initial, dict)):
        return start_state(system, y0)
    want = f"a vector of {system.n} numbers in the order of system.layout ({_layout_words(system.layout)})"
    try:
        y = np.array(y0, dtype=float)
    except (TypeError, ValueError):
        raise SceneError("y0", y0, want + ", or an Initial section or a dict of its keys") from None
    if y.shape != (system.n,):
        raise SceneError("y0", f"shape {y.shape}", want)
    check_state(system, y, _VECTOR_NAMES)
    return y


def _layout_words(layout) -> str:
    """'segment_charge_over_C0 [V] x 8, stretch_dev [-], ...': the layout's slots grouped by name."""
    groups: list[list] = []
    for name, unit in zip(layout.names, layout.units):
        base = name.split("[")[0]
        if groups and groups[-1][0] == base:
            groups[-1][2] += 1
        else:
            groups.append([base, unit, 1])
    return ", ".join(f"{b} [{u}]" + (f" x {c}" if c > 1 else "") for b, u, c in groups)


def check_state(system, y: np.ndarray, names: dict) -> None:
    """Raise SceneError unless ``y`` is an admissible state: finite; the stretch inside the Gent domain of the
    equilibrium spring; every viscous stretch positive with its elastic stretch ``lam / xi_k`` inside its
    branch's domain; the electrodes still percolating."""
    mech, mode = system.mech, system.mech.mode
    if not np.all(np.isfinite(y)):
        bad = int(np.argmax(~np.isfinite(y)))
        raise SceneError(names["state"], f"{system.layout.names[bad]} = {y[bad]}", "finite values")
    iL = system.iL
    lam = float(y[iL]) + system.lam0
    lo, hi = gent_domain(mech.Jm_a, mode)
    key = names["stretch"].format(i=iL)
    if not lo < lam < hi:
        raise SceneError(key, lam, f"{lo:.6g} < stretch < {hi:.6g} (the Gent lock of lock_Jm = {mech.Jm_a:g})")
    for k, (_, J, _) in enumerate(system.branches):
        i = system.sX.start + k
        xi = float(y[i]) + system.lam0
        b_lo, b_hi = gent_domain(J, mode)
        if not (xi > 0.0 and b_lo < lam / xi < b_hi):
            top = lam / b_lo if b_lo > 0.0 else np.inf
            raise SceneError(names["viscous"].format(i=i, k=k), xi,
                             f"{lam / b_hi:.6g} < viscous stretch < {top:.6g}: positive, with the elastic "
                             f"stretch {lam:.6g} / xi inside branch {k}'s lock (lock_Jm = {J:g})")
    sheet = system.sheet
    if sheet.law == "percolation" and sheet.R_sq0 > 0.0:
        floor = 1e-4 ** (1.0 / sheet.t)  # the percolation-loss event's threshold (blocks.electrode)
        if not sheet.percolation_margin(lam, max(system.lam_max, lam)) > floor:
            raise SceneError(key, lam, "a stretch at which the electrode still conducts (its sheet resistance "
                                       "below 1e4 x the rest value)")
