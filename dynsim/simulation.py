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
from . import ida_direct
from .system import DeaSystem


def _driver_model(scene: Scene):
    """(the scene to simulate, the plan's decision or None, averaged?): a BCM converter preset replaced by its
    cycle-averaged model where ``analysis.driver_model`` asks for it, or allows it (``auto``: admissible, and
    at least 3 actuation cycles)."""
    if scene.driver.topology not in ("buck_boost", "flyback") or scene.analysis.driver_model == "switched":
        return scene, None, False
    from .circuit.averaged import averaged_scene, averaging_admissible
    from .efficiency import actuation_period
    from .plan import Decision

    ok, why, err = averaging_admissible(scene)
    T = actuation_period(scene.drive_circuit())
    cycles = scene.analysis.t_end_s / T if T else 1.0
    if scene.analysis.driver_model == "auto" and not (ok and cycles >= 3.0):
        reason = why if not ok else f"{cycles:.3g} actuation cycles < 3: the switched model is affordable"
        return scene, Decision("drive circuit", "switched converter", f"analysis.driver_model = 'auto'; {reason}"), False
    return averaged_scene(scene), Decision(
        "drive circuit", "cycle-averaged converter",
        f"analysis.driver_model = {scene.analysis.driver_model!r}; {why}; estimated tab-voltage error "
        f"{err:.2g} of the reference peak (docs/circuits.md section 8)", err, "tab voltage of the reference peak"), True


class Simulation:
    """Build the DAE of ``scene`` once; :meth:`run` integrates it with IDA."""

    def __init__(self, scene: Scene, circuit=None):
        self.source_scene = scene  # the scene as given (the converter's parameters, for an averaged model)
        scene, decision, self.averaged = _driver_model(scene)
        self.scene = scene
        self.plan = make_plan(scene)
        if decision is not None:
            self.plan.decisions.append(decision)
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
        if self.system.breakdown is not None:  # channels switch on and off: the switched integration, dense
            from .breakdown.events import breakdown_tolerances

            self.tolerances = breakdown_tolerances(self.system, self.tolerances)
            self.plan.storage = "dense"
            if self.plan.current_output == "rate_of_charge":  # a channel's current leaves the film itself
                self.plan.current_output = "link"

    def _terminal_voltage(self, t, y):
        s = self.system
        if s.circuit is not None:
            return float(s.port_voltage(y))
        lam, _, _, u = s._unpack(y)
        el = s._electrical(t, lam, u)
        return el["v"][0] + el["r1"] * el["I"][0]

    def run(self, output_times: np.ndarray | None = None, y0: np.ndarray | Initial | dict | None = None,
            t_end: float | None = None, breakdown=None, solver: str | None = None) -> TransientResult:
        """Integrate to ``analysis.t_end_s``. Raises SolverError on failure; events stop or flag per scene.

        The rows are, by default (``analysis.output_grid = "steps"``), IDA's accepted steps thinned to at most
        ``analysis.output_points``; with ``"uniform"``, ``analysis.output_points`` uniform samples. Explicit
        ``output_times`` [s] are where IDA returns the solution, interpolated by IDA itself. The start, every
        breakpoint, every event and the stop are rows in all three. ``y0`` is the start (default: the scene's
        ``[initial]``): an :class:`~dynsim.scene.Initial` or a dict of its keys, or a vector in
        ``system.layout`` (checked: length and an admissible state, else SceneError naming ``y0``). ``t_end``
        [s] overrides ``analysis.t_end_s``. ``breakdown``: a
        :class:`~dynsim.breakdown.events.BreakdownRuntime` that carries a device's weak spots from an earlier
        run (proof testing, :meth:`run_proof_test`); default a fresh population from ``breakdown.seed``.
        ``solver``: ``"auto"`` (the compiled IDA path of :mod:`dynsim.ida_direct` where it can run the system,
        else scikit-sundae; the same rows and trajectory), ``"scikit"`` or ``"compiled"``; default the
        environment variable ``DYNSIM_SOLVER``, else ``"auto"``."""
        if y0 is not None:
            y0 = start_vector(self.system, y0)
        a = self.scene.analysis
        t_end = a.t_end_s if t_end is None else t_end
        if output_times is None and a.output_grid == "uniform":
            output_times = np.linspace(0.0, t_end, a.output_points)
        if self.system.circuit is not None or self.system.breakdown is not None:
            from .switched import integrate_switched as run
        else:  # the compiled IDA path where it can run the system (dynsim.ida_direct.select)
            run = ida_direct.select(self.system, self.plan.events, self.plan.pull_in_stretch, solver)
        sol = run(self.system, t_end, self.tolerances, storage=self.plan.storage,
                        event_policy=self.plan.events, pull_in_stretch=self.plan.pull_in_stretch,
                        max_order=a.max_order, max_step=a.max_step_s,
                        first_step=self.plan.first_step, voltage_of=self._terminal_voltage,
                        output_times=output_times, y0=y0, max_outputs=a.output_points,
                        memory_limit_bytes=a.memory_limit_bytes,
                        **({"breakdown": breakdown} if breakdown is not None else {}))
        return TransientResult(self.system, sol, self.plan)

    def run_proof_test(self, runs: int | None = None) -> list[TransientResult]:
        """The scene's drive run ``runs`` times (default ``breakdown.runs``) on the same device: each run starts
        from the scene's ``[initial]`` state with the weak spots, cleared area and hard channels the earlier
        runs left (MODEL.md section 8, seed Fig. 13)."""
        from .breakdown.events import BreakdownRuntime

        if self.system.breakdown is None:
            from .errors import SceneError

            raise SceneError("breakdown.enabled", False, "true for a proof test")
        runs = self.system.breakdown.runs if runs is None else runs
        results, pop = [], None
        for k in range(runs):
            rt = BreakdownRuntime(self.system, population=pop, run=k)
            res = self.run(breakdown=rt)
            results.append(res)
            pop = rt.pop
            if rt.stop:
                break
        return results


def simulate(scene: Scene) -> TransientResult:
    """Run a transient scene (shorthand for ``Simulation(scene).run()``)."""
    return Simulation(scene).run()
