"""Frequency-response objects: complex data on a frequency grid, with units, plots and exports.

Frequency is in Hz (``omega_rad_per_s`` gives rad/s). ``to_pandas()`` needs pandas, ``to_control()``
python-control, ``to_touchstone()`` scikit-rf: optional packages (``pip install dynsim[export]``), imported
only when those methods are called. Plots take ``ax=`` and return the figure; without ``ax`` they make one
with pyplot and leave the backend as the user has it.

Naming (docs/frequency.md, "Naming"): a response is the ratio of an output signal to an input signal, each
named with its unit as dynsim's outputs are (``stretch``, ``current_A``, ``source_voltage_V``). Its column
stem is ``{output}_per_{input}`` (``_normalized`` appended when divided by a reference value), and each
column is ``{stem}_{part}_{unit}`` for the parts ``re``, ``im`` and ``mag`` in the ratio's unit tag
(:func:`unit_tag`: ``/`` written ``_per_``, dimensionless ``1``), or ``{stem}_phase_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def unit_tag(unit: str) -> str:
    """A unit as it appears in a column name: ``"A/V"`` -> ``"A_per_V"``, ``"1/V"`` -> ``"1_per_V"``,
    ``"m^2"`` -> ``"m2"``; dimensionless (``""``, ``"-"``, ``"1"``) -> ``"1"``."""
    u = unit.replace(" ", "").replace("**", "").replace("^", "")
    if u in ("", "-", "1"):
        return "1"
    return u.replace("/", "_per_").replace("*", "_")


@dataclass
class FrequencyResponse:
    """A transfer function ``data(f)`` from the signal ``input_name`` to the signal ``output_name``.

    Attributes
    ----------
    f_Hz : ndarray
        Frequencies [Hz].
    data : ndarray of complex
        Response per unit input, in ``unit``.
    name : str
        What it is called (e.g. ``"admittance_S"``, the key of ``small_signal``'s result).
    unit : str
        Unit of the ratio, e.g. ``"1/V"``, ``"S"``; dimensionless ``"1"``.
    input_name, output_name : str
        The signals, with units in their names, e.g. ``"tab_voltage_V"`` and ``"current_A"``
        (``output_name`` defaults to ``name``).
    meta : dict
        What produced it (view, model, bias, resonances).
    converged : ndarray of bool or None
        Per frequency, for responses computed iteratively (periodic steady states): whether the point
        converged. None: every point is exact (a linear solve).
    normalized : bool
        Divided by a reference value (:meth:`normalized_to`): a dimensionless ratio.
    """

    f_Hz: np.ndarray
    data: np.ndarray
    name: str
    unit: str
    input_name: str = "source_voltage_V"
    meta: dict = field(default_factory=dict)
    output_name: str | None = None
    converged: np.ndarray | None = None
    normalized: bool = False

    def __post_init__(self) -> None:
        if self.output_name is None:
            self.output_name = self.name
        if self.converged is not None:
            self.converged = np.asarray(self.converged, bool)

    @property
    def omega_rad_per_s(self) -> np.ndarray:
        return 2.0 * np.pi * self.f_Hz

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.data)

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase [deg]."""
        return np.degrees(np.unwrap(np.angle(self.data)))

    @property
    def dB(self) -> np.ndarray:
        return 20.0 * np.log10(np.maximum(self.magnitude, 1e-300))

    @property
    def stem(self) -> str:
        """``{output}_per_{input}`` (plus ``_normalized``): the start of every column name."""
        return f"{self.output_name}_per_{self.input_name}" + ("_normalized" if self.normalized else "")

    def normalized_to(self, ref: complex | None = None, name: str | None = None) -> "FrequencyResponse":
        """The response divided by ``ref`` (default: its value at the lowest frequency), dimensionless."""
        ref = self.data[0] if ref is None else ref
        return FrequencyResponse(self.f_Hz, self.data / ref, name or f"{self.name}_normalized", "1", self.input_name,
                                 self.meta, self.output_name, self.converged, normalized=True)

    def bandwidth_3db_Hz(self) -> float | None:
        """First frequency where the magnitude falls 3 dB below its lowest-frequency value (log interpolation);
        None if it never does on the grid."""
        m = self.magnitude / self.magnitude[0]
        below = np.nonzero(m < 10 ** (-3 / 20))[0]
        if below.size == 0:
            return None
        j = below[0]
        if j == 0:
            return float(self.f_Hz[0])
        x0, x1 = np.log(self.f_Hz[j - 1]), np.log(self.f_Hz[j])
        y0, y1 = 20 * np.log10(m[j - 1]), 20 * np.log10(m[j])
        return float(np.exp(x0 + (-3.0 - y0) * (x1 - x0) / (y1 - y0)))

    def columns(self) -> dict:
        """Plain columns named by the naming rule (module docstring), for CSV: ``f_Hz``, re, im, mag, phase
        and, for iterative responses, ``converged`` (1 or 0)."""
        base, u = self.stem, unit_tag(self.unit)
        cols = {"f_Hz": self.f_Hz, f"{base}_re_{u}": self.data.real, f"{base}_im_{u}": self.data.imag,
                f"{base}_mag_{u}": self.magnitude, f"{base}_phase_deg": self.phase_deg}
        if self.converged is not None:
            cols["converged"] = self.converged.astype(float)
        return cols

    def to_csv(self, path: str | Path) -> Path:
        from .report import write_csv

        return write_csv(Path(path), self.columns())

    def to_pandas(self):
        """A DataFrame indexed by ``f_Hz`` with the CSV columns (same names) plus ``{stem}_complex_{unit}``;
        ``df.attrs`` holds ``name``, ``output``, ``input``, ``unit`` and ``meta``."""
        import pandas as pd

        cols = self.columns()
        cols.pop("f_Hz")
        cols = {f"{self.stem}_complex_{unit_tag(self.unit)}": self.data, **cols}
        if "converged" in cols:
            cols["converged"] = self.converged
        df = pd.DataFrame(cols, index=pd.Index(self.f_Hz, name="f_Hz"))
        df.attrs.update({"name": self.name, "output": self.output_name, "input": self.input_name,
                         "unit": self.unit, "meta": dict(self.meta)})
        return df

    def to_control(self):
        """A ``control.FrequencyResponseData`` (frequencies in rad/s, as python-control expects) with its
        input and output signals named (units in the names), so that python-control's plots label them."""
        import control

        return control.FrequencyResponseData(self.data, self.omega_rad_per_s, inputs=[self.input_name],
                                             outputs=[self.output_name], name=self.stem)

    def to_touchstone(self, path: str | Path, kind: str = "Z") -> Path:
        """Write a one-port Touchstone file (.s1p) through scikit-rf. ``kind``: this response is an impedance
        ('Z', ohm) or an admittance ('Y', S)."""
        import skrf

        if kind not in ("Z", "Y"):
            raise ValueError(f"kind = {kind!r}: valid values are 'Z' and 'Y'")
        z = self.data if kind == "Z" else 1.0 / self.data
        freq = skrf.Frequency.from_f(self.f_Hz, unit="Hz")
        ntw = skrf.Network(frequency=freq, z=z.reshape(-1, 1, 1), z0=50.0, name=self.name)
        path = Path(path)
        ntw.write_touchstone(str(path.with_suffix("")), form="ri")
        return path.with_suffix(".s1p")

    # -- plots --------------------------------------------------------------------------------------------
    def _unconverged(self) -> np.ndarray:
        return np.zeros(len(self.f_Hz), bool) if self.converged is None else ~self.converged

    def bode(self, ax=None, label: str | None = None, **kw):
        """Magnitude (dB) and phase against frequency. ``ax`` may be a pair of axes; returns the figure.
        Unconverged points (``converged`` False) are drawn again as red crosses with their own legend entry."""
        if ax is None:
            import matplotlib.pyplot as plt

            _fig, ax = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.2), constrained_layout=True)
        ax_m, ax_p = ax if isinstance(ax, (list, tuple, np.ndarray)) else (ax, None)
        bad = self._unconverged()
        ax_m.semilogx(self.f_Hz, self.dB, label=label or self.name, **kw)
        ax_m.set_ylabel(f"|{self.name}| [dB]" if unit_tag(self.unit) == "1" else f"|{self.name}| [dB re 1 {self.unit}]")
        ax_m.grid(True, which="both", alpha=0.3)
        if bad.any():
            ax_m.semilogx(self.f_Hz[bad], self.dB[bad], "x", color="red", ms=9, mew=2, ls="none",
                          label=f"not converged ({int(bad.sum())} of {len(bad)} points)")
        if ax_p is not None:
            ax_p.semilogx(self.f_Hz, self.phase_deg, label=label or self.name, **kw)
            if bad.any():
                ax_p.semilogx(self.f_Hz[bad], self.phase_deg[bad], "x", color="red", ms=9, mew=2, ls="none")
            ax_p.set_ylabel("phase [deg]")
            ax_p.grid(True, which="both", alpha=0.3)
            ax_p.set_xlabel("frequency [Hz]")
        else:
            ax_m.set_xlabel("frequency [Hz]")
        return ax_m.figure

    def nyquist(self, ax=None, label: str | None = None, **kw):
        """Imaginary against real part; returns the figure. Unconverged points are red crosses."""
        if ax is None:
            import matplotlib.pyplot as plt

            _fig, ax = plt.subplots(figsize=(5.2, 5.2), constrained_layout=True)
        ax.plot(self.data.real, self.data.imag, label=label or self.name, **kw)
        bad = self._unconverged()
        if bad.any():
            ax.plot(self.data.real[bad], self.data.imag[bad], "x", color="red", ms=9, mew=2, ls="none",
                    label=f"not converged ({int(bad.sum())} of {len(bad)} points)")
        ax.set_xlabel(f"Re [{self.unit}]")
        ax.set_ylabel(f"Im [{self.unit}]")
        ax.grid(True, alpha=0.3)
        ax.set_aspect("equal", adjustable="datalim")
        return ax.figure
