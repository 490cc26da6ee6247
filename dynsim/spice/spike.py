"""A breakdown spike replayed in ngspice and cross-checked against dynsim (issue 11 item 5; MODEL.md section 8;
docs/breakdown.md, "A spike in ngspice").

The deck (:func:`spike_deck`) is the scene's transient deck (:func:`~dynsim.spice.export.transient_deck`: the
exported actuator subckt behind the scene's Thevenin drive) with the breakdowns that dynsim logged written
into the subckt. It has no breakdown dynamics of its own: ngspice replays them.

- **The channel** of each logged spike up to the window's end: a B source ``v(v<k>,ret) g(t) / R_ch`` across
  the spike's segment node ``v<k>`` (``k = segment + 1``), ``g`` a 0/1 V gate that rises at the logged
  formation time and falls at formation + opening time (a hard breakdown's stays on), each edge
  ``gate_edge_s`` long and centred on the instant. The conductance is *linear* in the gate: its integral over
  an edge is that of dynsim's step, so the edge shifts no charge to first order (the coupled deck's
  geometric ramp, right for complementary switches, would effectively turn on at the end of the edge).
- **The cleared patch**: after a clearing, dynsim keeps the segment's voltage and the patch leaves with its
  share of the charge; the segment's capacitance and its weight in ``<v**2>`` are its active fraction ``w``
  (MODEL.md section 8). The deck's segment capacitor becomes ``Q = w(t) C(lam) v`` with ``w(t)`` a PWL with
  the same edges, a B source injects ``w'(t) C(lam) v`` back into the node (the patch's charge leaves through
  no wire), and ``Bvsq`` weights each segment by ``w``.
- **The window**: ngspice runs from rest (``uic``) to the window's end and writes from its start; a PWL
  clock of breakpoints through the window caps ngspice's step there (a ``.tran`` maximum step holds for the
  whole run, and the slow ramp before the spike does not need it).

:func:`crosscheck_spike` runs dynsim with its breakdowns, ngspice on the deck, and dynsim again at ngspice's
time points (IDA's interpolation, no resampling), and compares the terminal current and the spike segment's
voltage relative to their swings in the window.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass

import numpy as np

from ..circuit.netlist import _gate_pwl
from ..errors import SceneError, SpiceError
from ..scene import Scene
from .export import SpiceSettings, transient_deck
from .netlist import wrap
from .ngspice import run_ngspice

__all__ = ["SPIKE_GATE_EDGE_S", "SpikeCrossCheck", "crosscheck_spike", "default_window_s", "spike_deck",
           "spike_window"]

SPIKE_GATE_EDGE_S = 1e-11  # gate edges [s]: far below a channel's R_ch C_seg (nanoseconds); shortened to a
# quarter of the shortest interval between instants of one gate
WINDOW_STEPS = 2000  # ngspice's largest step in the window: window length / WINDOW_STEPS


def _f(x: float) -> str:
    return repr(float(x))


def _spikes(result) -> list[dict]:
    bd = result.solution.breakdown
    if not bd:
        raise SceneError("breakdown.enabled", False, "a run with breakdown enabled (the result has no spike table)")
    return bd["spikes"]


def _spike(result, spike_index: int) -> dict:
    spikes = _spikes(result)
    if not (isinstance(spike_index, (int, np.integer)) and 0 <= spike_index < len(spikes)):
        raise SceneError("spike_index", spike_index, f"0 <= index < {len(spikes)} (the spikes of the run)")
    return spikes[spike_index]


def default_window_s(result, spike_index: int = 0) -> float:
    """The comparison's length after formation [s]: the opening time plus five times the film's recharge
    time through the drive and the line, ``(R_s + R_line) C`` (at the rest stretch)."""
    sp = _spike(result, spike_index)
    sysm = result.system
    lam = sysm.lam0
    R_sq, _ = sysm.sheet(lam, lam)
    R_line = float(sysm.line.line_resistance(R_sq, 0.0, lam)[0]) if R_sq > 0 else 0.0
    C = float(sysm.mech.capacitance(lam))
    opening = sp["opening_time_s"] if math.isfinite(sp["opening_time_s"]) else 0.0
    recharge = (sysm.scene.drive.series_resistance_ohm + R_line) * C
    return opening + 5.0 * max(recharge, sysm.scene.breakdown.channel_resistance_ohm * C / sysm.N)


def spike_window(result, spike_index: int = 0, window_s: float | None = None) -> tuple[float, float]:
    """(start, end) [s] of the comparison: a tenth of ``window_s`` before the formation to ``window_s`` after."""
    sp = _spike(result, spike_index)
    w = default_window_s(result, spike_index) if window_s is None else window_s
    if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0.0):
        raise SceneError("window_s", window_s, "0 < value < inf [s]")
    return max(sp["time_s"] - 0.1 * w, 0.0), sp["time_s"] + w


def _edge_for(instants: list[float], edge_s: float) -> float:
    gaps = [b - a for a, b in zip(instants, instants[1:]) if b > a]
    return min([edge_s] + [0.25 * g for g in gaps])


def _fraction_pwl(changes: list[tuple[float, float]], edge_s: float) -> tuple[str, str]:
    """PWLs of an active fraction stepping from 1 through ``changes`` ``[(t, w_after), ...]`` across edges
    centred on the instants, and of its derivative [1/s]: a triangle over the edge whose integral is the step
    (no breakpoints closer than half an edge, which ngspice could merge)."""
    w_pts, d_pts, w = [(0.0, 1.0)], [(0.0, 0.0)], 1.0
    h = 0.5 * edge_s
    for t, w_new in changes:
        w_pts += [(t - h, w), (t, 0.5 * (w + w_new)), (t + h, w_new)]
        d_pts += [(t - h, 0.0), (t, (w_new - w) / h), (t + h, 0.0)]
        w = w_new
    fmt = lambda pts: "PWL(" + " ".join(f"{_f(t)} {_f(v)}" for t, v in pts) + ")"
    return fmt(w_pts), fmt(d_pts)


def spike_deck(scene: Scene, result, spike_index: int = 0, window_s: float | None = None,
               settings: SpiceSettings | None = None, gate_edge_s: float = SPIKE_GATE_EDGE_S,
               channel_resistance_ohm: float | None = None) -> str:
    """The scene's transient deck with the logged breakdowns replayed up to the end of the spike's window.

    Parameters
    ----------
    scene : Scene
        The scene of ``result`` (its name titles the deck).
    result : TransientResult
        A dynsim run with breakdown enabled (``result.solution.breakdown["spikes"]``); its system gives the
        segments.
    spike_index : int
        The spike whose window the deck covers; every spike formed before the window's end is replayed.
    window_s : float, optional
        Length of the window after the formation [s] (it starts a tenth of that before); default
        :func:`default_window_s`.
    settings : SpiceSettings, optional
        ngspice's tolerances (default :class:`~dynsim.spice.export.SpiceSettings`); ``max_step_s`` is the step
        before the window (default ``t_end / 10000``), the window's is its length / ``WINDOW_STEPS``.
    gate_edge_s : float
        Length of the gates' edges [s].
    channel_resistance_ohm : float, optional
        The channels' resistance [ohm]; default ``breakdown.channel_resistance_ohm`` (another value replays a
        different spike: a planted bug for the tests).
    """
    sysm = result.system
    t0, t1 = spike_window(result, spike_index, window_s)
    R_ch = scene.breakdown.channel_resistance_ohm if channel_resistance_ohm is None else channel_resistance_ohm
    if not (isinstance(gate_edge_s, (int, float)) and 0.0 < gate_edge_s < 1.0):
        raise SceneError("gate_edge_s", gate_edge_s, "0 < value < 1 [s]")
    st = settings or SpiceSettings()
    deck = transient_deck(sysm, t_end=t1, settings=st)
    lines = deck.splitlines()
    ends = next(i for i, ln in enumerate(lines) if ln.startswith(".ends "))
    body = lines[:ends]
    add = ["* breakdowns replayed from dynsim's spike table (docs/breakdown.md, 'A spike in ngspice'): a channel",
           f"* of {_f(R_ch)} ohm across a segment between its formation and its opening, linear in a 0/1 V gate"]
    for n, sp in enumerate(s for s in _spikes(result) if s["time_s"] < t1):
        k = int(sp["segment"]) + 1
        on, off = sp["time_s"], sp["time_s"] + sp["opening_time_s"]
        log = [(0.0, False), (on, True)] + ([(off, False)] if not sp["hard"] and math.isfinite(off) else [])
        edge = _edge_for([t for t, _ in log[1:]], gate_edge_s)
        add += wrap(f"Vbdg{n} bdg{n} 0 {_gate_pwl(log, edge)}")
        add.append(f"Bbdc{n} v{k} ret I=v(v{k},ret)*v(bdg{n})/{_f(R_ch)}")
    changes: dict[int, list[tuple[float, float]]] = {}
    for t_c, j, w in result.solution.breakdown.get("fractions", []):
        if t_c < t1:
            changes.setdefault(int(j) + 1, []).append((float(t_c), float(w)))
    for k, ch in sorted(changes.items()):
        edge = _edge_for([t for t, _ in ch], gate_edge_s)
        w_pwl, d_pwl = _fraction_pwl(ch, edge)
        cap = re.compile(rf"^C{k} v{k} ret Q=\{{(.*)\}}$")
        i = next((i for i, ln in enumerate(body) if cap.match(ln)), None)
        if i is None:
            raise SpiceError(f"the exported subckt has no charge-form capacitor 'C{k} v{k} ret Q={{...}}' for "
                             f"segment {k - 1}: the deck's format changed")
        q = cap.match(body[i]).group(1)
        body[i] = f"C{k} v{k} ret Q={{v(bdw{k})*({q})}}"
        add += ["* segment's active fraction after clearing, and the patch's charge leaving through no wire"]
        add += wrap(f"Vbdw{k} bdw{k} 0 {w_pwl}") + wrap(f"Vbdr{k} bdr{k} 0 {d_pwl}")
        add.append(f"Bbdp{k} ret v{k} I={{v(bdr{k})*({q})}}")
        iv = next((i for i, ln in enumerate(body) if ln.startswith("Bvsq ")), None)
        sq = f"v(v{k},ret)*v(v{k},ret)"
        if iv is None or sq not in body[iv]:
            raise SpiceError(f"the exported subckt's Bvsq has no term {sq}: the deck's format changed")
        body[iv] = body[iv].replace(sq, f"v(bdw{k})*{sq}")
    rest = lines[ends:]
    tran = next(i for i, ln in enumerate(rest) if ln.startswith(".tran "))
    h_win = (t1 - t0) / WINDOW_STEPS
    clock = [t0 + m * h_win for m in range(WINDOW_STEPS + 1)]
    clk = ["* a clock of breakpoints through the window: ngspice's largest step there"]
    clk += wrap("Vbdclk bdclk 0 PWL(" + " ".join(f"{_f(t)} {m % 2}" for m, t in enumerate(clock)) + ")")
    n_out = st.output_points or scene.analysis.output_points
    h = st.max_step_s or t1 / 10000.0
    rest[tran:tran + 1] = clk + [f".tran {_f((t1 - t0) / (n_out - 1))} {_f(t1)} {_f(t0)} {_f(h)} uic"]
    return "\n".join(body + add + rest) + "\n"


# -- the cross-check ----------------------------------------------------------------------------------------
@dataclass
class SpikeCrossCheck:
    """dynsim and ngspice on one spike's window, at ngspice's time points."""

    time_s: np.ndarray
    current_dynsim_A: np.ndarray
    current_ngspice_A: np.ndarray
    segment_voltage_dynsim_V: np.ndarray
    segment_voltage_ngspice_V: np.ndarray
    spike: dict
    window_s: tuple[float, float]
    gate_edge_s: float
    away_mask: np.ndarray  # points farther than ten gate edges from every replayed instant
    dynsim_wall_time_s: float
    ngspice_wall_time_s: float

    @staticmethod
    def _dev(a, b, keep) -> float:
        return float(np.max(np.abs(a[keep] - b[keep])) / max(np.ptp(a), 1e-300))

    def summary(self) -> dict:
        every = np.ones(len(self.time_s), bool)
        i = (self.current_dynsim_A, self.current_ngspice_A)
        v = (self.segment_voltage_dynsim_V, self.segment_voltage_ngspice_V)
        return {
            "max_rel_dev_current": self._dev(*i, every),
            "max_rel_dev_segment_voltage": self._dev(*v, every),
            "max_rel_dev_current_away_from_edges": self._dev(*i, self.away_mask),
            "max_rel_dev_segment_voltage_away_from_edges": self._dev(*v, self.away_mask),
            "current_swing_A": float(np.ptp(self.current_dynsim_A)),
            "segment_voltage_swing_V": float(np.ptp(self.segment_voltage_dynsim_V)),
            "points_compared": int(len(self.time_s)),
            "points_away_from_edges": int(np.count_nonzero(self.away_mask)),
            "window_start_s": self.window_s[0], "window_end_s": self.window_s[1],
            "spike_time_s": self.spike["time_s"], "spike_segment": int(self.spike["segment"]),
            "opening_time_s": self.spike["opening_time_s"], "gate_edge_s": self.gate_edge_s,
            "dynsim_wall_time_s": self.dynsim_wall_time_s, "ngspice_wall_time_s": self.ngspice_wall_time_s,
        }


def crosscheck_spike(scene: Scene, spike_index: int = 0, window_s: float | None = None,
                     settings: SpiceSettings | None = None, gate_edge_s: float = SPIKE_GATE_EDGE_S,
                     timeout_s: float = 300.0, channel_resistance_ohm: float | None = None) -> SpikeCrossCheck:
    """dynsim (breakdown enabled) against ngspice on :func:`spike_deck` over the window of spike
    ``spike_index``: the terminal current and the spike segment's voltage.

    dynsim runs the scene for its spike table, ngspice runs the deck, dynsim runs again to the window's end
    returning its solution at ngspice's time points (its spikes in the window are checked to be the same).
    ``summary()`` gives ``max |dynsim - ngspice| / (max - min)`` of dynsim's trace over the window, everywhere
    and farther than ten gate edges from every replayed instant. ``channel_resistance_ohm`` overrides the
    deck's channels only (a planted bug)."""
    from ..simulation import Simulation

    if scene.analysis.kind != "transient":
        raise SceneError("analysis.kind", scene.analysis.kind, "'transient' (a spike is a transient)")
    if scene.breakdown is None:
        raise SceneError("breakdown.enabled", False, "true (the cross-check replays a logged spike)")
    sim = Simulation(scene)
    first = sim.run()
    sp = _spike(first, spike_index)
    t0, t1 = spike_window(first, spike_index, window_s)
    deck = spike_deck(scene, first, spike_index, window_s, settings, gate_edge_s, channel_resistance_ohm)
    ng = run_ngspice(deck, timeout_s=timeout_s)
    tran = ng.plot("Transient")
    t_ng = np.asarray(tran["time"], float)
    keep = (t_ng >= t0) & (t_ng <= t1)
    t_ng = t_ng[keep]
    k = int(sp["segment"]) + 1
    i_ng = -np.asarray(tran["i(vsrc)"], float)[keep]
    v_ng = np.asarray(tran[f"v(xdea.v{k})"], float)[keep]
    t_start = time.perf_counter()
    res = sim.run(output_times=t_ng[(t_ng > 0.0) & (t_ng < t1)], t_end=t1)
    dyn_wall = time.perf_counter() - t_start
    again = [s for s in _spikes(res) if s["time_s"] < t1]
    logged = [s for s in _spikes(first) if s["time_s"] < t1]
    if len(again) != len(logged) or any(abs(a["time_s"] - b["time_s"]) > 1e-9 * max(b["time_s"], 1e-300)
                                        for a, b in zip(again, logged)):
        raise SpiceError("dynsim's second run (at ngspice's time points) broke down at other instants than the first")
    i_d = np.interp(t_ng, res.t, res["current_A"])
    v_d = np.interp(t_ng, res.t, res.segment_voltages_V()[:, k - 1])
    instants = sorted({t for s in logged for t in (s["time_s"], s["time_s"] + s["opening_time_s"])
                       if math.isfinite(t)})
    inst = np.array(instants)
    j = np.searchsorted(inst, t_ng)
    near = np.minimum(np.abs(t_ng - inst[np.maximum(j - 1, 0)]), np.abs(t_ng - inst[np.minimum(j, len(inst) - 1)]))
    away = near > 10.0 * gate_edge_s
    return SpikeCrossCheck(t_ng, i_d, i_ng, v_d, v_ng, sp, (t0, t1), gate_edge_s, away, dyn_wall, ng.wall_time_s)
