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
