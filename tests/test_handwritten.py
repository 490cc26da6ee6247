"""The benchmark's hand-written model (benchmarks/handwritten.py: MODEL.md's equations on scikit-sundae, no
dynsim code) computes dynsim's physics: on both benchmark scenes its stretch and terminal current agree with
dynsim's tight solution to 1e-6 of the stretch swing and of the current's AC amplitude. Two independent
implementations of the film, the branches, the inertia, the ladder with its sheet-resistance law and the drive
can only agree that closely if both implement the same equations: a wrong convention (the half first link, the
Gent lock, the percolation law's reference state, the Maxwell stress) moves them apart by 1e-4 or more. The
hand-written model is also the peer of the speed targets, so this is what makes those ratios fair."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import handwritten as H  # noqa: E402
from reference import reference_scene  # noqa: E402

from dynsim import builtin  # noqa: E402
from dynsim.simulation import Simulation  # noqa: E402

N, POINTS = 16, 2001
EVENTS_OFF = {"pull_in": "off", "gent_lock": "off", "percolation_loss": "off"}


def dynsim_scene(name: str, rtol: float):
    sc = reference_scene(N, rtol) if name == "reference" else builtin.load(name).replace(events=EVENTS_OFF)
    return sc.replace(analysis={"segments": N, "rtol": rtol, "output_points": POINTS, "output_grid": "uniform",
                                "ledger": False})


@pytest.mark.parametrize("name", ["reference", "vhb_sine"])
@pytest.mark.parametrize("linsolver", ["dense", "band"])
def test_handwritten_model_agrees_with_dynsim(name, linsolver):
    res = Simulation(dynsim_scene(name, 1e-11)).run()
    t, lam_ref, i_ref = res.t, res["stretch"], res["current_A"]
    act = H.ACTUATORS[name](N)
    assert act.t_end == pytest.approx(t[-1])
    t_h, lam, i, _ = H.run(act, 1e-10, t, linsolver)
    np.testing.assert_array_equal(t_h, t)
    late = t >= 0.2 * t[-1]  # after the switch-on transient
    e_lam = np.max(np.abs(lam - lam_ref)) / np.ptp(lam_ref)
    e_i = np.max(np.abs(i - i_ref)[late]) / (0.5 * np.ptp(i_ref[late]))
    assert e_lam < 1e-6 and e_i < 1e-6, (e_lam, e_i)
    assert np.ptp(lam_ref) > 1e-3  # the film moves: agreement on a stretch that stood still would prove nothing
