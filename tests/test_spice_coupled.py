"""The drive circuit and the actuator as one ngspice deck (issue 10 item 7; docs/spice.md, "Drive circuits in
ngspice"): the buck-boost charging a VHB film, ngspice replaying dynsim's switching instants."""

import tomllib
from pathlib import Path

import pytest

from dynsim.errors import SceneError
from dynsim.scene import Scene
from dynsim.spice.coupled import coupled_deck, crosscheck_driver
from dynsim.spice.export import subckt_name

SCENES = Path(__file__).resolve().parents[1] / "dynsim" / "scenes"
T_END_S = 4e-4  # the reference ramp reaches 25 V at 0.1 ms: about 120 switching cycles follow


def buck_boost_vhb() -> Scene:
    """vhb_step's film (VHB 4910, prestretch 3, carbon grease) behind the buck-boost preset instead of [drive]."""
    data = tomllib.loads((SCENES / "vhb_step.toml").read_text())
    data.pop("drive")
    data["driver"] = {"topology": "buck_boost"}
    data["analysis"] = {"kind": "transient", "t_end_s": T_END_S, "segments": 2, "rtol": 1e-7}
    return Scene.from_dict(data)


def test_coupled_deck_instantiates_the_actuator_subckt_in_the_circuit():
    scene = buck_boost_vhb()
    deck = coupled_deck(scene, T_END_S, {"S1": [(0.0, False), (1e-4, True)], "S2": [(0.0, False)]})
    name = subckt_name(scene)
    assert f".subckt {name} tab ret lam force" in deck
    assert f"XDEA tab 0 lam force {name}" in deck.splitlines()
    assert "pivrel=1e-12" in deck and "reltol=1e-07" in deck and deck.rstrip().endswith(".end")
    with pytest.raises(SceneError, match="t_end_s"):
        coupled_deck(scene, -1.0)
    with pytest.raises(SceneError, match="driver.topology"):
        coupled_deck(scene.replace(driver={"topology": ""}), T_END_S)


def test_ngspice_replaying_the_switching_log_agrees_with_dynsim_on_tab_voltage_and_inductor_current():
    """Issue 10: the tab voltage and the inductor current within 1e-3 of their swings, at every ngspice time
    point (gate edges of 1e-11 s, three orders below the shortest on-phase of about 20 ns)."""
    cc = crosscheck_driver(buck_boost_vhb(), T_END_S)
    s = cc.summary()
    assert s["switching_instants"] >= 100  # tens of switching cycles, each with an on-phase and a return
    assert s["tab_voltage_swing_V"] > 100.0 and s["inductor_current_swing_A"] > 1e-3  # the driver charges
    assert s["max_rel_dev_tab_voltage"] < 1e-3, s
    assert s["max_rel_dev_inductor_current"] < 1e-3, s


def test_closed_loop_hysteresis_comparator_agrees_with_ngspice():
    """Closed loop where ngspice can express the controller (issue 10 item 7): a hysteretic buck whose S switch
    closes while the tab lags the reference by more than VT + VH and opens below VT - VH, on the VHB film;
    ngspice runs its own switch, nothing replayed. The switch-on instants agree within 30 ns (ngspice's own
    step error: 256 ns at a 2 ns maximum step, 42 ns at 0.5 ns over 25 pulses; dynsim at rtol 1e-8)."""
    import numpy as np

    from dynsim.scene import Scene
    from dynsim.simulation import Simulation
    from dynsim.spice.coupled import coupled_deck
    from dynsim.spice.ngspice import run_ngspice

    net = ("VST st 0 DC 2000\nVREF ref 0 PWL(0 0 150u 1500)\nS1 st x ref tab SWC\nD1 0 x DFW\n"
           "L1 x tab 10m RSER=5\nXDEA tab 0 dea\n.model SWC SW(VT=20 VH=10 RON=2 ROFF=1e10)\n"
           ".model DFW D(VF=1 RON=2 GOFF=1e-10 VSMOOTH=0)\n")
    t_end = 6e-5
    sc = Scene.from_dict({
        "device": {"mode": "equibiaxial", "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"preset": "VHB4910_Wang2016"},
        "electrodes": {"preset": "carbon_grease", "sheet_resistance_ohm_per_sq": 100.0},
        "load": {"prestretch": 3.0}, "circuit": {"netlist": net},
        "analysis": {"kind": "transient", "t_end_s": t_end, "segments": 2, "rtol": 1e-8}})
    sim = Simulation(sc)
    r = sim.run()
    on_dynsim = np.array([t for t, on in r.solution.switch_log["S1"] if on and t > 0])
    tran = run_ngspice(coupled_deck(sim.system, t_end, {}, max_step_s=5e-10, probes=("v(tab)", "v(ref)"))
                       ).plot("Transient")
    t = np.asarray(tran["time"].real)
    d = np.asarray(tran["v(ref)"].real - tran["v(tab)"].real)
    level = 29.999  # ngspice's switch turns on within 1e-4 V of VT + VH = 30 V
    up = np.nonzero((d[1:] > level) & (d[:-1] <= level))[0]
    on_ngspice = t[up] + (level - d[up]) / (d[up + 1] - d[up]) * (t[up + 1] - t[up])
    assert len(on_dynsim) == len(on_ngspice) >= 4
    assert np.max(np.abs(on_dynsim - on_ngspice)) < 30e-9
