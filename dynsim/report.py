"""Writing results: CSV with units in the column names, summary.json, and where plots go."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np


def write_csv(path: Path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equal-length columns; names carry their units (e.g. ``voltage_V``, ``time_s``)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    if not np.all(np.isfinite(data)):
        bad = [n for n in names if not np.all(np.isfinite(columns[n]))]
        raise ValueError(f"refusing to write non-finite values in columns {bad} to {path}")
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
    """Write ``summary.json`` (infinities as the strings "inf"/"-inf")."""
    path.write_text(json.dumps(_jsonable(summary), indent=2, sort_keys=False) + "\n")
    return path
