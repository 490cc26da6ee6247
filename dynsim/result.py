"""Transient results: named outputs with units, computed lazily, and the energy ledger (MODEL.md section 9).

``result["current_A"]`` evaluates the output at every output time (``analysis.output_points`` uniform
samples, interpolated by IDA, plus event times) the first time it is asked for, vectorised over time, and
caches it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .solve import RATE_CHARGE, RATE_STRETCH, Solution, rates_of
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


#: Elements of a (times, N) block that the output reductions work on at once (2 MB: stays in cache).
_BLOCK_ELEMENTS = 1 << 18


class _Once:
    """Values computed from their recipes on first use, then kept; a recipe reads the others through the
    table (``recipe(table)``). The outputs (``outputs``) come out as fresh float arrays: an output never
    shares memory with an intermediate that other outputs still read (a caller may modify it in place)."""

    def __init__(self, recipes: dict, outputs: list[str]):
        self._recipes, self._outputs, self._values = recipes, set(outputs), {}

    def __getitem__(self, key: str):
        if key not in self._values:
            value = self._recipes[key](self)
            self._values[key] = np.array(value, float) if key in self._outputs else value
        return self._values[key]


@dataclass
class TransientResult:
    """A transient run: the solution at the output times, the plan, events and statistics."""

    system: DeaSystem
    solution: Solution
    plan: object
    _cache: dict = field(default_factory=dict)
    _table: _Once | None = field(default=None, repr=False)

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
            self._check_names([name])
            if self._table is None:  # the intermediates shared by the outputs, each computed once per result
                sol = self.solution
                self._table = self._outputs(sol.t, sol.y, sol.lam_max, sol.rates)
            self._cache[name] = self._table[name]
        return self._cache[name]

    def __getstate__(self) -> dict:
        # the table of intermediates holds closures, which do not pickle; it is rebuilt when next needed
        return {**self.__dict__, "_table": None}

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
        """Outputs ``names`` at the states ``Y`` (rows), vectorised over time, with derivatives ``Yp`` (every
        state's; the rows keep only their rates, :func:`dynsim.solve.row_rates`).

        The terminal current is the link current ``(v_s - v_1) / (R_s + r_1)`` of the residual, or, where the
        plan found that to be a small difference of kilovolt nodes (``plan.current_output``), the rate of the
        total charge ``C0 sum_j du_j/dt`` from ``Yp`` (Kirchhoff at the tab: the same current, without the
        cancellation)."""
        self._check_names(names)
        table = self._outputs(t, Y, lam_max, None if Yp is None else rates_of(self.system, Yp))
        return {n: table[n] for n in names}

    def _check_names(self, names: list[str]) -> None:
        unknown = [n for n in names if n not in self.available()]
        if unknown:
            raise KeyError(f"unknown outputs {unknown}; available: {self.available()}")

    def _outputs(self, t: np.ndarray, Y: np.ndarray, lam_max: np.ndarray, rates: np.ndarray | None) -> _Once:
        """Every output at the states ``Y`` (rows), with the rates of their derivatives ``rates`` (rows of
        ``Solution.rates``: dlam/dt and sum_j du_j/dt), as a table that computes an output, and the intermediates
        it needs (the segment voltages, the stresses, the drive voltage...), on first use and keeps them:
        reading all outputs costs each intermediate once (issue 12 item 5). The blocks' functions take arrays
        as they take floats, so each is vectorised over time."""
        sysm, mech = self.system, self.system.mech
        mode, mb = mech.mode, sysm.membrane
        t = np.asarray(t, float)

        def line(v):
            """The reductions over the segments, a row per time, in blocks of rows: the (times, N) voltages
            ``v_j = u_j c(lam0) / c(lam) / w_j`` (docs/model.md G) are never held whole (64 MB at N = 4096)."""
            U, ratio = v["U"], sysm.c0 / mode.cap(v["lam"])
            cleared = len(t) == len(self.t) and (self.solution.breakdown or {}).get("fractions")
            W = self.active_fractions() if cleared else None  # else every fraction is 1: no division
            out = {k: np.empty(len(t)) for k in ("V_tab", "V_far", "mean_v2", "sum_UV", "W_mean")}
            step = max(1, _BLOCK_ELEMENTS // max(U.shape[1], 1))
            for a in range(0, len(t), step):
                rows = slice(a, a + step)
                Ub = U[rows]
                V = Ub * ratio[rows, None]
                if W is not None:
                    V /= W[rows]
                out["V_tab"][rows], out["V_far"][rows] = V[:, 0], V[:, -1]
                out["mean_v2"][rows] = np.mean(V * V if W is None else W[rows] * V * V, axis=1)
                out["sum_UV"][rows] = np.sum(Ub * V, axis=1)
                out["W_mean"][rows] = 1.0 if W is None else W[rows].mean(axis=1)
            return out

        def vs(v):
            if sysm.circuit is not None:  # the circuit drives the port: its voltage and current are states
                return sysm.port_voltage(Y)
            return np.array([sysm.waveform(tj) for tj in t])

        def i0(v):
            if sysm.circuit is not None:
                return Y[:, sysm.port_indices[0]]
            if rates is not None and self.plan.current_output == "rate_of_charge":
                return sysm.C0 * rates[:, RATE_CHARGE]
            return sysm.port.current_at(v["vs"], v["line"]["V_tab"], v["r1"])[0]

        def rate(v):
            if sysm.prescribed:
                return sysm.prescribed_stretch(t)[1]
            if sysm.inertia:
                return v["w"]
            if sysm.damped:
                return (v["s_load"] + v["s_e"] - v["s_el"] - v["s_visc"]) / mech.c_d
            return rates[:, RATE_STRETCH] if rates is not None else np.full_like(v["lam"], np.nan)  # algebraic: IDA's y'

        recipes = {
            # intermediates
            "lam": lambda v: Y[:, sysm.iL] + sysm.lam0,
            "w": lambda v: Y[:, sysm.iW] if sysm.iW is not None else None,
            "xi": lambda v: [Y[:, k] + sysm.lam0 for k in range(sysm.sX.start, sysm.sX.stop)],
            "U": lambda v: Y[:, sysm.sU],
            "line": line,
            "sheet": lambda v: sysm.sheet(v["lam"], np.maximum(lam_max, v["lam"])),
            "R_sq": lambda v: v["sheet"][0],
            "R_line": lambda v: sysm.line.line_resistance(v["R_sq"], v["sheet"][1], v["lam"])[0] * v["ones"],
            "r1": lambda v: sysm.line.share[0] * v["R_line"],
            "vs": vs,
            "i0": i0,
            "stresses": lambda v: mb.stresses(v["lam"], v["xi"], v["line"]["mean_v2"]),
            "s_load": lambda v: v["stresses"][0],
            "s_e": lambda v: v["stresses"][1],
            "s_el": lambda v: v["stresses"][2],
            "s_visc": lambda v: sum(v["stresses"][3], np.zeros_like(v["lam"])),
            "rate": rate,
            "lam3": lambda v: mode.thickness_stretch(v["lam"]),
            "ones": lambda v: np.ones_like(v["lam"]),
            # the outputs (OUTPUTS)
            "time_s": lambda v: t, "stretch": lambda v: v["lam"], "stretch_rate_per_s": lambda v: v["rate"],
            "thickness_stretch": lambda v: v["lam3"],
            "thickness_m": lambda v: mech.H * v["lam3"],
            "area_m2": lambda v: mech.L0 * mech.W0 * mode.area_stretch(v["lam"]),
            "source_voltage_V": lambda v: v["vs"],
            "terminal_voltage_V": lambda v: v["line"]["V_tab"] + v["r1"] * v["i0"],
            "current_A": lambda v: v["i0"], "charge_C": lambda v: sysm.C0 * v["U"].sum(axis=1),
            "capacitance_F": lambda v: mech.capacitance(v["lam"]) * v["line"]["W_mean"],
            "electrode_resistance_ohm": lambda v: v["R_line"],
            "sheet_resistance_ohm_per_sq": lambda v: v["R_sq"] * v["ones"],
            "far_end_voltage_V": lambda v: v["line"]["V_far"], "mean_square_voltage_V2": lambda v: v["line"]["mean_v2"],
            "maxwell_stress_Pa": lambda v: v["s_e"], "elastic_stress_Pa": lambda v: v["s_el"],
            "viscous_stress_Pa": lambda v: v["s_visc"],
            "load_stress_Pa": lambda v: v["s_load"] * v["ones"],
            "reaction_force_N": lambda v: ((v["s_el"] + v["s_visc"] - v["s_e"]) * mech.face_area if sysm.prescribed
                                           else 0.0 * v["ones"]),
            "electrostatic_energy_J": lambda v: 0.5 * sysm.C0 * v["line"]["sum_UV"],
            "elastic_energy_J": lambda v: mb.elastic_energy(v["lam"], v["xi"]) * v["ones"],
            "kinetic_energy_J": lambda v: mech.kinetic_energy(v["w"]) if v["w"] is not None else 0.0 * v["ones"],
        }
        for k in range(sysm.K):
            recipes[f"viscous_stretch_{k}"] = lambda v, k=k: v["xi"][k]
        return _Once(recipes, outputs=self.available())

    # -- energy ledger (MODEL.md section 9) ---------------------------------------------------------------
    def ledger(self) -> dict:
        """Every term of the energy balance over the run [J] and its relative residual."""
        sysm = self.system
        if not sysm.ledger:
            raise ValueError("the energy ledger was not integrated (analysis.ledger = false)")
        rows = [0, len(self.t) - 1]
        terms = sysm.ledger_series(self.t[rows], self.solution.y[rows], self.plan.source_energy)
        terms = {k: v[-1] for k, v in terms.items()}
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
        # start in which nothing moves would otherwise divide rounding by rounding; the elastic energy at the
        # start is left out: it holds the prestretch, which the run does not exchange), and at least the energy
        # of the film at 1 V (the plan resolves voltages relative to at least 1 V): the terms of a run at a drive
        # of 1e-60 V are rounding, relative to themselves anything
        stored0 = max(float(ends["electrostatic_energy_J"][0]), float(ends["kinetic_energy_J"][0]))
        scale = max(max(abs(v) for v in out.values()), stored0, 0.5 * sysm.C0 * sysm.N)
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
