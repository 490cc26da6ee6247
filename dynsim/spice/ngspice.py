"""Running ngspice 39 (as Debian ships it) in batch mode: ``ngspice -b -r out.raw deck.cir``.

PySpice's own runners trip over ngspice 39 (the subprocess mode cannot parse the raw file after the
``Note:`` line; the shared mode wants ``libngspice.so`` and treats stderr notes as errors), so dynsim builds
netlists with PySpice and runs the binary itself with a timeout. ngspice's own error lines are surfaced on
failure. The deck and raw file live in a ``dynsim_ng_*`` temporary directory that is removed on every exit
Python sees (an exception, KeyboardInterrupt, or SIGTERM once the CLI turns it into an exception); ngspice
itself is killed with it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import SpiceError
from .rawfile import RawPlot, read_raw

_ERROR_LINES = re.compile(r"(error|aborted|too small|singular|not found|unknown|fatal)", re.IGNORECASE)


class NgspiceTimeout(SpiceError):
    """ngspice did not finish within its timeout (it was killed)."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        super().__init__(f"ngspice did not finish within {timeout_s:g} s")


@dataclass
class NgspiceRun:
    plots: list[RawPlot]
    wall_time_s: float
    log: str

    def plot(self, name_prefix: str) -> RawPlot:
        for p in self.plots:
            if p.name.lower().startswith(name_prefix.lower()):
                return p
        raise SpiceError(f"ngspice produced no '{name_prefix}' plot; it produced {[p.name for p in self.plots]}")


def ngspice_path() -> str:
    path = shutil.which("ngspice")
    if path is None:
        raise SpiceError("ngspice is not installed: apt-get install ngspice (see the README)")
    return path


def run_ngspice(deck: str, timeout_s: float = 600.0, keep_dir: Path | None = None) -> NgspiceRun:
    """Run ``deck`` in batch mode and read its raw file. Raises SpiceError with ngspice's messages."""
    exe = ngspice_path()
    with tempfile.TemporaryDirectory(prefix="dynsim_ng_") as tmp:
        work = Path(keep_dir) if keep_dir else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        cir, raw = work / "deck.cir", work / "out.raw"
        cir.write_text(deck if deck.rstrip().endswith(".end") else deck.rstrip() + "\n.end\n")
        t0 = time.perf_counter()
        try:
            p = subprocess.run([exe, "-b", "-r", str(raw), str(cir)], capture_output=True, text=True,
                               timeout=timeout_s, cwd=work)
        except subprocess.TimeoutExpired:
            raise NgspiceTimeout(timeout_s) from None
        wall = time.perf_counter() - t0
        log = p.stdout + p.stderr
        bad = [ln.strip() for ln in log.splitlines() if _ERROR_LINES.search(ln)]
        if p.returncode != 0 or not raw.exists() or any("aborted" in b.lower() for b in bad):
            raise SpiceError("ngspice failed: " + ("; ".join(bad) or f"exit status {p.returncode}"))
        plots = read_raw(raw)
    if any(len(next(iter(pl.data.values()))) == 0 for pl in plots):
        raise SpiceError("ngspice wrote an empty plot: " + ("; ".join(bad) or "no message"))
    return NgspiceRun(plots, wall, log)


class SpiceResult:
    """An ngspice transient in dynsim's named-output shape: ``result["stretch"]``, ``result["current_A"]``, ...

    Names follow :data:`dynsim.result.OUTPUTS` for the quantities a deck exported by dynsim carries."""

    def __init__(self, plot: RawPlot, segments: int, has_series_resistor: bool, prescribed: bool = False):
        self.plot = plot
        self._map = {
            "time_s": ("time", 1.0), "stretch": ("v(lam)", 1.0), "current_A": ("i(vsrc)", -1.0),
            "terminal_voltage_V": ("v(tab)", 1.0),
            "source_voltage_V": ("v(src)" if has_series_resistor else "v(tab)", 1.0),
            "far_end_voltage_V": (f"v(xdea.v{segments})", 1.0),
        }
        if prescribed:
            self._map["reaction_force_N"] = ("v(xdea.react)", 1.0)

    def available(self) -> list[str]:
        return list(self._map)

    def __getitem__(self, name: str):
        if name not in self._map:
            raise KeyError(f"ngspice result has no output {name!r}; available: {self.available()}")
        vec, sign = self._map[name]
        return sign * self.plot[vec]
