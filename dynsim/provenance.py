"""Where a run came from: software versions, the date and the scene source, recorded in ``summary.json``.

With ``provenance`` and ``parameters`` a summary reproduces its run: ``dynsim run out/x/summary.json --out y``
(docs/cli.md, "Reproducing a run").
"""

from __future__ import annotations

import datetime
import functools
import importlib.metadata
import platform
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

_PACKAGES = ("numpy", "scipy", "scikit-sundae", "numba")


def _package_version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


@functools.lru_cache(maxsize=1)
def ngspice_version() -> str | None:
    """``ngspice -v`` reduced to its version (e.g. ``"ngspice-39"``), once per process; None if absent."""
    exe = shutil.which("ngspice")
    if exe is None:
        return None
    try:
        p = subprocess.run([exe, "-v"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    m = re.search(r"ngspice-[\w.+-]+", p.stdout + p.stderr)
    return m.group(0) if m else None


@functools.lru_cache(maxsize=1)
def _git_commit() -> dict[str, Any] | None:
    """The commit of the dynsim checkout this package is imported from (None outside a git checkout)."""
    pkg = Path(__file__).resolve().parent
    git = shutil.which("git")
    if git is None or not any((d / ".git").exists() for d in (pkg, *pkg.parents)):
        return None
    try:
        head = subprocess.run([git, "-C", str(pkg), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run([git, "-C", str(pkg), "status", "--porcelain", "--untracked-files=no", "--", "."],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return {"commit": head.stdout.strip(), "modified": bool(dirty.stdout.strip())}


@functools.lru_cache(maxsize=1)
def _versions() -> tuple:
    return tuple(_collect_versions().items())


def versions() -> dict[str, str | None]:
    """Versions of dynsim, Python, the numerical packages and ngspice (None where absent), looked up once
    per process (a sweep writes one summary per point)."""
    return dict(_versions())


def _collect_versions() -> dict[str, str | None]:
    """Versions of dynsim, Python, the numerical packages and ngspice (None where absent)."""
    from . import __version__

    out: dict[str, str | None] = {"dynsim": __version__, "python": platform.python_version()}
    out.update({name: _package_version(name) for name in _PACKAGES})
    out["ngspice"] = ngspice_version()
    return out


def provenance(source: dict[str, Any] | None = None, command: list[str] | None = None) -> dict[str, Any]:
    """The ``provenance`` table of ``summary.json``.

    Parameters
    ----------
    source : dict, optional
        Where the scene came from (:func:`dynsim.builtin.load_source`): ``kind`` (``builtin``, ``file``,
        ``summary`` or ``python``), ``argument``, ``path`` and ``text`` (the scene file as given, or for a
        summary the TOML of its parameters).
    command : list of str, optional
        The command line that ran it (the CLI passes its arguments).
    """
    return {
        "versions": versions(),
        "dynsim_git": _git_commit(),
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": ["dynsim", *command] if command is not None else None,
        "source": source or {"kind": "python", "argument": None, "path": None, "text": None},
    }
