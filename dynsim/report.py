"""Writing results: CSV with units in the column names, summary.json, and where the files go.

Output is atomic (docs/cli.md, "Output"): a run writes every file into a hidden directory beside its target
(``.NAME.dynsim-tmp-XXXXXXXX``, on the same filesystem) and moves it into place only when every file is
complete; a failure, an exception or an interrupt removes it, so the target holds the previous run's files
or nothing, never a truncated file. A target that exists must be empty or the output of an earlier dynsim
run (a ``summary.json`` listing every other entry), which is then replaced as a whole: dynsim never deletes
files it did not write. :class:`OutputFile` does the same for a single file (``dynsim netlist -o``).
"""

from __future__ import annotations

import json
import math
import os
import secrets
import shutil
import signal
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from .errors import DynsimError, SolverError


class ArgumentError(DynsimError, ValueError):
    """An argument (a command-line option, an output path) is unusable: names it, its value and what is valid."""

    def __init__(self, argument: str, value: object, valid: str, detail: str = ""):
        self.argument, self.value, self.valid = argument, value, valid
        msg = f"argument {argument} = {value!r} is invalid: {valid}"
        super().__init__(msg + (f" ({detail})" if detail else ""))


class OutputError(DynsimError):
    """An operating-system error while a run wrote its output (for example a full disk); nothing was moved
    into place."""


def write_csv(path: Path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equal-length columns; names carry their units (e.g. ``voltage_V``, ``time_s``)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    if not np.all(np.isfinite(data)):
        bad = [n for n in names if not np.all(np.isfinite(columns[n]))]
        raise SolverError(f"non-finite values in the outputs {bad}; refusing to write them to {path.name}",
                          hint="a non-finite output is a defect, not a result: please report the scene")
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_summary(path: Path, summary: Mapping[str, Any]) -> Path:
    """Write ``summary.json``. JSON has no infinity: it is written as the string ``"inf"`` (``"-inf"``), which
    every number key of a scene accepts, so ``Scene.from_dict(summary["parameters"])`` rebuilds the scene;
    NaN is written as null."""
    path.write_text(json.dumps(_jsonable(summary), indent=2, sort_keys=False) + "\n")
    return path


# -- atomic output -----------------------------------------------------------------------------------------
_TMP, _OLD = ".dynsim-tmp-", ".dynsim-old-"


def _hidden_sibling(target: Path, tag: str) -> Path:
    return target.parent / f".{target.name}{tag}{secrets.token_hex(4)}"


def _target(argument: str, given: Any, what: str) -> Path:
    text = "" if given is None else str(given)
    if not text.strip():
        raise ArgumentError(argument, text, f"a {what} path (it is empty)")
    target = Path(text).expanduser().resolve()
    if target == target.parent:
        raise ArgumentError(argument, text, f"a {what} path below the root directory")
    return target


def _make_parents(argument: str, given: Any, target: Path) -> list[Path]:
    """Create the missing parents of ``target``; return those created (deepest last)."""
    missing = []
    p = target.parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        raise ArgumentError(argument, str(given), "a path that can be created", f"{p} is a file, not a directory")
    created = []
    try:
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
    except OSError as exc:
        _remove_dirs(created)
        raise ArgumentError(argument, str(given), "a path that can be created",
                            f"cannot create {exc.filename or d}: {exc.strerror or exc}") from None
    return created


def _remove_dirs(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            pass


def earlier_output_foreign_entries(directory: Path) -> list[str]:
    """Entries of an existing directory that no dynsim ``summary.json`` in it lists (empty: safe to replace)."""
    entries = sorted(os.listdir(directory))
    if not entries:
        return []
    try:
        summary = json.loads((directory / "summary.json").read_text())
        listed = {"summary.json", *summary["files"]} if "parameters" in summary else set()
    except (OSError, ValueError, TypeError, KeyError):
        listed = set()
    return [e for e in entries if e not in listed]


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the output is moved into place (they are delivered right after)."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if can:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class OutputDir:
    """The output directory of one run, written atomically (module docstring)::

        with OutputDir(out) as work:      # checks ``out`` and creates the hidden work directory: before solving
            write files into work
        # here ``out`` holds exactly the new files; on an exception it is as it was and ``work`` is gone

    Raises :class:`ArgumentError` (``argument`` names the option in messages) if ``out`` is empty, an existing
    file, a directory holding files dynsim did not write, or cannot be created or written.
    """

    def __init__(self, out: str | Path, argument: str = "--out"):
        self.argument, self.given = argument, str(out)
        self.target = _target(argument, out, "directory")
        if self.target.exists() and not self.target.is_dir():
            raise ArgumentError(argument, self.given, "a directory: new, empty or an earlier dynsim output",
                                "it is an existing file")
        if self.target.is_dir():
            foreign = earlier_output_foreign_entries(self.target)
            if foreign:
                shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
                raise ArgumentError(argument, self.given, "a new or empty directory, or an earlier dynsim output "
                                    "(whose summary.json lists every other entry)",
                                    f"it holds {shown}, which dynsim did not write; choose another directory")
        self._created = _make_parents(argument, out, self.target)
        self.work = self._make_work()

    def _make_work(self) -> Path:
        for _ in range(8):
            work = _hidden_sibling(self.target, _TMP)
            try:
                work.mkdir()  # mode 0777 less the umask, as a plain mkdir would give the target
                return work
            except FileExistsError:
                continue
            except OSError as exc:
                _remove_dirs(self._created)
                raise ArgumentError(self.argument, self.given, "a directory that can be created and written",
                                    f"cannot write in {self.target.parent}: {exc.strerror or exc}") from None
        raise ArgumentError(self.argument, self.given, "a directory that can be created", "no free temporary name")

    def __enter__(self) -> Path:
        return self.work

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.discard()
            if isinstance(exc, OSError):  # a full disk, a file system gone read-only, ...
                where = f" ({exc.filename})" if exc.filename else ""
                raise OutputError(f"{exc.strerror or exc}{where}; nothing was written to {self.given}") from exc
            return
        try:
            self.commit()
        except OSError as err:
            self.discard()
            raise OutputError(f"moving the output into {self.given} failed: {err.strerror or err}; "
                              "nothing was written") from err

    def commit(self) -> None:
        """Move the work directory into place, replacing an earlier output as a whole."""
        with _signals_deferred():
            for p in self.work.rglob("*"):
                if p.is_file():
                    _fsync(p)
            _fsync(self.work)
            old = None
            if self.target.exists():
                old = _hidden_sibling(self.target, _OLD)
                os.rename(self.target, old)
            try:
                os.rename(self.work, self.target)
            except OSError:
                if old is not None:
                    os.rename(old, self.target)
                raise
            _fsync(self.target.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self._created = []

    def discard(self) -> None:
        """Remove the work directory and any parents this output created."""
        shutil.rmtree(self.work, ignore_errors=True)
        _remove_dirs(self._created)
        self._created = []


class OutputFile:
    """One output file written atomically: a hidden temporary file beside it, renamed over it on success::

        with OutputFile(path) as tmp:     # checks ``path`` first
            tmp.write_text(text)
    """

    def __init__(self, path: str | Path, argument: str = "--output"):
        self.argument, self.given = argument, str(path)
        self.target = _target(argument, path, "file")
        if self.target.is_dir():
            raise ArgumentError(argument, self.given, "a file path", "it is an existing directory")
        self._created = _make_parents(argument, path, self.target)
        self.work = _hidden_sibling(self.target, _TMP)
        try:
            os.close(os.open(self.work, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except OSError as exc:
            _remove_dirs(self._created)
            raise ArgumentError(argument, self.given, "a file that can be created and written",
                                f"cannot write in {self.target.parent}: {exc.strerror or exc}") from None

    def __enter__(self) -> Path:
        return self.work

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                with _signals_deferred():
                    _fsync(self.work)
                    os.replace(self.work, self.target)
                return
            except OSError as err:
                exc = err
        self.work.unlink(missing_ok=True)
        _remove_dirs(self._created)
        if isinstance(exc, OSError):
            raise OutputError(f"writing {self.given} failed: {exc.strerror or exc}; nothing was written") from exc
