"""A reader for ngspice's binary raw files (``ngspice -b -r FILE``), tolerant of the notes ngspice 39 prints.

A raw file holds one or more plots. Each has a text header (``Title:``, ``Plotname:``, ``Flags:``,
``No. Variables:``, ``No. Points:``, ``Variables:`` and one line per variable) followed by ``Binary:`` and
the points, each the variables in order as float64 (two float64 for complex plots).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SpiceError


@dataclass
class RawPlot:
    title: str
    name: str
    variables: list[str]
    data: dict[str, np.ndarray]

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.data[key.lower()]
        except KeyError:
            raise SpiceError(f"vector {key!r} not in ngspice plot '{self.name}'; it has {sorted(self.data)}") from None


def read_raw(path: str | Path) -> list[RawPlot]:
    """All plots of a binary raw file."""
    buf = Path(path).read_bytes()
    plots, pos = [], 0
    while True:
        start = buf.find(b"Title:", pos)
        if start < 0:
            break
        marker = buf.find(b"Binary:\n", start)
        if marker < 0:
            if buf.find(b"Values:\n", start) >= 0:
                raise SpiceError("ASCII raw files are not supported: run ngspice with the default binary format")
            raise SpiceError(f"malformed raw file {path}: no 'Binary:' section")
        header = buf[start:marker].decode("latin-1").splitlines()
        info, variables, in_vars = {}, [], False
        for line in header:
            if in_vars and line.startswith(("\t", " ")):
                parts = line.split()
                variables.append(parts[1].lower())
                continue
            in_vars = False
            key, _, value = line.partition(":")
            info[key.strip().lower()] = value.strip()
            if key.strip().lower() == "variables":
                in_vars = True
        nvar, npts = int(info["no. variables"]), int(info["no. points"])
        complex_ = "complex" in info.get("flags", "")
        width = 2 if complex_ else 1
        count = nvar * npts * width
        if marker + len(b"Binary:\n") + count * 8 > len(buf):
            raise SpiceError(f"raw file {path} is shorter than its header says ({npts} points of {nvar} vectors)")
        body = np.frombuffer(buf, dtype="<f8", count=count, offset=marker + len(b"Binary:\n"))
        arr = body.reshape(npts, nvar * width)
        if complex_:
            arr = arr[:, 0::2] + 1j * arr[:, 1::2]
        data = {name: arr[:, j].copy() for j, name in enumerate(variables)}
        if complex_ and variables and variables[0] in ("frequency",):
            data[variables[0]] = data[variables[0]].real
        plots.append(RawPlot(info.get("title", ""), info.get("plotname", ""), variables, data))
        pos = marker + len(b"Binary:\n") + count * 8
    if not plots:
        raise SpiceError(f"no plots in raw file {path}")
    return plots
