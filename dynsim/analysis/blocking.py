"""Blocking force against frequency: the clamped actuator (MODEL.md sections 4 and 6, seed Sec. VI).

The film is held at its clamp stretch and driven by ``bias + A sin(w t)``. The force it exerts on the clamp
(on the face ``W0 n H``) is ``F = W0 n H (s_e - s_a - s_electrode - sum s_k)``; at DC the springs carry no
change, so ``F_dc = W0 n H e(lam) V_b**2``, which at stretch 1 is ``eps E**2 W0 n H`` (seed Eq. 3: the
blocking stress ``eps E**2`` does not depend on the modulus). Its AC part per volt, normalized to DC, falls
off as the electrodes' RC line stops charging the far segments: for the line alone the mean segment voltage
per tab volt is ``tanh(s)/s`` with ``s = sqrt(j w R C)``, which is 3 dB down at ``w R C = 2.608``, so the
bandwidth is ``f_3dB = 2.608 / (2 pi R C)`` with ``R`` taken at the clamped stretch (docs/frequency.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import SceneError
from ..frequency_response import FrequencyResponse
from ..scene import Scene
from ..plan import planned_system
from .frequency import LargeSignalSweep, dc_bias, large_signal, small_signal


def _line_3db() -> float:
    """w R C at which |tanh(s)/s| = 1/sqrt(2), s = sqrt(j w R C)."""
    def g(x):
        s = np.sqrt(1j * x)
        return abs(np.tanh(s) / s) - 2 ** -0.5
    return brentq(g, 0.1, 100.0, xtol=1e-14)


LINE_3DB_wRC = _line_3db()


@dataclass
class BlockingForce:
    small_signal: FrequencyResponse  # blocked force per volt, normalized to DC
    large_signal: FrequencyResponse | None
    blocking_force_dc_N: float
    bandwidth_3db_Hz: float | None
    line_bandwidth_3db_Hz: float  # RC-line estimate 2.608 / (2 pi R C)
    R_line_ohm: float
    C_F: float
    sweep: LargeSignalSweep | None = None

    def summary(self) -> dict:
        return {"blocking_force_dc_N": self.blocking_force_dc_N, "bandwidth_3db_Hz": self.bandwidth_3db_Hz,
                "line_rc_bandwidth_3db_Hz": self.line_bandwidth_3db_Hz, "electrode_resistance_ohm": self.R_line_ohm,
                "capacitance_F": self.C_F, "resonances": self.small_signal.meta.get("resonances", [])}


def clamped(scene: Scene) -> Scene:
    """The scene with its film clamped at its rest stretch (unchanged if already clamped)."""
    if scene.load.kind == "clamp":
        return scene
    from ..mechanics import Mechanics

    lam = Mechanics.from_scene(scene).rest_stretch()
    return scene.replace(load={"kind": "clamp", "stretch": lam})


def blocking_force(scene: Scene, f_Hz: np.ndarray | None = None, large: bool = True) -> BlockingForce:
    """Blocking force of ``scene`` clamped at its rest stretch, DC to ``analysis.f_stop_Hz``, both views."""
    sc = clamped(scene)
    bias = dc_bias(sc)
    if bias == 0.0:
        raise SceneError("drive.bias_V", 0.0, "a non-zero DC bias: without it the force has no first harmonic "
                                               "(it moves at 2f)")
    ss = small_signal(sc, f_Hz, ["blocked_force_N"])["blocked_force_N"]
    f_Hz = ss.f_Hz
    system = planned_system(sc)
    mech, lam = system.mech, system.lam0
    e = mech.maxwell_coefficient(lam)
    F_dc = mech.face_area * e * bias**2
    dF_dV_dc = mech.face_area * e * 2 * bias  # per volt at DC: the normalization of the AC response
    ss_n = ss.normalized_to(dF_dV_dc, "blocked_force_normalized")
    R_sq, _ = system.sheet(lam, lam)
    R, _ = system.line.line_resistance(R_sq, 0.0, lam)
    C = float(mech.capacitance(lam))
    ls_n, sweep = None, None
    if large:
        f_ls = np.geomspace(f_Hz[0], f_Hz[-1], sc.analysis.large_signal_points)
        sweep = large_signal(sc, f_ls, outputs=["reaction_force_N"])
        fund = sweep.fundamental("reaction_force_N", "N/V")
        # the clamp's reaction is minus the force the film exerts on it
        ls_n = FrequencyResponse(f_ls, -fund.data, "blocked_force_N", "N/V", meta=fund.meta,
                                 converged=fund.converged).normalized_to(dF_dV_dc, "blocked_force_normalized")
    return BlockingForce(ss_n, ls_n, float(F_dc), ss_n.bandwidth_3db_Hz(),
                         LINE_3DB_wRC / (2 * np.pi * R * C) if R > 0 else float("inf"), float(R), C, sweep)
