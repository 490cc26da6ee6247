"""The energy ledger is as accurate as the states (issue 13 item 6; docs/ledger.md).

A damped film driven by a 10 kHz sine on a 500 V bias through 1 kohm, over 100 periods: the source cycles
about 30 x the energy it delivers each period, the case in which the quadrature of ``v_s i0`` drifted (its
source energy was 5.4e-5 off at rtol 1e-6 while the dissipations were 1e-7 off). Every term is checked
against the same scene at rtol 1e-10, at the end and at every row, on both solve paths, and the residual must
close at the tolerance asked for, falling with it.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynsim.simulation import Simulation

from stress_cases import _film

REF_RTOL = 1e-10
T_END = 0.01  # 100 periods
TIMES = np.linspace(0.0, T_END, 21)
FILM = _film(drive={"waveform": "sine", "amplitude_V": 500.0, "bias_V": 500.0, "frequency_Hz": 1e4},
             membrane={"damping_Pa_s": 5.0}, analysis={"t_end_s": T_END, "segments": 1})
TERMS = ("source_energy_J", "source_resistance_dissipation_J", "electrode_dissipation_J",
         "damping_dissipation_J", "electrostatic_change_J", "kinetic_change_J")


def _run(rtol: float, solver: str | None = None):
    sim = Simulation(FILM.replace(analysis={"rtol": rtol}))
    r = sim.run(output_times=TIMES, solver=solver)
    assert sim.plan.source_energy == "by_parts"  # the feed's time constant (0.14 us) is far below the drive's
    return r.ledger(), sim.system.ledger_series(r.t, r.solution.y, "by_parts")


@pytest.fixture(scope="module")
def reference():
    led, series = _run(REF_RTOL)
    assert led["relative_residual"] < 1e-8, led  # the reference itself closes
    return led, series


@pytest.mark.parametrize("rtol, solver", [(1e-4, None), (1e-6, None), (1e-6, "scikit")])
def test_every_ledger_term_is_within_rtol_of_a_tight_run(reference, rtol, solver):
    """Each term within 2 rtol of its own size (measured: at most 0.4 rtol); the reactive source energy
    included, whose quadrature of v_s i0 was 54 rtol off at rtol 1e-6."""
    ref, _ = reference
    led, _ = _run(rtol, solver)
    for k in TERMS:
        assert ref[k] != 0.0, k
        assert abs(led[k] - ref[k]) <= 2.0 * rtol * abs(ref[k]), (k, led[k], ref[k])


def test_the_running_ledger_is_within_rtol_at_every_row(reference):
    """The cumulative terms at 21 rows (the source energy rebuilt from the charge at each row), within 2 rtol
    of the largest term (measured: 0.2 rtol)."""
    ref_led, ref = reference
    _, series = _run(1e-6)
    scale = max(abs(ref_led[k]) for k in TERMS)
    for k in ref:
        assert np.max(np.abs(series[k] - ref[k])) <= 2e-6 * scale, k


def test_the_residual_closes_at_rtol_and_falls_with_it():
    """The relative residual below rtol at every rtol from 1e-4 to 1e-7 (measured 0.12-0.37 rtol; it was 54
    rtol at 1e-6), and 1000 x tighter tolerances close it at least 100 x better."""
    res = {rt: _run(rt)[0]["relative_residual"] for rt in (1e-4, 1e-5, 1e-6, 1e-7)}
    for rt, r in res.items():
        assert r < rt, res
    assert res[1e-7] < 1e-2 * res[1e-4], res


# -- BDF order 1 (docs/ledger.md, "BDF order 1") ---------------------------------------------------------------
ORDER_1_TIMES = np.linspace(0.0, 3e-3, 601)
ORDER_1_FILM = _film(drive={"waveform": "sine", "amplitude_V": 500.0, "bias_V": 500.0, "frequency_Hz": 1e3},
                     membrane={"damping_Pa_s": 5.0}, analysis={"t_end_s": 3e-3})


def _order_run(order: int, rtol: float):
    import warnings

    from dynsim.fidelity import FidelityWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(ORDER_1_FILM.replace(analysis={"max_order": order, "rtol": rtol}))
    warned = any(isinstance(w.message, FidelityWarning) and "analysis.max_order = 1" in str(w.message)
                 for w in caught)
    return sim.run(output_times=ORDER_1_TIMES), warned


def test_at_bdf_order_1_the_ledger_is_as_accurate_as_the_states():
    """Backward Euler's global error does not follow rtol (its steps are h ~ rtol**1/2): at order 1 the stretch
    and the ledger are both many rtol off, by about as much (measured 20 and 31 rtol at 1e-4, 220 and 340 at
    1e-6), and both grow as rtol**-1/2 (x 10 over two decades); the plan warns. At order 2 both are within a few
    rtol (measured 0.9-5.4), and it does not warn."""
    ref, _ = _order_run(5, 1e-10)

    def errors(order, rtol):
        r, warned = _order_run(order, rtol)
        stretch = float(np.max(np.abs(r["stretch"] - ref["stretch"])) / np.ptp(ref["stretch"])) / rtol
        return stretch, r.ledger()["relative_residual"] / rtol, warned

    s4, l4, w4 = errors(1, 1e-4)
    s6, l6, w6 = errors(1, 1e-6)
    assert w4 and w6
    for s, led in ((s4, l4), (s6, l6)):
        assert s > 10.0 and led > 10.0, (s, led)
        assert 1 / 3 < led / s < 3.0, (s, led)  # the ledger tracks the states' error
    assert 5.0 < s6 / s4 < 20.0 and 5.0 < l6 / l4 < 20.0, (s4, s6, l4, l6)  # rtol**-1/2: 10 over two decades
    s2, l2, w2 = errors(2, 1e-6)
    assert not w2
    assert s2 < 10.0 and l2 < 10.0, (s2, l2)
