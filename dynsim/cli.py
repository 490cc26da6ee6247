"""Command line: ``dynsim run``, ``dynsim netlist``, ``dynsim crosscheck``, ``dynsim sweep``, ``dynsim scenes``,
``dynsim keys``.

Exit status (docs/cli.md): 0 success; 2 a bad scene or a bad argument, reported before anything is solved
or written, naming the key or argument, its value and what is valid; 1 a run that failed (a solver failure
names the time, the state and a hint); 130 and 143 interrupted by SIGINT or SIGTERM. Whatever the status,
an output holds a complete run or what it held before (:class:`dynsim.report.OutputDir`).
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

from . import builtin
from .errors import DynsimError, SceneError
from .params import describe_fields
from .report import ArgumentError
from .scene import SECTIONS, Branch


def _output_path(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not a path: give a directory or file name (not empty)")
    return text


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: a number of seconds, 0 < value < inf")
    return value


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: a whole number of worker processes >= 1")
    return value


_SCENE_HELP = ("a scene file (.toml; .json: a summary.json, whose parameters repeat its run) or a built-in scene "
               "name; an argument is a file if it ends in .toml or .json or is an existing file")
_OUT_HELP = ("output directory: new, empty, or the output of an earlier dynsim run, which is replaced as a whole "
             "when the new run succeeds")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dynsim",
        description="Circuit-level dynamic simulator for dielectric elastomer actuators. A scene (TOML) states "
                    "the device, materials, electrodes, drive, load and the analysis; see docs/scenes.md.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the analysis a scene asks for and write its data, plots and summary.json",
                       description="Run SCENE (a TOML file, a summary.json to repeat its run, or the name of a built-in "
                                   "scene from 'dynsim scenes'). Writes DIR/summary.json (scalar results, the resolved "
                                   "parameters, versions and scene source), CSV files with units in the column names, "
                                   "and PNG plots, all at once when the run succeeds. A bad scene or argument exits "
                                   "with status 2 and writes nothing. See docs/cli.md.")
    r.add_argument("scene", help=_SCENE_HELP)
    r.add_argument("--out", "-o", required=True, type=_output_path, help=_OUT_HELP)
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    nl = sub.add_parser("netlist", help="export a scene as an ngspice netlist (complete deck or the .subckt)",
                        description="Write SCENE as an ngspice netlist of the same model: a complete deck that runs "
                                    "the scene's drive (.tran from rest), or with --subckt only the actuator's "
                                    ".subckt (pins: tab ret lam force) for your own circuits. See docs/spice.md.")
    nl.add_argument("scene", help=_SCENE_HELP)
    nl.add_argument("-o", "--output", required=True, type=_output_path,
                    help="netlist file to write (.cir), written whole or not at all; '-' writes to standard output")
    nl.add_argument("--subckt", action="store_true", help="write only the .subckt block")
    cc = sub.add_parser("crosscheck", help="run IDA and ngspice on the same scene and compare them",
                        description="Run SCENE (a transient) through dynsim's IDA core and through ngspice on the "
                                    "exported deck; write both traces (crosscheck.csv), deviation plots and "
                                    "summary.json key 'crosscheck' (max_rel_dev_stretch, max_rel_dev_current, wall "
                                    "times, ngspice settings).")
    cc.add_argument("scene", help=_SCENE_HELP)
    cc.add_argument("--out", "-o", required=True, type=_output_path, help=_OUT_HELP)
    cc.add_argument("--timeout", type=_timeout, default=900.0, metavar="SECONDS",
                    help="longest ngspice run (default 900 s); from 32 segments on, a short calibration run "
                         "estimates ngspice's time first (printed to stderr) and a run estimated to exceed the "
                         "timeout is refused")
    sw = sub.add_parser("sweep", help="run a scene's analysis over a grid of parameter values (resumable)",
                        description="Run SCENE's analysis at every point of a grid: the product of the --set axes "
                                    "(or with --zip the axes side by side). Every point's scene is validated before "
                                    "any runs (a bad key or value exits 2 naming the point and key; nothing written). "
                                    "Each point is stored as it finishes in DIR/points/<hash>/ (summary.json and "
                                    "the job's files; a failed point's error.json), keyed by a hash of its resolved "
                                    "parameters, so the same command resumes an interrupted sweep and reuses what "
                                    "is there; DIR/sweep.csv (and sweep.parquet with pyarrow) tabulates every point. "
                                    "See docs/sweeps.md.")
    sw.add_argument("scene", help=_SCENE_HELP)
    sw.add_argument("--set", action="append", required=True, dest="axes", metavar="KEY=VALUES",
                    help="an axis: a dotted scene key (drive.frequency_Hz) or seed, and its values: a list 1,2,5, "
                         "lin:START:STOP:COUNT or log:START:STOP:COUNT; repeat for more axes")
    sw.add_argument("--out", "-o", required=True, type=_output_path, metavar="DIR",
                    help="the sweep's directory: new, empty, or an earlier sweep's (its points are reused)")
    sw.add_argument("--zip", action="store_true", help="zip the axes (equal lengths) instead of their product")
    sw.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local: a process pool on this machine (default); dask: a Dask cluster (--scheduler)")
    sw.add_argument("--workers", type=_workers, metavar="N",
                    help="local worker processes (default: the CPUs; 1 runs the points in this process)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="with --executor dask: the scheduler, tcp://host:8786")
    sw.add_argument("--plots", action="store_true", help="write each point's PNG plots (default: none)")
    sw.add_argument("--retry-failed", action="store_true",
                    help="run again points recorded as failed (default: keep their recorded error)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar (shown only on a terminal anyway)")
    pl = sub.add_parser("plan", help="print the fidelity a transient scene runs at, with reasons and estimated errors",
                        description="Print the plan of SCENE: each fidelity decision (electrode segments, inertia, "
                                    "viscous branches, ledger, Jacobian, events) with its reason and estimated error "
                                    "against the accuracy target. See docs/plan.md.")
    pl.add_argument("scene", help=_SCENE_HELP)
    pl.add_argument("--auto", action="store_true", help="the plan's own choices (analysis.fidelity = 'auto')")
    pl.add_argument("--json", action="store_true", help="print the decisions as JSON")
    pl.add_argument("--compare", action="store_true",
                    help="also run the scene at its own fidelity and at the plan's (interleaved repeats) and against a "
                         "tight full-fidelity reference; print times, measured and stated errors")
    sub.add_parser("scenes", help="list the built-in example scenes",
                   description="List the built-in example scenes with their descriptions and file paths.")
    k = sub.add_parser("keys", help="list every scene key with its default, valid range and meaning",
                       description="Document the scene format: every section and key, default, valid range.")
    k.add_argument("section", nargs="?", choices=[*SECTIONS, "branch"], help="only this section")
    k.add_argument("--markdown", action="store_true", help="print as Markdown tables (docs/scenes.md)")
    return p


def _cmd_scenes() -> int:
    for name in builtin.names():
        print(f"{name:32s} {builtin.describe(name)}")
        print(f"{'':32s} {builtin.path(name)}")
    return 0


def _cmd_keys(section: str | None, markdown: bool = False) -> int:
    items = {**SECTIONS, "branch": Branch}
    for name, cls in items.items():
        if section and name != section:
            continue
        title = f"[{name}]" if name != "branch" else "[[elastomer.branches]]"
        if markdown:
            print(f"### `{title}`\n\n| key | default | valid | meaning |\n|---|---|---|---|")
            for key, default, valid, doc in describe_fields(cls):
                print(f"| `{key}` | `{default}` | {valid} | {doc} |")
        else:
            print(title)
            for key, default, valid, doc in describe_fields(cls):
                print(f"  {key:28s} default {default:12s} {valid:40s} {doc}")
        print()
    return 0


def _guarded(args, action, failure: str):
    """Load the scene and run ``action(scene, source)``: status 2 on a bad scene or argument (nothing
    written), 1 on a failed run, else 0 with the scene and the action's result."""
    try:
        scene, source = builtin.load_source(args.scene)
        if getattr(args, "no_plots", False):
            scene.outputs.plots = False
        return 0, scene, action(scene, source)
    except SceneError as exc:
        print(f"dynsim: bad scene {args.scene}: {exc}", file=sys.stderr)
    except ArgumentError as exc:
        print(f"dynsim: {exc}", file=sys.stderr)
    except DynsimError as exc:
        if _is_ngspice_cost_error(exc):  # refused before ngspice started: the argument is what to change
            err = ArgumentError("--timeout", args.timeout, f"at least ngspice's estimated time, {exc.estimate_s:.0f} s",
                                f"{exc.detail}; raise --timeout or lower analysis.segments")
            print(f"dynsim: {err}", file=sys.stderr)
            return 2, None, None
        print(f"dynsim: {failure}: {exc}", file=sys.stderr)
        return 1, None, None
    return 2, None, None


def _is_ngspice_cost_error(exc: Exception) -> bool:
    """Whether ``exc`` is crosscheck's NgspiceCostError, without importing the cross-check (and its ngspice and
    spice-export modules) for a command that never ran it: only a loaded module can have raised one."""
    crosscheck = sys.modules.get("dynsim.analysis.crosscheck")
    return crosscheck is not None and isinstance(exc, crosscheck.NgspiceCostError)


def _cmd_netlist(args) -> int:
    from .plan import planned_system
    from .report import OutputFile
    from .spice.export import export_netlist, subckt_text

    def export(scene, source):
        if scene.drive_circuit() is not None and not args.subckt:
            # the drive circuit with the actuator as one deck; its controllers replayed from dynsim's run
            from .simulation import Simulation
            from .spice.coupled import coupled_deck

            sim = Simulation(scene)
            run = sim.run()
            text = coupled_deck(sim.system, scene.analysis.t_end_s, switch_log=run.solution.switch_log)
        else:
            text = subckt_text(planned_system(scene)) if args.subckt else export_netlist(scene)
        return text if text.endswith("\n") else text + "\n"

    if args.output == "-":
        status, _, text = _guarded(args, export, f"cannot export {args.scene}")
        if not status:
            sys.stdout.write(text)
        return status

    def export_to_file(scene, source):
        with OutputFile(args.output, "--output") as tmp:  # the path is checked before the export
            tmp.write_text(export(scene, source))

    status, _, _ = _guarded(args, export_to_file, f"cannot export {args.scene}")
    if not status:
        print(f"dynsim: wrote {args.output}")
    return status


def _cmd_plan(args) -> int:
    import json
    import warnings

    from .fidelity import FidelityWarning
    from .plan import compare_fidelity, make_plan, with_fidelity

    def action(scene, source):
        with warnings.catch_warnings(record=True) as caught:  # printed below, not as Python warnings
            warnings.simplefilter("always", FidelityWarning)
            plan = make_plan(with_fidelity(scene, "auto") if args.auto else scene)
        out = plan.as_dict()
        out["warnings"] = [str(w.message) for w in caught if issubclass(w.category, FidelityWarning)]
        if args.compare:
            cmp = compare_fidelity(scene)
            cmp.pop("plan")
            out["compare"] = cmp
        return out

    status, scene, out = _guarded(args, action, f"cannot plan {args.scene}")
    if status:
        return status
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(f"dynsim: plan of {scene.name} (analysis.fidelity = {out['fidelity']})")
    for d in out["decisions"]:
        err = f"  [error {d['error']:.2g} of {d['error_of']}]" if d["error"] is not None else ""
        print(f"  {d['what']:22s} {d['choice']:28s} {d['reason']}{err}")
    for w in out["warnings"]:
        print(f"  warning: {w}")
    if "compare" in out:
        c = out["compare"]
        print(f"  measured: scene {c['wall_time_scene_s']:.4f} s ({c['steps_scene']} steps), plan "
              f"{c['wall_time_auto_s']:.4f} s ({c['steps_auto']} steps): {c['speed_up']:.1f}x (medians of "
              f"{c['repeats']} interleaved runs)")
        print(f"  errors against the scene at rtol {c['reference_rtol']:g}, {c['reference_segments']} segments: "
              f"stretch (of its swing) scene "
              f"{c['stretch_error_scene']:.2g}, plan {c['stretch_error_auto']:.2g} "
              f"(stated {c['stated_stretch_error']:.2g}); "
              f"current (of its peak) scene {c['current_error_scene']:.2g}, plan {c['current_error_auto']:.2g} "
              f"(stated {c['stated_current_error']:.2g})")
    return 0


def _cmd_crosscheck(args) -> int:
    from .jobs import run_crosscheck

    def log(line: str) -> None:
        print(f"dynsim: {line}", file=sys.stderr, flush=True)

    status, scene, summary = _guarded(
        args, lambda sc, src: run_crosscheck(sc, args.out, args.timeout, src, args.argv, log), "crosscheck failed")
    if status:
        return status
    s = summary["crosscheck"]
    print(f"dynsim: {scene.name} crosscheck -> {args.out}/summary.json")
    print(f"  max deviation: stretch {s['max_rel_dev_stretch']:.2e} of its swing, current "
          f"{s['max_rel_dev_current']:.2e} of its peak; wall time dynsim {s['dynsim_wall_time_s']:.3f} s, "
          f"ngspice {s['ngspice_wall_time_s']:.3f} s")
    return 0


def _cmd_run(args) -> int:
    from .jobs import run_scene

    status, scene, summary = _guarded(args, lambda sc, src: run_scene(sc, args.out, src, args.argv), "run failed")
    if status:
        return status
    print(f"dynsim: {scene.name} ({scene.analysis.kind}) -> {args.out}/summary.json")
    for key in ("emi", "snap", "events"):
        if key in summary:
            print(f"  {key}: {summary[key]}")
    if "energy" in summary:
        print(f"  energy ledger relative residual: {summary['energy']['relative_residual']:.2e}")
    if "solver" in summary:
        sv = summary["solver"]
        steps = f"{sv['steps']} steps" if sv.get("steps") is not None else f"{sv['step_attempts']} step attempts"
        print(f"  solver: {steps}, {sv['residual_evaluations']} residuals, "
              f"{sv['jacobian_evaluations']} Jacobians, {sv['wall_time_s']:.3f} s")
    return 0


def _dask_client(args):
    """The Dask client of ``--executor dask --scheduler ADDRESS`` (ArgumentError naming the option)."""
    if not args.scheduler:
        raise ArgumentError("--scheduler", None, "the address of a Dask scheduler (tcp://host:8786) with --executor dask")
    try:
        from dask.distributed import Client
    except ImportError:
        raise ArgumentError("--executor", "dask", "an installed executor",
                            "Dask is an optional extra: pip install 'dynsim[sweep]'") from None
    try:
        return Client(args.scheduler, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ArgumentError("--scheduler", args.scheduler, "the address of a running Dask scheduler", str(exc)) from None


def _cmd_sweep(args) -> int:
    from .sweep import parse_set, points, sweep

    def action(scene, source):
        grid = {}
        for text in args.axes:
            axis = parse_set(text)
            if axis.key in grid:
                raise ArgumentError("--set", text, "each key once", f"{axis.key} is already an axis")
            grid[axis.key] = axis
        if args.executor != "dask" and args.scheduler:
            raise ArgumentError("--scheduler", args.scheduler, "only with --executor dask")
        if args.executor == "dask" and args.workers:
            raise ArgumentError("--workers", args.workers, "only with --executor local (a Dask cluster has its own)")
        points(scene, grid, zip=args.zip)  # every point valid before a cluster is contacted
        client = _dask_client(args) if args.executor == "dask" else None
        try:
            return sweep(scene, grid, client, args.out, zip=args.zip, workers=args.workers, plots=args.plots,
                         progress=False if args.no_progress else None, retry_failed=args.retry_failed,
                         source=source, command=args.argv)
        finally:
            if client is not None:
                client.close()

    try:
        status, scene, result = _guarded(args, action, "sweep failed")
    except (KeyboardInterrupt, Terminated) as exc:
        name = "SIGINT" if isinstance(exc, KeyboardInterrupt) else "SIGTERM"
        print(f"dynsim: sweep interrupted ({name}); the finished points are in {args.out}/points: the same "
              "command resumes the sweep", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 143
    if status:
        return status
    n, failed = len(result.points), result.failed
    print(f"dynsim: {scene.name} sweep ({scene.analysis.kind}): {n} points, {result.ran} run, "
          f"{n - result.ran} reused, {len(failed)} failed -> {args.out}/sweep.csv")
    for p in failed:
        print(f"  point {p.point.index} ({p.point.hash}) failed: {p.error['type']}: {p.error['message']}",
              file=sys.stderr)
    lost = [p for p in failed if p.error.get("transient")]
    if lost:  # the executor failed them, not their analysis: nothing is recorded, a new run retries them
        print(f"dynsim: {len(lost)} points could not be run (the executor failed); the same command runs them",
              file=sys.stderr)
        return 1
    return 0


class Terminated(BaseException):
    """SIGTERM, raised as an exception so that temporary files and directories are removed on the way out.

    A BaseException, as KeyboardInterrupt is: library code that catches ``Exception`` does not swallow it."""


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the CLI runs, SIGTERM raises :class:`Terminated` (the previous handler is restored after)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _use_agg() -> None:
    """The CLI writes PNG files: Agg is its choice of backend, never the library's. Without importing
    matplotlib (a run without plots need not pay for it) unless it is already imported."""
    if "matplotlib" in sys.modules:
        sys.modules["matplotlib"].use("Agg")
    else:
        os.environ["MPLBACKEND"] = "Agg"


def main(argv: list[str] | None = None) -> int:
    """The ``dynsim`` command with ``argv`` (default: the process's command line); the exit status."""
    if argv is not None:
        return _main(list(argv))
    status = _main(sys.argv[1:])
    # the process's own command line: it exits next. Its objects need no final garbage collection (with
    # numba's compiled code loaded, that collection is 0.07-0.09 s of a 0.5 s command; issue 12 item 5).
    # Outputs are committed by now and atexit handlers still run; called with argv (tests, scripts), the
    # interpreter's state is left alone.
    gc.freeze()
    return status


def _main(argv: list[str]) -> int:
    _use_agg()
    args = _parser().parse_args(argv)
    args.argv = argv
    with _sigterm_raises():
        try:
            if args.command == "scenes":
                return _cmd_scenes()
            if args.command == "keys":
                return _cmd_keys(args.section, args.markdown)
            if args.command == "netlist":
                return _cmd_netlist(args)
            if args.command == "crosscheck":
                return _cmd_crosscheck(args)
            if args.command == "plan":
                return _cmd_plan(args)
            if args.command == "sweep":
                return _cmd_sweep(args)
            return _cmd_run(args)
        except KeyboardInterrupt:
            print("dynsim: interrupted (SIGINT); outputs are as they were before the run", file=sys.stderr)
            return 130
        except Terminated:
            print("dynsim: terminated (SIGTERM); outputs are as they were before the run", file=sys.stderr)
            return 143


if __name__ == "__main__":
    sys.exit(main())
