"""A transient simulation of one scene: plan, system and tolerances are built once, then run.

    sim = Simulation(scene)
    print(sim.plan)            # what it will do and why
    result = sim.run()         # TransientResult: result["current_A"], result.ledger(), result.events
"""

from __future__ import annotations

import numpy as np

from .initial import start_vector
from .plan import make_plan
from .result import TransientResult
from .scene import Initial, Scene
from .solve import integrate
from .system import DeaSystem


def kernel_port_voltage(system: DeaSystem, y: np.ndarray):
    """v(tab) - v(ret) of a circuit's actuator port in state(s) ``y`` [V]."""
    _, tab, ret = system.port_indices
    y = np.asarray(y)
    v = y[..., tab] if tab >= 0 else 0.0
    return v - (y[..., ret] if ret >= 0 else 0.0)


class Simulation:
    """Build the DAE of ``scene`` once; :meth:`run` integrates it with IDA."""

    def __init__(self, scene: Scene, circuit=None):
        self.scene = scene
        self.plan = make_plan(scene)
        p = self.plan
        # the plan's scene: the scene with the viscous branches the plan relaxed dropped (analysis.fidelity)
        self.system = DeaSystem(p.scene, p.segments, p.lumped, p.inertia, p.ledger, circuit=circuit)
        self.tolerances = p.tolerances(scene, self.system)
        if self.system.circuit is not None:  # the circuit sets the scales, and the Newton matrix is dense
            from .switched import circuit_tolerances

            self.tolerances = circuit_tolerances(self.system, self.tolerances, scene.analysis.rtol,
                                                 scene.analysis.t_end_s)
            self.plan.storage = "dense"
            self.plan.current_output = "port"

    def _terminal_voltage(self, t, y):
        s = self.system
        if s.circuit is not None:
            return float(kernel_port_voltage(s, y))
        lam, _, _, u = s._unpack(y)
        el = s._electrical(t, lam, u)
        return el["v"][0] + el["r1"] * el["I"][0]

    def run(self, output_times: np.ndarray | None = None, y0: np.ndarray | Initial | dict | None = None,
            t_end: float | None = None) -> TransientResult:
        """Integrate to ``analysis.t_end_s``. Raises SolverError on failure; events stop or flag per scene.

        The rows are, by default (``analysis.output_grid = "steps"``), IDA's accepted steps thinned to at most
        ``analysis.output_points``; with ``"uniform"``, ``analysis.output_points`` uniform samples. Explicit
        ``output_times`` [s] are where IDA returns the solution, interpolated by IDA itself. The start, every
        breakpoint, every event and the stop are rows in all three. ``y0`` is the start (default: the scene's
        ``[initial]``): an :class:`~dynsim.scene.Initial` or a dict of its keys, or a vector in
        ``system.layout`` (checked: length and an admissible state, else SceneError naming ``y0``). ``t_end``
        [s] overrides ``analysis.t_end_s``."""
        if y0 is not None:
            y0 = start_vector(self.system, y0)
        a = self.scene.analysis
        t_end = a.t_end_s if t_end is None else t_end
        if output_times is None and a.output_grid == "uniform":
            output_times = np.linspace(0.0, t_end, a.output_points)
        run = integrate
        if self.system.circuit is not None:
            from .switched import integrate_switched as run
        sol = run(self.system, t_end, self.tolerances, storage=self.plan.storage,
                        event_policy=self.plan.events, pull_in_stretch=self.plan.pull_in_stretch,
                        max_order=a.max_order, max_step=a.max_step_s,
                        first_step=self.plan.first_step, voltage_of=self._terminal_voltage,
                        output_times=output_times, y0=y0, max_outputs=a.output_points,
                        memory_limit_bytes=a.memory_limit_bytes)
        return TransientResult(self.system, sol, self.plan)


def simulate(scene: Scene) -> TransientResult:
    """Run a transient scene (shorthand for ``Simulation(scene).run()``)."""
    return Simulation(scene).run()
