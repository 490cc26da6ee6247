"""Frequency-response objects: complex data on a frequency grid, with units, plots and exports.

Frequency is in Hz (``omega_rad_per_s`` gives rad/s). ``to_pandas()`` needs pandas, ``to_control()``
python-control, ``to_touchstone()`` scikit-rf: optional packages (``pip install dynsim[export]``), imported
only when those methods are called. Plots take ``ax=`` and return the figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class FrequencyResponse:
    """A transfer function ``data(f)`` from ``input_name`` to ``name``.

    Attributes
    ----------
    f_Hz : ndarray
        Frequencies [Hz].
    data : ndarray of complex
        Response per unit input, in ``unit``.
    name, unit, input_name : str
        e.g. ``"stretch"``, ``"1/V"``, ``"source_voltage_V"``.
    """

    f_Hz: np.ndarray
    data: np.ndarray
    name: str
    unit: str
    input_name: str = "source_voltage_V"
    meta: dict = field(default_factory=dict)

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

    def normalized(self, ref: complex | None = None) -> "FrequencyResponse":
        """The response divided by ``ref`` (default: its value at the lowest frequency)."""
        ref = self.data[0] if ref is None else ref
        return FrequencyResponse(self.f_Hz, self.data / ref, f"{self.name}_normalized", "-", self.input_name, self.meta)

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
        """Plain columns with units in the names (for CSV)."""
        base = f"{self.name}_per_{self.input_name}"
        return {"f_Hz": self.f_Hz, f"{base}_re_{_unit_tag(self.unit)}": self.data.real,
                f"{base}_im_{_unit_tag(self.unit)}": self.data.imag,
                f"{base}_mag_{_unit_tag(self.unit)}": self.magnitude, f"{base}_phase_deg": self.phase_deg}

    def to_csv(self, path: str | Path) -> Path:
        from .report import write_csv

        return write_csv(Path(path), self.columns())

    def to_pandas(self):
        """A DataFrame indexed by f_Hz with complex, magnitude, phase_deg and dB columns."""
        import pandas as pd

        return pd.DataFrame({"complex": self.data, "magnitude": self.magnitude, "phase_deg": self.phase_deg,
                             "dB": self.dB}, index=pd.Index(self.f_Hz, name="f_Hz"))

    def to_control(self):
        """A ``control.FrequencyResponseData`` (frequencies in rad/s, as python-control expects)."""
        import control

        return control.FrequencyResponseData(self.data, self.omega_rad_per_s)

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
    def bode(self, ax=None, label: str | None = None, **kw):
        """Magnitude (dB) and phase against frequency. ``ax`` may be a pair of axes; returns the figure."""
        import matplotlib

        if ax is None:
            matplotlib.use("Agg", force=False)
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.2), constrained_layout=True)
        ax_m, ax_p = ax if isinstance(ax, (list, tuple, np.ndarray)) else (ax, None)
        ax_m.semilogx(self.f_Hz, self.dB, label=label or self.name, **kw)
        ax_m.set_ylabel(f"|{self.name}| [dB re 1 {self.unit}]")
        ax_m.grid(True, which="both", alpha=0.3)
        if ax_p is not None:
            ax_p.semilogx(self.f_Hz, self.phase_deg, label=label or self.name, **kw)
            ax_p.set_ylabel("phase [deg]")
            ax_p.grid(True, which="both", alpha=0.3)
            ax_p.set_xlabel("frequency [Hz]")
        else:
            ax_m.set_xlabel("frequency [Hz]")
        return ax_m.figure

    def nyquist(self, ax=None, label: str | None = None, **kw):
        """Imaginary against real part; returns the figure."""
        import matplotlib

        if ax is None:
            matplotlib.use("Agg", force=False)
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(5.2, 5.2), constrained_layout=True)
        ax.plot(self.data.real, self.data.imag, label=label or self.name, **kw)
        ax.set_xlabel(f"Re [{self.unit}]")
        ax.set_ylabel(f"Im [{self.unit}]")
        ax.grid(True, alpha=0.3)
        ax.set_aspect("equal", adjustable="datalim")
        return ax.figure


def _unit_tag(unit: str) -> str:
    return unit.replace("/", "_per_").replace(" ", "") or "1"
