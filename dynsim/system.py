"""The assembled DAE of one scene: membrane + electrode line + drive port (+ energy ledger).

Written as ``M y' = f(t, y)`` with a diagonal mass matrix ``M`` (1 on differential rows, 0 on algebraic
rows); IDA's residual is ``M yp - f`` and its Jacobian ``cj M - df/dy``. The small-signal path (issue 5)
uses the same ``M`` and ``df/dy``.

State layout (``StateLayout`` names every slot with its unit):

    u_j             segment charge over the segment's initial capacitance, q_j / C0 [V] (section 6);
                    algebraic for an ideal source on ideal electrodes (it follows C(lam) v_s(t))
    lam - lam0      stretch deviation (MODEL.md sections 1, 4); offset so the tolerance acts on the swing
    w               dlam/dt [1/s], only with inertia
    xi_k - lam0     viscous stretches of the Maxwell branches (section 3)
    E_*             energy quadratures [J] (section 9), only when the ledger is asked for

Each block owns its states, rows, Jacobian entries, events and energy terms: the drive port
(:class:`~dynsim.blocks.drive.SourcePort`, no states), the electrode line
(:class:`~dynsim.blocks.electrode.ElectrodeLineBlock`) and the membrane
(:class:`~dynsim.blocks.membrane.MembraneBlock`). They meet through a per-evaluation :class:`Context`: the
stretch and viscous stretches (membrane), the segment voltages ``v_j = u_j c(lam0)/c(lam)``, link
resistances and currents (line, with the port current ``i0`` into the first segment), and the stresses.
The system assembles the layout, the Jacobian pattern, the events and the energy ledger.

The solver evaluates the rows and the Jacobian through :mod:`dynsim.kernel`, one compiled call of the same
equations (``rhs``, ``jac_values``, ``residual``); ``rhs_blocks`` and ``jac_values_blocks`` evaluate them
block by block, the specification that the kernel is tested against.

The start (:meth:`DeaSystem.initial_state`) is the scene's ``[initial]`` section mapped onto the layout by
:mod:`dynsim.initial`; :meth:`DeaSystem.consistent` solves the algebraic rows for the algebraic states and
:meth:`DeaSystem.consistent_derivative` gives the ``y'`` that goes with them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from . import kernel
from .circuit import mna
from .blocks.drive import SourcePort, Waveform, merged_breakpoints
from .blocks.electrode import ElectrodeLineBlock, LineGeometry, SheetResistance
from .blocks.membrane import MembraneBlock
from .errors import SceneError
from .mechanics import Mechanics
from .scene import Scene

LEDGER = ("E_source", "D_source", "D_electrode", "D_viscous", "D_damping", "W_prescribed")


@dataclass
class StateLayout:
    names: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    differential: list[bool] = field(default_factory=list)

    def add(self, name: str, unit: str, differential: bool, count: int = 1) -> slice:
        start = len(self.names)
        for j in range(count):
            self.names.append(name if count == 1 else f"{name}[{j}]")
            self.units.append(unit)
            self.differential.append(differential)
        return slice(start, start + count)

    @property
    def size(self) -> int:
        return len(self.names)


class Context:
    """The shared quantities of one evaluation at (t, y), computed once and read by every block."""

    __slots__ = ("t", "lam", "w", "xi", "u", "el", "stresses", "mean_v2")


# The half-bandwidth of the Newton matrix on band storage (both solve paths: ``solve._jacfn_factory`` and
# ``ida_direct._Solver``; the residual stays exact). The layout is ``[u_1..u_N, lam, w, xi_1..xi_K, ledger]``:
# the line is tridiagonal, ``lam``-``w`` and ``u_N``-``lam`` adjacent; branch ``k``'s row couples to ``lam`` at
# distance ``k + 1`` and the momentum row to ``xi_k`` at distance ``k``, which half-bandwidth 1 drops (K + 2
# kept them). Measured (benchmarks/RESULTS.md, "Speed at equal error, second pass"): the band LU's triangular
# solves are a third of a step at N >= 512 and grow with the stored bandwidth (2 x half-bandwidth); on vhb_sine
# (K = 3) at N = 160 and 512, rtol 1e-4 - 1e-8, half-bandwidth 1 took 0.94-1.14x the residual evaluations of
# K + 2, and with the branches' relaxation times moved to 1e-3 - 1e-6 s (shorter than the steps) 0.80-1.31x:
# within the scatter of the step counts, no cost that grows as a branch gets faster.
NEWTON_HALF_BANDWIDTH = 1


class DeaSystem:
    """The DAE of one scene. Build with :meth:`from_scene`; the plan fixes N, inertia and the ledger."""

    def __init__(self, scene: Scene, segments: int, lumped: bool, inertia: bool, ledger: bool,
                 circuit=None):
        self.scene = scene
        if circuit is None:
            circuit = scene.drive_circuit()
        self.mech = mech = Mechanics.from_scene(scene)
        load = scene.load
        self.prescribed = load.kind in ("clamp", "prescribed")
        if self.prescribed:
            # a prescribed stretch is imposed quasi-statically: the load supplies inertia and damping
            inertia = False
            if load.kind == "clamp":
                self._lam_t, self._lam_s = np.array([0.0]), np.array([load.stretch])
            else:
                self._lam_t, self._lam_s = np.asarray(load.times_s, float), np.asarray(load.stretches, float)
            self.lam0 = float(self.prescribed_stretch(0.0)[0][0])
        else:
            self.lam0 = mech.rest_stretch()
        if segments > 1 and scene.electrodes.sheet_resistance_ohm_per_sq == 0.0:
            raise SceneError("analysis.segments", segments, "1 for ideal electrodes (sheet resistance 0): "
                             "the links between segments would have no resistance")
        self.N = segments
        self.branches = [(b.shear_modulus_Pa, b.lock_Jm, b.shear_modulus_Pa * b.relaxation_time_s)
                         for b in scene.elastomer.branches]
        self.K = len(self.branches)
        self.ledger = ledger
        mode = mech.mode
        self.sheet = SheetResistance.from_scene(scene.electrodes, mode, self.lam0)
        self.line = LineGeometry(segments, lumped, mech.L0, mech.W0, mech.n, mode)
        self.waveform = Waveform(scene.drive)
        self.newton_band = NEWTON_HALF_BANDWIDTH  # band storage's half-bandwidth (see its note)
        self.port = SourcePort(self.waveform, scene.drive.series_resistance_ohm, scene.drive.current_limit_A)
        # an ideal source on ideal electrodes imposes the film's voltage: the charge row is algebraic
        self.ideal_source = self.port.ideal = (circuit is None and self.port.R_s == 0.0
                                               and self.sheet.R_sq0 == 0.0)
        if self.ideal_source and self.port.I_lim is not None:
            raise SceneError("drive.current_limit_A", self.port.I_lim,
                             "omitted for an ideal source on ideal electrodes (series and sheet resistance 0): "
                             "a current limit acts through a resistance")
        self.c0 = float(mode.cap(self.lam0))
        self.C0 = float(mech.capacitance(self.lam0)) / segments  # initial segment capacitance [F]

        # -- blocks and layout ----------------------------------------------------------------------------
        # charges first, mechanics after: the dense Maxwell row and stretch column then sit at the end, so
        # sparse LU has no fill-in (an arrow pointing at the last rows) and the chain stays banded
        self.electrode = ElectrodeLineBlock(self.sheet, self.line, mode, self.c0, self.C0, self.port)
        self.membrane = MembraneBlock(mech, self.lam0, self.branches, inertia, self.prescribed,
                                      self.prescribed_stretch if self.prescribed else None)
        self.blocks = [self.port, self.electrode, self.membrane]
        lay = self.layout = StateLayout()
        self.electrode.declare(lay)
        self.membrane.declare(lay)
        # a drive circuit (docs/circuits.md section 7) after the mechanics; the actuator's ledger stays last
        self.circuit = None
        if circuit is not None:
            from .circuit.mna import Assembly

            self.circuit = asm = Assembly(circuit, None, offset=lay.size, ledger=ledger)
            if asm.port is None:
                raise SceneError("circuit.netlist", circuit.title or "(circuit)",
                                 "a circuit with the actuator as an element: X<name> <tab> <return> dea")
            for name, unit, diff in zip(asm.layout.names, asm.layout.units, asm.layout.differential):
                lay.add(name, unit, diff)
            self.sw = asm.initial_switches()  # the switch vector; a controller runtime drives it in place
            self.port_indices = (asm.branch_index[asm.port.name], asm.node(asm.port.a), asm.node(asm.port.b))
        self.breakdown = scene.breakdown if scene.breakdown.enabled else None
        # the source energy by parts (docs/ledger.md) for a Thevenin or ideal drive, whose rate is known and whose
        # charge only the port moves (a circuit's port voltage is an unknown, a clearing removes charge), with
        # the quadrature Q_dvs unless the drive is constant ([v_s Q] alone); the plan chooses the estimate
        self.source_by_parts = ledger and circuit is None and self.breakdown is None
        self.q_dvs_row = self.source_by_parts and scene.drive.waveform != "dc"
        self.ledger_names = LEDGER + (("D_breakdown",) if self.breakdown is not None else
                                      ("Q_dvs",) if self.q_dvs_row else ())
        # the kernel reads dv_s/dt for an ideal source's ledger (its current) and for Q_dvs
        self.reads_source_rate = ledger and (self.ideal_source or self.q_dvs_row)
        self.sQ = lay.add("energy", "J", True, len(self.ledger_names)) if ledger else slice(0, 0)
        # the breakdown channels' energy and charge quadratures per segment (MODEL.md section 8), after the
        # ledger: the ledger's Newton entries (kernel.ledger_newton_entries) cover every row from the ledger on
        self.sB = slice(lay.size, lay.size)
        if self.breakdown is not None:
            start = lay.size
            lay.add("channel_energy", "J", True, segments)
            lay.add("channel_charge", "C", True, segments)
            self.sB = slice(start, lay.size)
        self.sU, self.iL, self.iW, self.sX = self.electrode.sU, self.membrane.iL, self.membrane.iW, self.membrane.sX
        self.inertia, self.damped = self.membrane.inertia, self.membrane.damped
        self.needs_step_hook = self.electrode.needs_step_hook
        self.n = lay.size
        self.mass = np.array(lay.differential, dtype=float)
        self.algebraic_idx = [i for i, d in enumerate(lay.differential) if not d]
        self._build_pattern()
        assert self.sU.start == 0  # the kernel reads the charges from y[0:N]
        self._P, self._B, self._S = kernel.pack(self)

    @classmethod
    def from_scene(cls, scene: Scene, segments: int | None = None, lumped: bool | None = None,
                   inertia: bool | None = None, ledger: bool = True) -> "DeaSystem":
        a = scene.analysis
        return cls(scene, segments or a.segments, a.electrode_model == "lumped" if lumped is None else lumped,
                   scene.membrane.inertia if inertia is None else inertia, ledger)

    @property
    def lam_max(self) -> float:
        """The electrode's remembered maximum stretch (updated by the solver after each accepted step)."""
        return self.electrode.lam_max

    @lam_max.setter
    def lam_max(self, value: float) -> None:
        self.electrode.lam_max = value

    # -- prescribed stretch -------------------------------------------------------------------------------
    def prescribed_stretch(self, t, side: str = "right"):
        """(lam_p(t), dlam_p/dt) of a clamp or a prescribed history (piecewise linear); at a corner the rate of
        the piece that starts there (``side = "right"``) or of the piece that ends there (``"left"``: the
        residual's, as IDA steps onto a corner from the left; the ledger's work integrates it)."""
        t = np.atleast_1d(np.asarray(t, float))
        lam = np.interp(t, self._lam_t, self._lam_s)
        if len(self._lam_t) == 1:
            return lam, 0.0 * t
        slopes = np.diff(self._lam_s) / np.diff(self._lam_t)
        k = np.clip(np.searchsorted(self._lam_t, t, side=side) - 1, 0, len(slopes) - 1)
        inside = ((t >= self._lam_t[0]) & (t < self._lam_t[-1]) if side == "right" else
                  (t > self._lam_t[0]) & (t <= self._lam_t[-1]))
        return lam, np.where(inside, slopes[k], 0.0)

    def iter_breakpoints(self, t_end: float) -> Iterator[float]:
        """The restart times in (0, t_end), increasing, each once, generated lazily: the drive's (or the drive
        circuit's) corners merged with the prescribed stretch history's."""
        streams = [self.port.iter_breakpoints(t_end) if self.circuit is None else self.circuit.iter_breakpoints(t_end)]
        if self.prescribed:
            streams.append(sorted(float(x) for x in self._lam_t))
        return merged_breakpoints(streams, t_end)

    # -- initial state --------------------------------------------------------------------------------------
    def initial_state(self, initial=None) -> tuple[np.ndarray, np.ndarray]:
        """(y, y') at t = 0 of a start (:class:`~dynsim.scene.Initial`, a dict of its keys, or None: the
        scene's ``[initial]`` section), consistent with the algebraic rows; sets the electrode's remembered
        maximum stretch. Raises SceneError naming the ``initial.*`` key of an inadmissible start."""
        from .initial import start_state

        y = start_state(self, self.scene.initial if initial is None else initial)
        return y, self.consistent_derivative(0.0, y)

    def consistent(self, t: float, y: np.ndarray, max_iter: int = 50) -> tuple[np.ndarray, bool]:
        """``y`` with its algebraic states solved from the algebraic rows (Newton, the differential states
        held); returns (y, converged). A state that already meets them comes back unchanged."""
        y = np.array(y, float)
        alg = np.array(self.algebraic_idx, dtype=np.intp)
        if not len(alg):
            return y, True
        for _ in range(max_iter):
            g = self.rhs(t, y)[alg]
            J = self.jacobian_dense(t, y)[np.ix_(alg, alg)]
            try:
                step = np.linalg.solve(J, g)
            except np.linalg.LinAlgError:
                return y, False
            if not np.all(np.isfinite(step)):
                return y, False
            scale = np.maximum(np.abs(y[alg]), 1.0)
            if np.max(np.abs(step) / scale) < 1e-14:
                return y, True
            y_new = y.copy()
            y_new[alg] -= step
            # keep the stretch inside its domain: halve a step that crosses the lock or goes below 0
            lam_new = y_new[self.iL] + self.lam0
            for _ in range(60):
                if lam_new > 0.0 and self.mech.mode.I1(lam_new) - 3.0 < self.mech.Jm_a:
                    break
                y_new[alg] = 0.5 * (y_new[alg] + y[alg])
                lam_new = y_new[self.iL] + self.lam0
            y = y_new
            if np.max(np.abs(step) / scale) < 1e-12:
                return y, True
        return y, False

    def consistent_derivative(self, t: float, y: np.ndarray) -> np.ndarray:
        """y' at a consistent state: the rows' rates on the differential states; on the algebraic ones the
        derivative of the algebraic rows, ``dg/dy_a y_a' = -(dg/dt + dg/dy_d y_d')`` (dg/dt a forward
        difference: the side the integration goes)."""
        f = self.rhs(t, y)
        yp = f * self.mass
        alg = np.array(self.algebraic_idx, dtype=np.intp)
        if not len(alg):
            return yp
        h = 1e-7 * self.scene.analysis.t_end_s
        g_t = (self.rhs(t + h, y)[alg] - f[alg]) / h
        J = self.jacobian_rows(t, y, alg)  # the algebraic rows only: n x n at N = 4096 would be 134 MB
        diff = np.nonzero(self.mass)[0]
        try:
            yp[alg] = np.linalg.solve(J[:, alg], -(g_t + J[:, diff] @ yp[diff]))
        except np.linalg.LinAlgError:
            pass  # a singular algebraic block (at a fold): IDA starts from y'_a = 0
        return yp

    # -- the shared context -------------------------------------------------------------------------------
    def _unpack(self, y):
        lam, w, xi = self.membrane.unpack(y)
        return lam, w, xi, y[self.sU]

    def _electrical(self, t, lam, u):
        return self.electrode.electrical(t, lam, u)

    def context(self, t: float, y: np.ndarray) -> Context:
        ctx = Context()
        ctx.t = t
        ctx.lam, ctx.w, ctx.xi = self.membrane.unpack(y)
        ctx.u = y[self.sU]
        ctx.el = self.electrode.electrical(t, ctx.lam, ctx.u)
        v = ctx.el["v"]
        ctx.mean_v2 = float(np.dot(v, v)) / self.N
        ctx.stresses = self.membrane.stresses(ctx.lam, ctx.xi, ctx.mean_v2)
        if self.ideal_source:  # the port's current is the rate of C(lam) v_s: it needs the stretch rate
            rate = self.membrane.stretch_rate(t, ctx, voltage_rate=self.waveform.rate(t))
            ctx.el["I"][0] = self.electrode.charging_current(t, ctx.lam, rate)
        return ctx

    def force_partials(self, lam: float, xi: list, el: dict):
        return self.membrane.force_partials(lam, xi, el, self.N)

    # -- f(t, y) ------------------------------------------------------------------------------------------
    def _time_inputs(self, t: float, after: bool = False) -> tuple[float, float, float, float]:
        """(v_s, dv_s/dt, lam_p, dlam_p/dt) at t: the Python-side inputs of the kernel (dv_s/dt only where the
        ledger reads it). The rates are the left limits at a corner (IDA steps onto it from the left), or with
        ``after`` the right limits (the derivative a restart at the corner starts from)."""
        vs_rate = 0.0
        if self.reads_source_rate:
            vs_rate = self.waveform.rate(math.nextafter(t, math.inf) if after else t)
        if self.prescribed:
            lam_p, rate = self.prescribed_stretch(t, "right" if after else "left")
            return self.waveform(t), vs_rate, float(lam_p[0]), float(rate[0])
        return self.waveform(t), vs_rate, 0.0, 0.0

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """f(t, y) of ``M y' = f`` (compiled, :mod:`dynsim.kernel`) going forward from ``t``: the ledger's rates
        with the drive's rate after a corner at ``t`` (the restarts' consistent derivative; the residual has
        the rate before it)."""
        f = np.empty(self.n)
        kernel.rows(t, y, *self._time_inputs(t, after=True), self.lam_max, self._P, self._B, f)
        if self.circuit is not None:
            c = self.circuit
            mna.rows(y, c.source_values(t), self.sw, c.E, c.par, c.gmem, c.gamma_flat, c.node_rows, f)
        return f

    def residual(self, t: float, y: np.ndarray, yp: np.ndarray, res: np.ndarray) -> None:
        """IDA's residual ``M yp - f(t, y)`` into ``res`` (compiled)."""
        if self.circuit is not None:
            c = self.circuit
            kernel.rows(t, y, *self._time_inputs(t), self.lam_max, self._P, self._B, res)
            mna.residual(y, yp, c.source_values(t), self.sw, c.E, c.par, c.gmem, c.gamma_flat, c.node_rows,
                         self.mass, res)  # the circuit's rows, then M yp - f over every row
            return
        kernel.residual(t, y, yp, self.mass, *self._time_inputs(t), self.lam_max, self._P, self._B, res)

    def residual_function(self):
        """:meth:`residual` as a closure over its constants: IDA calls it ~10^3-10^4 times per run and every
        attribute look-up is ~5 % of a call."""
        if self.prescribed or self.circuit is not None:
            return self.residual
        res_k, mass, P, B, vs, el = kernel.residual, self.mass, self._P, self._B, self.waveform, self.electrode
        if self.reads_source_rate:  # the ledger's dv_s/dt (_time_inputs)
            rate = vs.rate

            def residual_with_rate(t, y, yp, res):
                res_k(t, y, yp, mass, vs(t), rate(t), 0.0, 0.0, el.lam_max, P, B, res)

            return residual_with_rate

        def residual(t, y, yp, res):
            res_k(t, y, yp, mass, vs(t), 0.0, 0.0, 0.0, el.lam_max, P, B, res)

        return residual

    def rhs_blocks(self, t: float, y: np.ndarray) -> np.ndarray:
        """f(t, y) with every block writing its own rows: the specification of :meth:`rhs`."""
        ctx = self.context(t, y)
        f = np.empty(self.n)
        self.membrane.rhs(t, ctx, f)
        self.electrode.rhs(ctx, f)
        if self.ledger:
            f[self.sQ] = self._powers(t, ctx)
        return f

    def _powers(self, t: float, ctx: Context) -> np.ndarray:
        """Rates of the ledger quadratures [W], gathered from the blocks' energy terms (MODEL.md section 9)."""
        p = {**self.port.powers(t, ctx), **self.electrode.powers(ctx), **self.membrane.powers(t, ctx),
             "D_breakdown": 0.0}  # the blocks have no breakdown channels: the kernel is their only statement
        if self.q_dvs_row:  # Q dv_s/dt: the source energy by parts (ledger_series)
            p["Q_dvs"] = self.C0 * float(np.sum(ctx.u)) * self.waveform.rate(t)
        return np.array([p[k] for k in self.ledger_names])

    def ledger_series(self, t: np.ndarray, Y: np.ndarray, source: str = "power") -> dict[str, np.ndarray]:
        """Every ledger term [J] at the rows ``t`` [s], ``Y`` (states in rows), counted from the first row.

        ``source`` (the plan's ``source_energy``): ``"power"``, the source energy is the quadrature of
        ``v_s i0``; ``"by_parts"`` (a Thevenin or ideal drive), it is ``[v_s Q] - int Q dv_s`` (docs/ledger.md),
        the charge ``Q`` a state and the quadrature ``Q_dvs`` of it against the drive's exact rate: accurate
        where the port current, held by IDA only to a derivative's accuracy, cancels digits. ``Q_dvs`` is not a
        term of the balance and is left out."""
        if source not in ("power", "by_parts") or (source == "by_parts" and not self.source_by_parts):
            raise ValueError(f"source = {source!r}: 'power', or 'by_parts' for a Thevenin or ideal drive's ledger")
        Y = np.atleast_2d(np.asarray(Y, float))
        D = Y[:, self.sQ] - Y[0, self.sQ]
        out = {k: D[:, i] for i, k in enumerate(self.ledger_names) if k != "Q_dvs"}
        if source == "by_parts":
            vQ = np.array([self.waveform(tk) for tk in np.atleast_1d(t)]) * self.C0 * Y[:, self.sU].sum(axis=1)
            out["E_source"] = vQ - vQ[0] - (D[:, self.ledger_names.index("Q_dvs")] if self.q_dvs_row else 0.0)
        return out

    def port_voltage(self, y: np.ndarray):
        """v(tab) - v(ret) of a drive circuit's actuator port in state(s) ``y`` (rows) [V]."""
        _, tab, ret = self.port_indices
        y = np.asarray(y)
        return (y[..., tab] if tab >= 0 else 0.0) - (y[..., ret] if ret >= 0 else 0.0)

    # -- breakdown channels (MODEL.md section 8) ---------------------------------------------------------------
    def set_channel(self, segment: int, conductance_S: float) -> None:
        """A breakdown channel across ``segment`` (0: none), read by the compiled rows."""
        self._P[kernel.N_PARAMS + segment] = conductance_S

    def set_active_fraction(self, segment: int, fraction: float) -> None:
        """The electroded fraction of ``segment`` left after clearing (1: intact)."""
        self._P[kernel.N_PARAMS + self.N + segment] = fraction

    def active_fractions(self) -> np.ndarray:
        return self._P[kernel.N_PARAMS + self.N:kernel.N_PARAMS + 2 * self.N].copy()

    # -- Jacobian df/dy -----------------------------------------------------------------------------------
    def _build_pattern(self) -> None:
        """The fixed (row, col) list of the blocks' df/dy entries (ledger rows: diagonal only, via M)."""
        U = list(range(self.sU.start, self.sU.stop))
        entries = self.membrane.pattern(U) + self.electrode.pattern(self.iL)
        if self.circuit is not None:  # the port row (kernel._line_jacobian) and its current into the line
            ip, tab, ret = self.port_indices
            port = [(U[0], ip), (ip, U[0]), (ip, self.iL), (ip, ip), (ip, tab), (ip, ret)]
            self.port_slots = [len(entries) + k if -1 not in rc else -1 for k, rc in enumerate(port)]
            entries += [rc if -1 not in rc else (ip, ip) for rc in port]  # absent ones: a zero duplicate
        self.pat_rows = np.array([r for r, _ in entries], dtype=np.intp)
        self.pat_cols = np.array([c for _, c in entries], dtype=np.intp)
        self._slot = {rc: k for k, rc in enumerate(entries)}
        self.membrane.bind(self._slot, U)
        self.electrode.bind(self._slot, self.iL)

    def jac_values(self, t: float, y: np.ndarray) -> np.ndarray:
        """df/dy at the pattern entries (compiled; ledger rows are left out: they never feed back)."""
        vals = np.empty(len(self.pat_rows))
        kernel.jacobian(t, y, self.waveform(t), self.lam_max, self._P, self._B, self._S, vals)
        return vals

    def jac_values_blocks(self, t: float, y: np.ndarray) -> np.ndarray:
        """df/dy from the blocks' own Jacobian entries: the specification of :meth:`jac_values`."""
        ctx = self.context(t, y)
        vals = np.zeros(len(self.pat_rows))
        self.membrane.jac(ctx, vals, self.N)
        self.electrode.jac(ctx, vals)
        return vals

    def jacobian_dense(self, t: float, y: np.ndarray) -> np.ndarray:
        """df/dy as a dense matrix (for tests and small systems)."""
        return self.jacobian_rows(t, y, np.arange(self.n))

    def jacobian_rows(self, t: float, y: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The rows ``rows`` of df/dy, dense: a (len(rows), n) array (never n x n for a few rows)."""
        where = np.full(self.n, -1, dtype=np.intp)
        where[rows] = np.arange(len(rows))
        J = np.zeros((len(rows), self.n))
        r = where[self.pat_rows]
        mine = r >= 0
        np.add.at(J, (r[mine], self.pat_cols[mine]), self.jac_values(t, y)[mine])
        if self.circuit is not None:
            c = self.circuit
            vals = np.zeros(len(c.pat_rows))
            mna.jacobian(y, c.source_values(t), self.sw, c.E, c.par, c.gmem, c.gamma_flat, vals)
            keep = (c.pat_rows >= 0) & (c.pat_cols >= 0)
            keep[keep] = where[c.pat_rows[keep]] >= 0
            np.add.at(J, (where[c.pat_rows[keep]], c.pat_cols[keep]), vals[keep])
        return J

    # -- events -------------------------------------------------------------------------------------------
    def event_functions(self, pull_in_stretch: float | None, disabled: set[str] = frozenset()):
        """(names, g(t, y) -> array, directions) of the blocks' physical events; each g crosses zero at it."""
        events = [e for e in self.membrane.events(pull_in_stretch, self.N, self.c0) + self.electrode.events()
                  if e[0] not in disabled]
        order = {"gent_lock": 0, "percolation_loss": 1, "pull_in": 2}
        events.sort(key=lambda e: order.get(e[0], 9))
        names = [e[0] for e in events]
        dirs = [e[1] for e in events]
        fns = [e[2] for e in events]
        membrane = self.membrane

        def g(t, y):
            ctx = Context()
            ctx.lam, ctx.w, ctx.xi = membrane.unpack(y)
            ctx.u = y[self.sU]
            return np.array([fn(ctx) for fn in fns])

        return names, g, dirs
