"""Parameter sweeps: one scene, many points, any executor, each point stored under a hash of its parameters.

A sweep varies keys of a base scene along **axes** (``drive.frequency_Hz = 1, 2, 5``; ``lin:a:b:n``;
``log:a:b:n``), as the product of the axes (default) or zipped, or as an explicit list of overrides. Each
point is one independent run of the scene's analysis through the job the CLI runs
(:func:`dynsim.jobs.run_scene`); its summary is what a point returns. Every point's scene is built and
validated before anything runs, so a bad point is an error naming the point and the key.

Results (``out=DIR``): ``DIR/points/<hash>/`` holds a point's ``summary.json`` and the job's files, written
atomically (:class:`dynsim.report.OutputDir`) as each point finishes; ``<hash>`` is the first 16 hex digits
of the SHA-256 of the canonical JSON of the point's resolved scene (:meth:`dynsim.scene.Scene.to_dict`, and
its seed), so an interrupted sweep resumes where it stopped and a repeated one reuses what is there. A point
whose analysis raises is recorded in ``DIR/points/<hash>/error.json`` (type, message) and does not stop the
sweep. ``DIR/sweep.csv`` (and ``sweep.parquet`` when pyarrow is installed) is the tidy table of every point:
axis values, status and the numeric leaves of its summary under dotted names. docs/sweeps.md has the details.

Executors: any :class:`concurrent.futures.Executor`, a ``dask.distributed.Client``, or by default a local
process pool (:func:`local_pool`) whose workers import dynsim and load its compiled kernels once and run many
points; one worker runs the points in this process. The solver holds the GIL, so processes, not threads.
Workers run a point in a private temporary directory and send back its files; only this process writes
``DIR``, so a cluster's workers need no shared file system.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import tomllib
import traceback
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from . import report
from .errors import SceneError
from .params import unknown_key_error
from .report import ArgumentError
from .scene import SECTIONS, Scene, check_analysis_reads

SEED = "seed"
"""The Monte Carlo axis: plain whole numbers a point receives and records (in its hash, ``summary.json`` key
``sweep.seed`` and the table). A scene with soft breakdown (``breakdown.enabled``) draws its weak spots from
it (``breakdown.seed``): a seed axis is a Monte Carlo over devices; other scenes have no random parts, and a
seed axis only repeats their points."""

_zip = zip  # the builtin: the functions below take a ``zip`` flag
_HASH_DIGITS = 16
_TABLE_FILES = ("sweep.csv", "sweep.parquet", "sweep.json")


# -- axes -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One swept key and its values.

    Attributes
    ----------
    key : str
        A dotted scene key (``"drive.frequency_Hz"``) or ``"seed"``.
    values : tuple
        The values, in order (numbers in the key's unit).
    spacing : str
        How they were given: ``"list"``, ``"lin"`` or ``"log"`` (plots draw a log axis for ``"log"``).
    """

    key: str
    values: tuple
    spacing: str = "list"


def _scalar(text: str) -> Any:
    """A value as TOML reads it (``5`` int, ``5.0``/``1e3``/``inf`` float, ``true``, ``"a"``), else the text."""
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_values(key: str, text: str, argument: str = "--set") -> Axis:
    """The axis of ``key`` from its values as text: a list ``1,2,5``, ``lin:a:b:n`` (n evenly spaced values
    from a to b) or ``log:a:b:n`` (n values evenly spaced in log from a to b, both > 0).

    Raises :class:`dynsim.report.ArgumentError` naming ``argument`` and the key for a malformed range."""
    text = str(text).strip()
    where = f"{argument} {key}"
    head = text.split(":", 1)[0].strip().lower()
    if head in ("lin", "log"):
        parts = text.split(":")
        valid = f"{head}:START:STOP:COUNT with numbers START, STOP and a whole COUNT >= 1" + (
            ", START > 0 and STOP > 0" if head == "log" else "")
        if len(parts) != 4:
            raise ArgumentError(where, text, valid)
        try:
            a, b = float(parts[1]), float(parts[2])
            n = int(parts[3])
        except ValueError:
            raise ArgumentError(where, text, valid) from None
        if n < 1 or not (math.isfinite(a) and math.isfinite(b)) or (head == "log" and (a <= 0 or b <= 0)):
            raise ArgumentError(where, text, valid)
        v = np.linspace(a, b, n) if head == "lin" else np.geomspace(a, b, n)
        values = [a] if n == 1 else [a, *(float(x) for x in v[1:-1]), b]  # the ends exactly as given
        return Axis(key, tuple(values), head)
    values = tuple(_scalar(t) for t in text.split(",")) if text else ()
    if not values or any(v == "" for v in values):
        raise ArgumentError(where, text, "a comma-separated list of values, lin:START:STOP:COUNT or "
                                         "log:START:STOP:COUNT")
    return Axis(key, values, "list")


def parse_set(text: str) -> Axis:
    """An axis from the CLI's ``--set KEY=VALUES`` (:func:`parse_values`)."""
    key, sep, values = str(text).partition("=")
    if not sep or not key.strip():
        raise ArgumentError("--set", text, "KEY=VALUES, e.g. drive.frequency_Hz=1,2,5 or "
                                           "device.layer_thickness_m=log:1e-5:1e-4:4")
    return parse_values(key.strip(), values, "--set")


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def as_axis(key: str, values: Any) -> Axis:
    """An :class:`Axis` from an Axis, a text (:func:`parse_values`) or an iterable of values."""
    if isinstance(values, Axis):
        return values if values.key == key else dataclasses.replace(values, key=key)
    if isinstance(values, str):
        return parse_values(key, values, "grid")
    if isinstance(values, Iterable):
        vals = tuple(_plain(v) for v in values)
        if not vals:
            raise ArgumentError(f"grid {key}", [], "at least one value")
        return Axis(key, vals)
    return Axis(key, (_plain(values),))


def _check_key(key: str) -> tuple[str, str]:
    """(section, field) of a dotted scene key, or a SceneError naming it with the closest keys."""
    section, dot, name = key.partition(".")
    if section not in SECTIONS:
        raise unknown_key_error("", section if dot else key, [*SECTIONS, SEED])
    known = [f.name for f in dataclasses.fields(SECTIONS[section]) if not f.name.startswith("_")]
    if section == "driver" and dot and name:  # a preset's parameter: checked when the point's scene is built
        return section, name
    if not dot or name not in known:
        raise unknown_key_error(section, name, known)
    return section, name


def _check_seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SceneError(SEED, value, "a whole number >= 0 (a Monte Carlo seed)")
    return value


# -- points ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Point:
    """One point of a sweep: its axis values, its validated scene, its seed and its hash."""

    index: int
    values: dict
    scene: Scene
    seed: int | None
    hash: str


class SweepPointError(SceneError):
    """A point of a sweep whose scene is invalid: names the point, its values and the key."""

    def __init__(self, index: int, values: Mapping[str, Any], cause: SceneError):
        self.key, self.value, self.valid, self.point, self.values = cause.key, cause.value, cause.valid, index, dict(values)
        Exception.__init__(self, f"sweep point {index} ({_describe(values)}): {cause}")


def _describe(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items())


def point_hash(scene: Scene, seed: int | None = None) -> str:
    """The first 16 hex digits of the SHA-256 of the canonical JSON (sorted keys, no spaces, ``"inf"`` for
    infinity) of ``scene.to_dict()``, with ``seed`` when it is given."""
    data: dict[str, Any] = {"scene": scene.to_dict()}
    if seed is not None:
        data["seed"] = seed
    text = json.dumps(report._jsonable(data), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:_HASH_DIGITS]


def grid_axes(grid: Mapping[str, Any] | Sequence[Mapping[str, Any]], zip: bool = False
              ) -> tuple[list[Axis], list[dict]]:
    """The axes and the per-point values of a grid: a mapping ``{key: values}`` (product of its axes, or
    zipped with ``zip``) or a sequence of overrides ``[{key: value, ...}, ...]`` (one point each)."""
    if isinstance(grid, Mapping):
        axes = [as_axis(k, v) for k, v in grid.items()]
        if not axes:
            raise ArgumentError("grid", {}, "at least one axis")
        if zip:
            lengths = {a.key: len(a.values) for a in axes}
            if len(set(lengths.values())) > 1:
                raise ArgumentError("--zip", ", ".join(f"{k} ({n} values)" for k, n in lengths.items()),
                                    "zipped axes of equal length", "give each zipped axis the same number of values")
            rows = [{a.key: a.values[i] for a in axes} for i in range(len(axes[0].values))]
        else:
            keys = [a.key for a in axes]
            rows = [dict(_zip(keys, combo)) for combo in itertools.product(*(a.values for a in axes))]
        return axes, rows
    rows = []
    for i, over in enumerate(grid):
        if not isinstance(over, Mapping):
            raise ArgumentError("grid", over, f"a mapping of scene keys to values (override {i})")
        rows.append({k: _plain(v) for k, v in over.items()})
    if not rows:
        raise ArgumentError("grid", [], "at least one override")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    return [Axis(k, tuple(r.get(k) for r in rows)) for k in keys], rows


def points(scene: Scene, grid: Mapping[str, Any] | Sequence[Mapping[str, Any]], zip: bool = False,
           plots: bool = False) -> tuple[list[Axis], list[Point]]:
    """Every point of a sweep, each scene built and validated (scene keys, and the keys its analysis reads).

    ``plots`` sets ``outputs.plots`` of every point (unless an axis sets it): a sweep writes no PNGs by
    default. Raises SceneError for an unknown key and :class:`SweepPointError` for an invalid point."""
    axes, rows = grid_axes(grid, zip)
    for a in axes:
        if a.key != SEED:
            _check_key(a.key)
    out = []
    for i, row in enumerate(rows):
        changes: dict[str, dict[str, Any]] = {"outputs": {"plots": plots}}
        seed = None
        for key, value in row.items():
            if key == SEED:
                try:
                    seed = _check_seed(value)
                except SceneError as exc:
                    raise SweepPointError(i, row, exc) from None
                continue
            section, name = _check_key(key)
            changes.setdefault(section, {})[name] = value
        if seed is not None and (changes.get("breakdown", {}).get("enabled", scene.breakdown.enabled)):
            changes.setdefault("breakdown", {})["seed"] = seed  # the device's weak spots
        try:
            s = scene.replace(**changes)
            check_analysis_reads(s)
        except SceneError as exc:
            raise SweepPointError(i, row, exc) from None
        out.append(Point(i, dict(row), s, seed, point_hash(s, seed)))
    return axes, out


# -- running one point (in a worker) --------------------------------------------------------------------------
_WARM: set[str] = set()
_WARM_LOCK = threading.Lock()


def warm(kinds: Iterable[str] = ("transient", "small_signal")) -> None:
    """Import dynsim's analyses and load their compiled kernels (numba cache) once per process: what a pool
    worker does before its first point (:func:`local_pool`). ``kinds``: the analyses to prepare."""
    from . import builtin, jobs  # noqa: F401  (the import is the point)
    from .analysis import blocking, frequency  # noqa: F401

    with _WARM_LOCK:
        todo = [k for k in kinds if k not in _WARM]
        if "transient" in todo:
            from .simulation import Simulation

            Simulation(builtin.load("vhb_sine").replace(analysis={"t_end_s": 1e-3, "output_points": 3})).run()
        if "small_signal" in todo:
            frequency.small_signal(builtin.load("vhb_small_signal").replace(analysis={"frequency_points": 2}))
        _WARM.update(todo)


def _kinds_needed(kinds: Iterable[str]) -> tuple[str, ...]:
    """What :func:`warm` prepares for these analysis kinds (the frequency analyses integrate transients)."""
    need = set()
    for k in kinds:
        if k in ("transient", "large_signal", "blocking"):
            need.add("transient")
        if k in ("small_signal", "large_signal", "blocking"):
            need.add("small_signal")
    return tuple(sorted(need))


def _error(exc: BaseException) -> dict[str, Any]:
    from .errors import DynsimError

    err = {"type": type(exc).__name__, "message": str(exc)}
    if not isinstance(exc, DynsimError):  # not a documented failure: a defect, keep where it happened
        err["traceback"] = "".join(traceback.format_exception(exc))
    return err


def run_point(scene: Scene, source: dict | None = None, command: list[str] | None = None) -> dict[str, Any]:
    """Run one point's analysis: the job ``dynsim run`` runs (:data:`dynsim.jobs.JOBS`), its files and
    ``summary.json`` written into a private temporary directory and sent back.

    Returns ``{"status": "ok", "summary": dict, "files": {name: bytes}}`` (the summary as read back from
    its ``summary.json``: plain JSON data, the same whichever process ran it), or ``{"status": "failed",
    "error": {"type", "message"}}`` if the analysis raised. The point's scene was validated when the sweep
    was built (:func:`points`); the atomic write is the sweep's (only the final directory needs it)."""
    from .jobs import JOBS, _finish

    with tempfile.TemporaryDirectory(prefix="dynsim-sweep-") as tmp:
        work = Path(tmp)
        try:
            _finish(scene, work, JOBS[scene.analysis.kind](scene, work), source, command)
        except Exception as exc:  # recorded with the point, never fatal to the sweep
            return {"status": "failed", "error": _error(exc)}
        files = {p.name: p.read_bytes() for p in sorted(work.iterdir())}
    return {"status": "ok", "summary": json.loads(files.pop("summary.json")), "files": files}


# -- executors ------------------------------------------------------------------------------------------------
def _start_method() -> str:
    """``fork`` where it exists and only this thread runs (forked workers inherit the imported, warmed
    modules: no start-up cost), else ``spawn`` (each worker imports and warms once)."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return "fork" if "fork" in methods and threading.active_count() == 1 else "spawn"


def local_pool(workers: int | None = None, kinds: Iterable[str] = ("transient", "small_signal")
               ) -> "concurrent.futures.ProcessPoolExecutor":
    """A process pool for sweeps on this machine: each worker imports dynsim and loads the compiled kernels
    of ``kinds`` once (:func:`warm`), then runs many points. ``workers``: default the number of CPUs.

    With the ``fork`` start method (Linux, this process single-threaded) this process warms itself first and
    the workers inherit it; otherwise (``spawn``) each worker pays the import and cache load once (about 1 s,
    docs/sweeps.md). The caller shuts it down (``with local_pool() as pool: ...``)."""
    import concurrent.futures as cf
    import multiprocessing

    kinds = tuple(kinds)
    method = _start_method()
    if method == "fork":
        warm(kinds)
    return cf.ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                                  mp_context=multiprocessing.get_context(method), initializer=warm,
                                  initargs=(kinds,))


def _is_dask_client(executor: Any) -> bool:
    return type(executor).__module__.split(".")[0] == "distributed" and hasattr(executor, "get_executor")


@contextmanager
def _executor(executor: Any, workers: int | None, n: int, kinds: tuple[str, ...]) -> Iterator[Any]:
    """The executor to run ``n`` points on (None: in this process), shut down after if made here."""
    import concurrent.futures as cf

    if executor is None:
        w = min(workers or os.cpu_count() or 1, n)
        if w <= 1:
            yield None
            return
        pool = local_pool(w, kinds)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    elif _is_dask_client(executor):
        executor.run(warm, kinds)  # every worker, once, before the points
        yield executor.get_executor()
    elif isinstance(executor, cf.Executor):
        yield executor
    else:
        raise ArgumentError("executor", executor, "a concurrent.futures.Executor, a dask.distributed.Client or None")


def _outcomes(ex: Any, todo: list[Point], source: dict | None, command: list[str] | None
              ) -> Iterator[tuple[Point, dict]]:
    """(point, outcome of :func:`run_point`) as each point finishes. A future that raises (a worker that
    died, a cancelled task) gives a failed outcome marked ``transient``: it is not stored, so it runs again
    next time. Pending futures are cancelled when the caller stops early."""
    if ex is None:
        for p in todo:
            yield p, run_point(p.scene, source, command)
        return
    import concurrent.futures as cf

    futures = {ex.submit(run_point, p.scene, source, command): p for p in todo}
    try:
        for fut in cf.as_completed(futures):
            try:
                outcome = fut.result()
            except Exception as exc:
                outcome = {"status": "failed", "error": {**_error(exc), "transient": True}, "transient": True}
            yield futures[fut], outcome
    finally:
        for fut in futures:
            fut.cancel()


# -- results --------------------------------------------------------------------------------------------------
_NOT_RESULTS = ("parameters", "provenance", "files", "plan", "sweep", "scene", "analysis")


def scalars(summary: Mapping[str, Any]) -> dict[str, float | int | bool]:
    """The numeric leaves of a point's summary under dotted names (``frequency.bandwidth_3db_Hz``,
    ``outputs.stretch.max``; units stay in the names), lists, strings and nulls left out, ``"inf"`` read
    as infinity; not the parameters, provenance, file list or plan."""
    out: dict[str, Any] = {}

    def walk(prefix: str, x: Any) -> None:
        if isinstance(x, Mapping):
            for k, v in x.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(x, (bool, int, float)):
            out[prefix] = x
        elif x in ("inf", "-inf"):
            out[prefix] = float(x)

    for k, v in summary.items():
        if k not in _NOT_RESULTS:
            walk(k, v)
    return out


@dataclass
class PointResult:
    """What became of one point: ``status`` ``"ok"`` (``summary`` holds its summary), ``"failed"``
    (``error``: type, message; ``transient: True`` if the executor, not the analysis, failed: not stored,
    it runs again next time) or ``"pending"`` (not run: the sweep was interrupted); ``reused``: found in
    the output directory from an earlier run; ``path``: its directory there."""

    point: Point
    status: str
    summary: dict | None = None
    error: dict | None = None
    reused: bool = False
    path: Path | None = None

    def scalars(self) -> dict[str, Any]:
        return scalars(self.summary) if self.summary else {}


@dataclass
class SweepResult:
    """Every point of a sweep, in point order, and the axes; ``out``: its directory (or None)."""

    axes: list[Axis]
    points: list[PointResult]
    zip: bool = False
    out: Path | None = None
    ran: int = 0

    @property
    def failed(self) -> list[PointResult]:
        return [p for p in self.points if p.status == "failed"]

    def axis(self, key: str) -> Axis:
        for a in self.axes:
            if a.key == key:
                return a
        raise KeyError(f"{key!r} is not an axis of this sweep: {[a.key for a in self.axes]}")

    def table(self) -> dict[str, list]:
        """The tidy table (``sweep.csv``): ``point``, ``hash``, the axes, ``status``, ``error`` and every
        summary scalar (:func:`scalars`; None where a point has none)."""
        cols: dict[str, list] = {"point": [p.point.index for p in self.points],
                                 "hash": [p.point.hash for p in self.points]}
        for a in self.axes:
            cols[a.key] = [p.point.values.get(a.key) for p in self.points]
        cols["status"] = [p.status for p in self.points]
        cols["error"] = [f"{p.error['type']}: {p.error['message']}" if p.error else None for p in self.points]
        rows = [p.scalars() for p in self.points]
        for name in dict.fromkeys(k for r in rows for k in r):
            cols[name] = [r.get(name) for r in rows]
        return cols

    def column(self, name: str) -> np.ndarray:
        """An axis or a summary scalar over the points as floats (NaN where a point has no value)."""
        values = self.table().get(name)
        if values is None:
            raise KeyError(f"{name!r} is neither an axis nor a summary scalar of this sweep; scalars: "
                           f"{sorted(set(self.table()) - {'point', 'hash', 'status', 'error'})}")
        return np.array([math.nan if v is None else float(v) for v in values])

    def to_pandas(self):
        """The table as a pandas DataFrame (pandas must be installed)."""
        import pandas as pd

        return pd.DataFrame(self.table())


def _cell(v: Any) -> Any:
    """A table cell: a list or table value (an axis of ``elastomer.branches``) as its JSON text."""
    return json.dumps(report._jsonable(v), sort_keys=True) if isinstance(v, (list, tuple, dict)) else v


def _csv_text(table: Mapping[str, list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table)
    for row in zip(*table.values()):
        w.writerow("" if v is None else repr(v) if isinstance(v, float) else _cell(v) for v in row)
    return buf.getvalue()


def _arrow_column(values: list):
    """A Parquet column: the values' own type, else (a column mixing numbers and texts) their texts."""
    import pyarrow as pa

    cells = [_cell(v) for v in values]
    try:
        return pa.array(cells)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else str(v) for v in cells], type=pa.string())


class _Store:
    """The sweep's output directory (module docstring). Checked when made, created at the first write."""

    def __init__(self, out: str | Path):
        self.given = str(out)
        self.root = report._target("--out", out, "directory")
        if self.root.exists() and not self.root.is_dir():
            raise ArgumentError("--out", self.given, "a directory: new, empty or an earlier sweep's", "it is a file")
        if self.root.is_dir():
            foreign = [e for e in sorted(os.listdir(self.root))
                       if e not in ("points", *_TABLE_FILES) and not (e.startswith(".") and ".dynsim-" in e)]
            if foreign:
                raise ArgumentError("--out", self.given, "a new or empty directory, or an earlier sweep's output",
                                    f"it holds {', '.join(foreign[:5])}, which a dynsim sweep did not write")
        self.points = self.root / "points"

    def load(self, p: Point) -> PointResult | None:
        d = self.points / p.hash
        try:
            if (d / "summary.json").is_file():
                return PointResult(p, "ok", summary=json.loads((d / "summary.json").read_text()), reused=True, path=d)
            if (d / "error.json").is_file():
                return PointResult(p, "failed", error=json.loads((d / "error.json").read_text()), reused=True, path=d)
        except (OSError, ValueError):
            return None  # unreadable: run it again
        return None

    def forget(self, p: Point) -> None:
        """Remove a recorded failure (a directory holding only ``error.json``) before it is run again."""
        d = self.points / p.hash
        if d.is_dir() and os.listdir(d) == ["error.json"]:
            shutil.rmtree(d)

    def write(self, p: Point, outcome: dict) -> PointResult:
        d = self.points / p.hash
        info = {"point": p.index, "values": p.values, "seed": p.seed, "hash": p.hash}
        # SIGINT and SIGTERM wait the few ms of the write: an interrupt between the hidden work directory's
        # creation and the ``with`` would leave it behind (measured once in ~60 interrupted points)
        with report._signals_deferred(), report.OutputDir(d, "--out") as work:
            if outcome["status"] == "ok":
                for name, data in outcome["files"].items():
                    (work / name).write_bytes(data)
                report.write_summary(work / "summary.json", {**outcome["summary"], "sweep": info})
            else:
                report.write_summary(work / "error.json", {**outcome["error"], "sweep": info,
                                                           "parameters": p.scene.to_dict()})
        return PointResult(p, outcome["status"], summary=outcome.get("summary"), error=outcome.get("error"), path=d)

    def write_table(self, result: SweepResult, base: Scene) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        table = result.table()
        with report.OutputFile(self.root / "sweep.csv", "--out") as tmp:
            tmp.write_text(_csv_text(table))
        manifest = {"scene": base.to_dict(), "zip": result.zip,
                    "axes": [{"key": a.key, "values": list(a.values), "spacing": a.spacing} for a in result.axes],
                    "points": [{"point": p.point.index, "hash": p.point.hash, "values": p.point.values,
                                "status": p.status} for p in result.points]}
        with report.OutputFile(self.root / "sweep.json", "--out") as tmp:
            report.write_summary(tmp, manifest)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return
        with report.OutputFile(self.root / "sweep.parquet", "--out") as tmp:
            pq.write_table(pa.table({k: _arrow_column(v) for k, v in table.items()}), tmp)


def _progress(enabled: bool | None, total: int, initial: int):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return nullcontext(None)
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="point", desc="dynsim sweep", file=sys.stderr,
                dynamic_ncols=True)


def sweep(scene: Scene, grid: Mapping[str, Any] | Sequence[Mapping[str, Any]], executor: Any = None,
          out: str | Path | None = None, *, zip: bool = False, workers: int | None = None, plots: bool = False,
          progress: bool | None = None, retry_failed: bool = False,
          on_point: Callable[[PointResult], None] | None = None, source: dict | None = None,
          command: list[str] | None = None) -> SweepResult:
    """Run the scene's analysis at every point of a grid.

    Parameters
    ----------
    scene : Scene
        The base scene; its ``analysis.kind`` is what every point runs.
    grid : mapping or sequence of mappings
        ``{key: values}``: dotted scene keys (``"drive.frequency_Hz"``) or ``"seed"``, each with a list of
        values (in the key's unit), a text ``"1,2,5"``, ``"lin:a:b:n"``, ``"log:a:b:n"``, or an
        :class:`Axis`; the product of the axes, or with ``zip`` the axes side by side. Or a list of
        overrides ``[{key: value, ...}, ...]``, one point each.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the points run. Default: :func:`local_pool` with ``workers`` processes (default: the CPUs),
        or this process when ``workers = 1`` or one point is left to run.
    out : path, optional
        The sweep's directory (module docstring): points already in it are reused, not run.
    zip : bool
        Zip the axes of a mapping instead of taking their product (equal lengths).
    plots : bool
        Write each point's PNG plots (``outputs.plots``; default off: a sweep's plots are of the table).
    progress : bool, optional
        A progress bar with the time left on stderr (tqdm); default: when stderr is a terminal.
    retry_failed : bool
        Run again points recorded as failed in ``out`` (default: reuse the failure, the runs are
        deterministic).
    on_point : callable, optional
        Called with each :class:`PointResult` as it is stored (in this process). If it raises, the sweep
        stops: points not finished are cancelled, those stored stay.
    source, command : optional
        Recorded in each point's ``summary.json`` key ``provenance`` (:func:`dynsim.provenance.provenance`).

    Returns
    -------
    SweepResult
        Every point in order, with its summary or error; ``ran``: how many points were run (not reused).

    Raises
    ------
    SceneError
        An unknown key (naming it) or an invalid point (:class:`SweepPointError`, naming the point and the
        key): before anything runs or is written.
    ArgumentError
        A malformed range, zipped axes of unequal lengths, an unusable ``out``.
    """
    if executor is not None and workers is not None:
        raise ArgumentError("workers", workers, "None when an executor is given (it has its own workers)")
    axes, pts = points(scene, grid, zip=zip, plots=plots)
    store = _Store(out) if out is not None else None
    done: dict[str, PointResult] = {}
    todo: list[Point] = []
    queued: set[str] = set()
    for p in pts:
        if p.hash in done or p.hash in queued:
            continue
        queued.add(p.hash)
        rec = store.load(p) if store else None
        if rec is not None and (rec.status == "ok" or not retry_failed):
            done[p.hash] = rec
        else:
            if store and rec is not None:
                store.forget(p)
            todo.append(p)
    result = SweepResult(axes, [], zip, store.root if store else None)

    def collect() -> None:
        result.points = [dataclasses.replace(done[p.hash], point=p) if p.hash in done
                         else PointResult(p, "pending") for p in pts]

    kinds = _kinds_needed({scene.analysis.kind, *(p.scene.analysis.kind for p in todo)})
    try:
        with _executor(executor, workers, len(todo), kinds) as ex, \
                _progress(progress, len(done) + len(todo), len(done)) as bar:
            for p, outcome in _outcomes(ex, todo, source, command):
                if store and not outcome.get("transient"):
                    rec = store.write(p, outcome)
                else:
                    rec = PointResult(p, outcome["status"], summary=outcome.get("summary"), error=outcome.get("error"))
                done[p.hash] = rec
                result.ran += 1
                if bar is not None:
                    bar.update(1)
                if on_point is not None:
                    on_point(rec)
    finally:
        collect()
        if store:
            store.write_table(result, scene)
    return result
