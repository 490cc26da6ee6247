"""SPICE export and the ngspice cross-check (ngspice really runs; .ci/run installs it)."""

import re
from pathlib import Path

import numpy as np
import pytest

from dynsim import SpiceError, builtin
from dynsim.analysis.crosscheck import crosscheck
from dynsim.linearize import linearize
from dynsim.plan import planned_system
from dynsim.simulation import Simulation
from dynsim.spice.export import export_netlist, small_signal_deck, subckt_name, subckt_text
from dynsim.spice.ngspice import run_ngspice

from test_electrode_line import clamped, line_RC

NETLISTS = Path(__file__).parent.parent / "netlists"
TRANSIENT = [n for n in builtin.names() if builtin.load(n).analysis.kind == "transient"]


@pytest.mark.parametrize("name", TRANSIENT)
def test_ida_and_ngspice_agree_on_every_example_scene(name):
    c = crosscheck(builtin.load(name))
    assert c.max_rel_dev_stretch < 1e-3, c.summary()
    assert c.max_rel_dev_current < 1e-2, c.summary()
    assert len(c.time_s) > 500


_NUM = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _same_netlist(a: str, b: str) -> bool:
    """Equal up to the last digits of the numbers (1e-9 relative)."""
    if _NUM.sub("#", a) != _NUM.sub("#", b):
        return False
    x = np.array([float(v) for v in _NUM.findall(a)])
    y = np.array([float(v) for v in _NUM.findall(b)])
    return x.shape == y.shape and np.allclose(x, y, rtol=1e-9, atol=0)


@pytest.mark.parametrize("name", TRANSIENT)
def test_committed_netlists_match_fresh_exports(name):
    committed = (NETLISTS / f"{name}.cir").read_text()
    fresh = export_netlist(builtin.load(name))
    assert _same_netlist(committed.strip(), fresh.strip()), \
        f"netlists/{name}.cir drifted: regenerate with `dynsim netlist {name} -o netlists/{name}.cir`"


def test_clamped_admittance_urc_ladder_and_closed_form_agree():
    from dynsim.analysis.crosscheck import urc_check

    sc = clamped(64)
    s = planned_system(sc)
    R, C = line_RC(s)
    fc = 1 / (2 * np.pi * R * C)
    u = urc_check(sc, fc / 100, fc * 30)
    assert u.R_ohm == pytest.approx(R) and u.C_F == pytest.approx(C)
    dev = u.max_rel_dev()
    assert dev["urc_vs_line"] < 2e-3 and dev["ladder_vs_line"] < 2e-3 and dev["ladder_vs_urc"] < 3e-3
    # the exported deck's .ac about its operating point is the same ladder
    ac = run_ngspice(small_signal_deck(s, fc / 100, fc * 30, 10)).plot("AC")
    Y_deck = -ac["i(vsrc)"] / ac["v(tab)"]
    Y_lad2 = linearize(s, 0.0, np.zeros(s.n)).admittance(2 * np.pi * ac["frequency"].real)
    assert np.max(np.abs(Y_deck - Y_lad2) / np.abs(Y_lad2)) < 1e-8


def test_subckt_in_a_user_circuit_matches_dynsim_driven_the_same_way():
    scene = builtin.load("vhb_step").replace(analysis={"t_end_s": 0.03, "segments": 6},
                                             drive={"series_resistance_ohm": 2e4})
    system = planned_system(scene)
    # a user's circuit: their own source, an RC filter, then the actuator behind 20 kOhm, with an ammeter
    deck = f"""user circuit with the dynsim actuator
{subckt_text(system)}
Vuser in 0 DC 0 PWL(0 0 2m 4000 30m 4000)
R1 in f 1k
C1 f 0 100n
R2 f tab 20k
Vmeas tab tab2 DC 0
Xact tab2 0 lam force {subckt_name(scene)}
Vforce force 0 DC 0
.options reltol=1e-7 abstol=1e-15 vntol=1e-9 chgtol=1e-18
.tran 10u 30m 0 5u uic
.end
"""
    ng = run_ngspice(deck).plot("Transient")
    t, v_f = ng["time"], ng["v(f)"]
    # dynsim: the same Thevenin drive, the filter node voltage behind the same 20 kOhm
    keep = np.r_[True, np.diff(t) > 1e-12]
    twin = scene.replace(drive={"waveform": "pwl", "times_s": list(t[keep]), "voltages_V": list(v_f[keep])},
                         analysis={"rtol": 1e-7})
    r = Simulation(twin).run(output_times=t[keep])
    tk = t[keep]
    lam_d, i_d = np.interp(tk, r["time_s"], r["stretch"]), np.interp(tk, r["time_s"], r["current_A"])
    lam_n, i_n = ng["v(lam)"][keep], ng["i(vmeas)"][keep]
    assert np.max(np.abs(lam_d - lam_n)) / np.ptp(lam_d) < 1e-3
    assert np.max(np.abs(i_d - i_n)) / np.max(np.abs(i_d)) < 1e-2
    assert np.ptp(lam_d) > 1e-3  # it really moved


@pytest.mark.parametrize("drive, block", [({"waveform": "function", "function": "math:sin"}, "drive"),
                                          ({"current_limit_A": 1e-3}, "drive")])
def test_block_spice_cannot_express_raises_naming_it(drive, block):
    scene = builtin.load("vhb_sine").replace(drive=drive)
    with pytest.raises(SpiceError, match=f"block '{block}'"):
        export_netlist(scene)


def test_netlist_cli_writes_deck_and_subckt(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "x.cir"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "netlist", "cnt_multilayer", "-o", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    text = out.read_text()
    assert ".subckt dea_cnt_multilayer tab ret lam force" in text and ".tran" in text
    sub = tmp_path / "s.cir"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "netlist", "cnt_multilayer", "-o", str(sub), "--subckt"],
                       capture_output=True, text=True)
    assert p.returncode == 0 and ".tran" not in sub.read_text() and ".ends" in sub.read_text()


def test_crosscheck_cli_summary(tmp_path):
    import json
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "crosscheck", "vhb_pull_in", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())["crosscheck"]
    assert s["max_rel_dev_stretch"] < 1e-3 and s["max_rel_dev_current"] < 1e-2
    assert s["ngspice_wall_time_s"] > 0 and s["dynsim_wall_time_s"] > 0 and "reltol" in s["ngspice_settings"]
    assert (tmp_path / "crosscheck.png").exists()


def test_ngspice_errors_are_surfaced():
    with pytest.raises(SpiceError, match="(?i)error|unknown|aborted|singular"):
        run_ngspice("broken deck\nV1 a 0 DC 1\nQbogus a b c nomodel\n.tran 1u 1m\n.end\n")


def test_ngspice_result_has_dynsim_output_names():
    from dynsim.spice.export import transient_deck
    from dynsim.spice.ngspice import SpiceResult

    sc = builtin.load("vhb_pull_in").replace(analysis={"t_end_s": 2e-4})
    s = planned_system(sc)
    res = SpiceResult(run_ngspice(transient_deck(s)).plot("Transient"), s.N, True)
    r = Simulation(sc).run()
    for name in res.available():
        assert name in r.available() or name == "time_s"
        assert np.all(np.isfinite(res[name]))
    # the source and tab voltages are related through the series resistance by the current
    R_s = sc.drive.series_resistance_ohm
    assert np.allclose(res["source_voltage_V"] - res["terminal_voltage_V"], R_s * res["current_A"], rtol=1e-6, atol=1e-6)
