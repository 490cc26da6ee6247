"""Command line: ``dynsim run``, ``dynsim netlist``, ``dynsim crosscheck``, ``dynsim scenes``, ``dynsim keys``.

Exit status: 0 success, 2 bad scene or bad arguments (nothing is written), 1 a run that failed (for example a
solver failure, whose message names the time, the state and a hint).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import builtin
from .errors import DynsimError, SceneError
from .params import describe_fields
from .scene import SECTIONS, Branch


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dynsim",
        description="Circuit-level dynamic simulator for dielectric elastomer actuators. A scene (TOML) states "
                    "the device, materials, electrodes, drive, load and the analysis; see docs/scenes.md.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the analysis a scene asks for and write its data, plots and summary.json",
                       description="Run SCENE (a TOML file, or the name of a built-in scene from 'dynsim scenes'). "
                                   "Writes DIR/summary.json (scalar results and the resolved parameters), CSV files "
                                   "with units in the column names, and PNG plots. A bad scene exits with status 2 "
                                   "and writes nothing.")
    r.add_argument("scene", help="scene TOML file or built-in scene name")
    r.add_argument("--out", "-o", required=True, type=Path, help="output directory (created if missing)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    nl = sub.add_parser("netlist", help="export a scene as an ngspice netlist (complete deck or the .subckt)",
                        description="Write SCENE as an ngspice netlist of the same model: a complete deck that runs "
                                    "the scene's drive (.tran from rest), or with --subckt only the actuator's "
                                    ".subckt (pins: tab ret lam force) for your own circuits. See docs/spice.md.")
    nl.add_argument("scene", help="scene TOML file or built-in scene name")
    nl.add_argument("-o", "--output", required=True, type=Path, help="netlist file to write (.cir)")
    nl.add_argument("--subckt", action="store_true", help="write only the .subckt block")
    cc = sub.add_parser("crosscheck", help="run IDA and ngspice on the same scene and compare them",
                        description="Run SCENE (a transient) through dynsim's IDA core and through ngspice on the "
                                    "exported deck; write both traces (crosscheck.csv), deviation plots and "
                                    "summary.json key 'crosscheck' (max_rel_dev_stretch, max_rel_dev_current, wall "
                                    "times, ngspice settings).")
    cc.add_argument("scene", help="scene TOML file or built-in scene name")
    cc.add_argument("--out", "-o", required=True, type=Path, help="output directory")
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


def _load(args):
    try:
        scene = builtin.load(args.scene)
        if getattr(args, "no_plots", False):
            scene.outputs.plots = False
        return scene
    except SceneError as exc:
        print(f"dynsim: bad scene {args.scene}: {exc}", file=sys.stderr)
        return None


def _guarded(args, action, failure: str):
    """Load the scene and run ``action(scene)``: exit 2 on a bad scene (nothing written), 1 on a failed run."""
    scene = _load(args)
    if scene is None:
        return 2, None, None
    try:
        return 0, scene, action(scene)
    except SceneError as exc:
        print(f"dynsim: bad scene {args.scene}: {exc}", file=sys.stderr)
        return 2, scene, None
    except DynsimError as exc:
        print(f"dynsim: {failure}: {exc}", file=sys.stderr)
        return 1, scene, None


def _cmd_netlist(args) -> int:
    from .plan import planned_system
    from .spice.export import export_netlist, subckt_text

    def export(scene):
        return subckt_text(planned_system(scene)) if args.subckt else export_netlist(scene)

    status, _, text = _guarded(args, export, f"cannot export {args.scene}")
    if status:
        return status
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text if text.endswith("\n") else text + "\n")
    print(f"dynsim: wrote {args.output}")
    return 0


def _cmd_crosscheck(args) -> int:
    from .jobs import run_crosscheck

    status, scene, summary = _guarded(args, lambda sc: run_crosscheck(sc, args.out), "crosscheck failed")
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

    status, scene, summary = _guarded(args, lambda sc: run_scene(sc, args.out), "run failed")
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


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")  # the CLI writes PNG files: its choice of backend, never the library's
    args = _parser().parse_args(argv)
    if args.command == "scenes":
        return _cmd_scenes()
    if args.command == "keys":
        return _cmd_keys(args.section, args.markdown)
    if args.command == "netlist":
        return _cmd_netlist(args)
    if args.command == "crosscheck":
        return _cmd_crosscheck(args)
    return _cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
