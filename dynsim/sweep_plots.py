"""Plots of a sweep (:class:`dynsim.sweep.SweepResult`): a scalar against one axis, a map over two axes.

matplotlib is imported inside the functions and the backend is never set. Each function draws on ``ax``
(or a new figure) and returns the figure. An axis given as ``log:a:b:n`` is drawn on a log scale; points
without the scalar (failed, or a scalar a point does not have) are gaps, not values.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .sweep import SweepResult


def _values(result: SweepResult, y: str | np.ndarray) -> np.ndarray:
    if isinstance(y, str):
        return result.column(y)
    y = np.asarray(y, dtype=float)
    if y.shape != (len(result.points),):
        raise ValueError(f"one value per point ({len(result.points)}), got shape {y.shape}")
    return y


def _log(result: SweepResult, key: str, log: bool | None) -> bool:
    if log is not None:
        return log
    try:
        return result.axis(key).spacing == "log"
    except KeyError:
        return False


def _ax(ax: Any, **subplots):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(**subplots)
        return fig, ax
    return ax.figure, ax


def plot_scalar(result: SweepResult, x: str, y: str | np.ndarray, ax: Any = None, logx: bool | None = None,
                logy: bool = False, label: str | None = None, **style):
    """A scalar of the points against axis ``x``: one line per combination of the other axes (one line for
    a zipped sweep, whose axes move together).

    Parameters
    ----------
    result : SweepResult
    x : str
        An axis of the sweep (``"drive.frequency_Hz"``).
    y : str or array
        A summary scalar (``"outputs.stretch.max"``, a column of :meth:`SweepResult.table`) or one value per
        point (for a quantity derived from several scalars).
    ax : matplotlib Axes, optional
    logx : bool, optional
        A log ``x`` axis; default: when ``x`` was given as ``log:a:b:n``.
    logy : bool
    label : str, optional
        The legend label (one line); with several lines each is labelled by its other axes' values.
    **style
        Passed to ``ax.plot`` (default marker ``o``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _ax(ax, figsize=(6, 4), constrained_layout=True)
    xs, ys = result.column(x), _values(result, y)
    others = [] if result.zip else [a.key for a in result.axes if a.key != x]
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(result.points):
        groups.setdefault(tuple(p.point.values.get(k) for k in others), []).append(i)
    style = {"marker": "o", **style}
    for key, idx in groups.items():
        idx = sorted(idx, key=lambda i: xs[i])
        name = label if len(groups) == 1 else ", ".join(f"{k} = {v:.4g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                                                         for k, v in zip(others, key))
        ax.plot(xs[idx], ys[idx], label=name, **style)
    ax.set_xscale("log" if _log(result, x, logx) else "linear")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(x)
    ax.set_ylabel(y if isinstance(y, str) else (label or ""))
    ax.grid(True, which="both", alpha=0.3)
    if len(groups) > 1 or label:
        ax.legend(fontsize=8)
    return fig


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted centres: midpoints (geometric on a log axis), the ends mirrored."""
    if len(v) == 1:
        return np.array([v[0] / 2, v[0] * 2]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    w = np.log(v) if log else v
    mid = 0.5 * (w[1:] + w[:-1])
    e = np.concatenate([[2 * w[0] - mid[0]], mid, [2 * w[-1] - mid[-1]]])
    return np.exp(e) if log else e


def grid(result: SweepResult, x: str, y: str, z: str | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xv, yv, Z)``: the sorted distinct values of axes ``x`` and ``y`` and the scalar ``z`` on them,
    ``Z[j, i]`` at ``(xv[i], yv[j])`` (NaN where no point is). Raises ValueError if two points share a cell
    (the sweep has another axis: select its points first)."""
    xs, ys, zs = result.column(x), result.column(y), _values(result, z)
    xv, yv = np.unique(xs), np.unique(ys)
    Z = np.full((len(yv), len(xv)), math.nan)
    seen = np.zeros(Z.shape, dtype=bool)
    for xi, yi, zi in zip(np.searchsorted(xv, xs), np.searchsorted(yv, ys), zs):
        if seen[yi, xi]:
            raise ValueError(f"several points at one ({x}, {y}): a map needs one point per pair of values")
        seen[yi, xi] = True
        Z[yi, xi] = zi
    return xv, yv, Z


def _refined(xv, yv, Z, lx: bool, ly: bool, lz: bool, factor: int = 8):
    """The grid ``factor`` times finer, interpolated bilinearly in the plotted coordinates (log where the axis
    or the colour scale is log): matplotlib's contours interpolate linearly in data units, which on a log
    axis bends a power law between the points."""
    from scipy.interpolate import RegularGridInterpolator

    fx, fy = (np.log if lx else np.asarray), (np.log if ly else np.asarray)
    gx, gy = fx(xv), fy(yv)
    with np.errstate(invalid="ignore", divide="ignore"):
        W = np.log(Z) if lz else Z
    f = RegularGridInterpolator((gy, gx), W, method="linear")
    nx = np.linspace(gx[0], gx[-1], factor * (len(gx) - 1) + 1)
    ny = np.linspace(gy[0], gy[-1], factor * (len(gy) - 1) + 1)
    YY, XX = np.meshgrid(ny, nx, indexing="ij")
    Wf = f(np.stack([YY, XX], axis=-1))
    return (np.exp(nx) if lx else nx), (np.exp(ny) if ly else ny), (np.exp(Wf) if lz else Wf)


def plot_map(result: SweepResult, x: str, y: str, z: str | np.ndarray, ax: Any = None, kind: str = "pcolormesh",
             logx: bool | None = None, logy: bool | None = None, logz: bool = False, levels: Any = None,
             label: str | None = None):
    """A map of a scalar over two axes (for example the blocking bandwidth over layer thickness and sheet
    resistance).

    Parameters
    ----------
    result : SweepResult
        A sweep whose points have one pair of ``x``, ``y`` values each (the product of the two axes).
    x, y : str
        Axes of the sweep.
    z : str or array
        A summary scalar (``"frequency.bandwidth_3db_Hz"``) or one value per point.
    ax : matplotlib Axes, optional
    kind : str
        ``"pcolormesh"`` (one cell per point, default; with contour lines if ``levels`` is given) or
        ``"contour"`` (filled contours).
    logx, logy : bool, optional
        Log axes; default: for axes given as ``log:a:b:n``.
    logz : bool
        Colours on a log scale (a scalar over decades).
    levels : int or sequence, optional
        Contour levels.
    label : str, optional
        The colour bar's label (default: ``z``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import LogNorm

    if kind not in ("pcolormesh", "contour"):
        raise ValueError(f"kind = {kind!r}: 'pcolormesh' or 'contour'")
    fig, ax = _ax(ax, figsize=(6, 4.5), constrained_layout=True)
    xv, yv, Z = grid(result, x, y, z)
    lx, ly = _log(result, x, logx), _log(result, y, logy)
    norm = LogNorm() if logz else None
    if kind == "pcolormesh":
        art = ax.pcolormesh(_edges(xv, lx), _edges(yv, ly), np.ma.masked_invalid(Z), norm=norm, shading="flat")
        if levels is not None and min(Z.shape) >= 2:
            cs = ax.contour(*_refined(xv, yv, Z, lx, ly, logz), levels=levels, colors="k", linewidths=0.8)
            ax.clabel(cs, fontsize=7, fmt="%.4g")
    else:
        if logz and isinstance(levels, int | None):
            levels = np.geomspace(np.nanmin(Z), np.nanmax(Z), levels or 10)
        art = ax.contourf(*_refined(xv, yv, Z, lx, ly, logz), levels=levels if levels is not None else 10, norm=norm)
    ax.set_xscale("log" if lx else "linear")
    ax.set_yscale("log" if ly else "linear")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    fig.colorbar(art, ax=ax, label=label or (z if isinstance(z, str) else ""))
    return fig
