"""Tally the outcomes of random valid scenes (the generator of test_properties.py), for the issue notes.

    cd tests && ../.venv/bin/python fuzz_report.py --scenes 200 --seed 1

Each scene ends in one of: ``ran, ledger closed`` (relative residual below 100 x rtol), ``ran at max_order 1
(warned), ledger at backward Euler's error`` (docs/ledger.md, "BDF order 1"), ``ran, ledger open (max_order k)``
(a defect at orders 2-5),
``stopped by <event>``, ``refused: SceneError``, ``failed: SolverError``, or ``other exception`` (a defect).
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's dynsim, not an installed one

from hypothesis import HealthCheck, given, seed, settings

from dynsim.errors import DynsimError, SceneError, SolverError
from dynsim.scene import Scene
from test_properties import _run, transient_scenes


def outcome(data: dict) -> str:
    try:
        scene = Scene.from_dict(data)
        r, outs, ledger = _run(scene)
    except SceneError:
        return "refused: SceneError"
    except SolverError:
        return "failed: SolverError"
    except DynsimError as exc:
        return f"refused: {type(exc).__name__}"
    except Exception as exc:  # a defect: every failure must be a DynsimError
        return f"other exception: {type(exc).__name__}: {str(exc)[:80]}"
    stops = [e.name for e in r.events if e.action == "stop"]
    if stops:
        return f"stopped by {stops[0]}"
    ok = ledger["relative_residual"] < max(100 * scene.analysis.rtol, 1e-6)
    # at BDF order 1 the ledger shows backward Euler's own error, as the states do (docs/ledger.md)
    if ok:
        return "ran, ledger closed"
    if scene.analysis.max_order == 1:
        return "ran at max_order 1 (warned), ledger at backward Euler's error"
    return f"ran, ledger open (max_order {scene.analysis.max_order})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    tally: collections.Counter = collections.Counter()
    examples: dict = {}
    t0 = time.perf_counter()

    @settings(max_examples=args.scenes, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck), phases=["generate"])
    @seed(args.seed)
    @given(transient_scenes())
    def draw(data):
        try:
            o = outcome(data)
        except Exception:  # noqa: BLE001 - the tally must finish
            o = "other exception: " + traceback.format_exc(limit=1).splitlines()[-1]
        tally[o] += 1
        examples.setdefault(o, data)

    draw()
    print(f"{sum(tally.values())} scenes in {time.perf_counter() - t0:.0f} s")
    for k, v in tally.most_common():
        print(f"{v:5d}  {k}")


if __name__ == "__main__":
    main()
