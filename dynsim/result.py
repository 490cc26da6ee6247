"""Transient results: named outputs with units, computed lazily, and the energy ledger (MODEL.md section 9).

``result["current_A"]`` evaluates the output at every output time (``analysis.output_points`` uniform
samples, interpolated by IDA, plus event times) the first time it is asked for, vectorised over time, and
caches it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .solve import Solution
from .system import DeaSystem

#: Output name -> description. Units are in the names.
OUTPUTS = {
    "time_s": "time",
    "stretch": "in-plane stretch lambda1",
    "stretch_rate_per_s": "dlambda1/dt",
    "thickness_stretch": "lambda3",
    "thickness_m": "current layer thickness H lambda3",
    "area_m2": "current electroded area A0 lambda1 lambda2",
    "source_voltage_V": "open-circuit source voltage v_s(t) (with a drive circuit: the port voltage)",
    "terminal_voltage_V": "voltage at the contact tab",
    "current_A": "terminal current into the actuator",
    "charge_C": "total charge on the electrodes",
    "capacitance_F": "total capacitance n kappa_c eps A0 c(lambda) / H, growing with the stretch",
    "electrode_resistance_ohm": "end-to-end line resistance R (top and bottom, layers in parallel)",
    "sheet_resistance_ohm_per_sq": "sheet resistance of one electrode",
    "far_end_voltage_V": "voltage of the last segment (far from the tab)",
    "mean_square_voltage_V2": "<phi**2> over the segments",
    "maxwell_stress_Pa": "nominal electrical stress s_e",
    "elastic_stress_Pa": "nominal stress of the equilibrium spring and electrodes",
    "viscous_stress_Pa": "sum of the branch stresses",
    "load_stress_Pa": "nominal stress of the force-type loads",
    "reaction_force_N": "force the clamp or prescribing load exerts on the face W0 n H (0 for force loads)",
    "electrostatic_energy_J": "sum q**2 / 2C",
    "elastic_energy_J": "springs and electrodes, including the branches",
    "kinetic_energy_J": "film and attached mass",
}


@dataclass
class TransientResult:
    """A transient run: the solution at the output times, the plan, events and statistics."""

    system: DeaSystem
    solution: Solution
    plan: object
    _cache: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.solution.t

    @property
    def events(self):
        return self.solution.events

    @property
    def stats(self) -> dict:
        return self.solution.stats

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            sol = self.solution
            self._cache.update(self._evaluate(sol.t, sol.y, sol.lam_max, [name], sol.yp))
        return self._cache[name]

    def segment_voltages_V(self) -> np.ndarray:
        """Voltage of every electrode segment at every output time, shape (times, N) [V]; column 0 is at
        the tab. ``v_j = u_j c(lam0) / c(lam)`` (docs/model.md G)."""
        sysm = self.system
        lam = self.solution.y[:, sysm.iL] + sysm.lam0
        return self.solution.y[:, sysm.sU] * (sysm.c0 / sysm.mech.mode.cap(lam))[:, None] / self.active_fractions()

    def active_fractions(self) -> np.ndarray:
        """Each segment's electroded fraction at every row, shape (times, N) (1 without breakdown clearing:
        MODEL.md section 8; a row at a clearing instant has the fraction after it)."""
        w = np.ones((len(self.t), self.system.N))
        for t_c, j, frac in (self.solution.breakdown or {}).get("fractions", []):
            w[self.t >= t_c, j] = frac
        return w

    def available(self) -> list[str]:
        return [*OUTPUTS, *(f"viscous_stretch_{k}" for k in range(self.system.K))]

    # -- evaluation ---------------------------------------------------------------------------------------
    def _evaluate(self, t: np.ndarray, Y: np.ndarray, lam_max: np.ndarray, names: list[str],
                  Yp: np.ndarray | None = None) -> dict:
        """Outputs ``names`` at the states ``Y`` (rows), vectorised over time, with derivatives ``Yp``.

        The terminal current is the link current ``(v_s - v_1) / (R_s + r_1)`` of the residual, or, where the
        plan found that to be a small difference of kilovolt nodes (``plan.current_output``), the rate of the
        total charge ``C0 sum_j du_j/dt`` from ``Yp`` (Kirchhoff at the tab: the same current, without the
        cancellation)."""
        sysm, mech = self.system, self.system.mech
        unknown = [n for n in names if n not in self.available()]
        if unknown:
            raise KeyError(f"unknown outputs {unknown}; available: {self.available()}")
        # every output at every time at once: the blocks' functions take arrays as they take floats
        mode, mb = mech.mode, sysm.membrane
        t = np.asarray(t, float)
        lam = Y[:, sysm.iL] + sysm.lam0
        w = Y[:, sysm.iW] if sysm.iW is not None else None
        xi = [Y[:, k] + sysm.lam0 for k in range(sysm.sX.start, sysm.sX.stop)]
        U = Y[:, sysm.sU]
        c = mode.cap(lam)
        W = self.active_fractions() if len(t) == len(self.t) else np.ones_like(U)
        V = U * (sysm.c0 / c)[:, None] / W
        R_sq, dR_sq = sysm.sheet(lam, np.maximum(lam_max, lam))
        R_line = sysm.line.line_resistance(R_sq, dR_sq, lam)[0] * np.ones_like(lam)
        r1 = sysm.line.share[0] * R_line
        if sysm.circuit is not None:  # the circuit drives the port: its voltage and current are states
            from .simulation import kernel_port_voltage

            vs = kernel_port_voltage(sysm, Y)
            i0 = Y[:, sysm.port_indices[0]]
        else:
            vs = np.array([sysm.waveform(tj) for tj in t])
        if sysm.circuit is not None:
            pass
        elif Yp is not None and self.plan.current_output == "rate_of_charge":
            i0 = sysm.C0 * Yp[:, sysm.sU].sum(axis=1)
        else:
            i0 = sysm.port.current_at(vs, V[:, 0], r1)[0]
        mean_v2 = np.mean(W * V * V, axis=1)
        s_load, s_e, s_el, s_k = mb.stresses(lam, xi, mean_v2)
        s_visc = sum(s_k, np.zeros_like(lam))
        if sysm.prescribed:
            rate = sysm.prescribed_stretch(t)[1]
        elif sysm.inertia:
            rate = w
        elif sysm.damped:
            rate = (s_load + s_e - s_el - s_visc) / mech.c_d
        else:
            rate = Yp[:, sysm.iL] if Yp is not None else np.full_like(lam, np.nan)  # algebraic: IDA's y'
        ones = np.ones_like(lam)
        lazy = {
            "time_s": lambda: t, "stretch": lambda: lam, "stretch_rate_per_s": lambda: rate,
            "thickness_stretch": lambda: mode.thickness_stretch(lam),
            "thickness_m": lambda: mech.H * mode.thickness_stretch(lam),
            "area_m2": lambda: mech.L0 * mech.W0 * mode.area_stretch(lam),
            "source_voltage_V": lambda: vs, "terminal_voltage_V": lambda: V[:, 0] + r1 * i0,
            "current_A": lambda: i0, "charge_C": lambda: sysm.C0 * U.sum(axis=1),
            "capacitance_F": lambda: mech.capacitance(lam) * W.mean(axis=1), "electrode_resistance_ohm": lambda: R_line,
            "sheet_resistance_ohm_per_sq": lambda: R_sq * ones,
            "far_end_voltage_V": lambda: V[:, -1], "mean_square_voltage_V2": lambda: mean_v2,
            "maxwell_stress_Pa": lambda: s_e, "elastic_stress_Pa": lambda: s_el, "viscous_stress_Pa": lambda: s_visc,
            "load_stress_Pa": lambda: s_load * ones,
            "reaction_force_N": lambda: ((s_el + s_visc - s_e) * mech.face_area if sysm.prescribed else 0.0 * ones),
            "electrostatic_energy_J": lambda: 0.5 * sysm.C0 * np.sum(U * V, axis=1),
            "elastic_energy_J": lambda: mb.elastic_energy(lam, xi) * ones,
            "kinetic_energy_J": lambda: mech.kinetic_energy(w) if w is not None else 0.0 * ones,
        }
        for k in range(sysm.K):
            lazy[f"viscous_stretch_{k}"] = lambda k=k: xi[k]
        return {n: np.asarray(lazy[n](), float) for n in names}

    # -- energy ledger (MODEL.md section 9) ---------------------------------------------------------------
    def ledger(self) -> dict:
        """Every term of the energy balance over the run [J] and its relative residual."""
        sysm = self.system
        if not sysm.ledger:
            raise ValueError("the energy ledger was not integrated (analysis.ledger = false)")
        Q = self.solution.y[-1, sysm.sQ] - self.solution.y[0, sysm.sQ]
        terms = dict(zip(sysm.ledger_names, Q))
        mech = sysm.mech
        ends = {k: self[k][[0, -1]] for k in ("electrostatic_energy_J", "elastic_energy_J", "kinetic_energy_J", "stretch")}
        d = {k: float(v[1] - v[0]) for k, v in ends.items()}
        if sysm.prescribed:
            load_work = float(terms["W_prescribed"])
        else:
            lam0, lam1 = ends["stretch"]
            load_work = float(mech.load_potential(lam1) - mech.load_potential(lam0))
        if sysm.circuit is not None:
            return self._circuit_ledger(terms, d, load_work, ends)
        out = {
            "source_energy_J": float(terms["E_source"]),
            "electrostatic_change_J": d["electrostatic_energy_J"],
            "elastic_change_J": d["elastic_energy_J"],
            "kinetic_change_J": d["kinetic_energy_J"],
            "source_resistance_dissipation_J": float(terms["D_source"]),
            "electrode_dissipation_J": float(terms["D_electrode"]),
            "viscous_dissipation_J": float(terms["D_viscous"]),
            "damping_dissipation_J": float(terms["D_damping"]),
            "work_on_load_J": load_work,
        }
        if "D_breakdown" in terms:
            out["breakdown_dissipation_J"] = float(terms["D_breakdown"])
        sinks = sum(v for k, v in out.items() if k != "source_energy_J")
        residual = out["source_energy_J"] - sinks
        # relative to the largest energy that moved, or that was stored at the start (a run from a charged
        # start in which nothing moves would otherwise divide rounding by rounding); the elastic energy at the
        # start is left out: it holds the prestretch, which the run does not exchange
        stored0 = max(float(ends["electrostatic_energy_J"][0]), float(ends["kinetic_energy_J"][0]))
        scale = max(max(abs(v) for v in out.values()), stored0, 1e-300)
        out["residual_J"] = residual
        out["relative_residual"] = abs(residual) / scale
        return out

    def _circuit_ledger(self, terms: dict, d: dict, load_work: float, ends: dict) -> dict:
        """The balance of actuator and drive circuit together: the circuit's sources deliver what its elements
        dissipate and store, and what the actuator's port takes (which the actuator's terms account for)."""
        c = self.system.circuit
        y0, y1 = self.solution.y[0], self.solution.y[-1]
        delivered = {k: float(y1[i] - y0[i]) for k, i in c.energy_index.items()
                     if c.layout.names[i - c.offset].startswith("E_delivered")}
        dissipated = {k: float(y1[i] - y0[i]) for k, i in c.energy_index.items() if k not in delivered}
        s0, s1 = c.stored_energy(y0), c.stored_energy(y1)
        out = {
            "source_energy_J": sum(delivered.values()),
            "sources_J": delivered,
            "circuit_stored_change_J": float(sum(s1.values()) - sum(s0.values())),
            "circuit_dissipation_J": dissipated,
            "electrostatic_change_J": d["electrostatic_energy_J"],
            "elastic_change_J": d["elastic_energy_J"],
            "kinetic_change_J": d["kinetic_energy_J"],
            "electrode_dissipation_J": float(terms["D_electrode"]),
            "port_mismatch_J": float(terms["D_source"]),  # (v_port - v1 - r1 i0) i0: zero on the port row
            "viscous_dissipation_J": float(terms["D_viscous"]),
            "damping_dissipation_J": float(terms["D_damping"]),
            "work_on_load_J": load_work,
        }
        if "D_breakdown" in terms:
            out["breakdown_dissipation_J"] = float(terms["D_breakdown"])
        flat = [v for k, v in out.items() if k not in ("source_energy_J", "sources_J", "circuit_dissipation_J")]
        sinks = sum(flat) + sum(dissipated.values())
        residual = out["source_energy_J"] - sinks
        stored0 = max(float(ends["electrostatic_energy_J"][0]), float(ends["kinetic_energy_J"][0]),
                      float(sum(s0.values())))
        moved = [abs(v) for v in flat] + [abs(v) for v in dissipated.values()] + [abs(v) for v in delivered.values()]
        scale = max(max(moved, default=0.0), stored0, 1e-300)
        out["residual_J"] = residual
        out["relative_residual"] = abs(residual) / scale
        return out

    # -- the drive circuit -----------------------------------------------------------------------------------
    def switch_states(self) -> np.ndarray:
        """The switch vector at every row (the state after a switching at its instant), from the switch log."""
        c = self.system.circuit
        sw = np.tile(c.initial_switches(), (len(self.t), 1))
        for name, log in self.solution.switch_log.items():
            k = c.switch_index[name]
            times = np.array([tt for tt, _ in log])
            states = np.array([float(on) for _, on in log])
            idx = np.searchsorted(times, self.t, side="right") - 1
            sw[:, k] = np.where(idx >= 0, states[np.maximum(idx, 0)], sw[:, k])
        return sw

    def signal(self, spec: str) -> np.ndarray:
        """A circuit signal at every row: ``"v(node)"``, ``"v(a,b)"`` [V] or ``"i(ELEMENT)"`` [A] (docs/circuits.md
        section 4), e.g. ``result.signal("i(L1)")``."""
        c = self.system.circuit
        if c is None:
            raise KeyError("signal() needs a drive circuit ([circuit] or [driver])")
        fn = c.signal_function(spec)
        sw = self.switch_states()
        return np.array([fn(tj, yj, sj) for tj, yj, sj in zip(self.t, self.solution.y, sw)], float)
