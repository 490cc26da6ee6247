"""SPICE export and the ngspice cross-check (ngspice really runs; .ci/run installs it)."""

import re
from pathlib import Path

import numpy as np
import pytest

from dynsim import SpiceError, builtin
from dynsim.analysis.crosscheck import crosscheck
from dynsim.linearize import linearize
from dynsim.plan import planned_system
from dynsim.scene import Scene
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


# every block and load the exporter writes, beyond the example scenes (short runs, coarse ngspice steps)
BLOCK_VARIANTS = {
    "ideal electrodes, spring, mass, true stress": dict(
        electrodes={"sheet_resistance_ohm_per_sq": 0.0}, analysis={"segments": 1},
        load={"prestretch": None, "spring_N_per_m": 50.0, "mass_kg": 1e-3, "true_stress_Pa": 2e3}),
    "pure shear, percolation with memory, stiff electrodes, coverage, Gent branch": dict(
        device={"mode": "pure_shear"},
        electrodes={"preset": "cnt_mat", "sheet_resistance_ohm_per_sq": 1e5, "thickness_m": 1e-6,
                    "shear_modulus_Pa": 1e6, "capacitance_factor": 0.9},
        elastomer={"branches": [{"shear_modulus_Pa": 2e4, "relaxation_time_s": 0.01, "lock_Jm": 80.0},
                                {"shear_modulus_Pa": 1e4, "relaxation_time_s": 0.1}]}),
    "quasi-static damped, dead load, lumped line": dict(
        membrane={"inertia": False, "damping_Pa_s": 5.0}, load={"prestretch": None, "dead_load_N": 0.5},
        analysis={"segments": 1, "electrode_model": "lumped"}),
    "quasi-static algebraic": dict(membrane={"inertia": False}),
    "prescribed stretch history": dict(load={"kind": "prescribed", "prestretch": None, "times_s": [0, 3e-3, 6e-3],
                                             "stretches": [1.5, 1.8, 1.6]}),
}


@pytest.mark.parametrize("variant", BLOCK_VARIANTS)
def test_ida_and_ngspice_agree_on_every_block_the_export_writes(variant):
    from dynsim.spice.export import SpiceSettings

    scene = builtin.load("vhb_step").replace(analysis={"t_end_s": 6e-3, "segments": 4}).replace(
        **BLOCK_VARIANTS[variant])
    c = crosscheck(scene, settings=SpiceSettings(max_step_s=1e-5))
    assert c.max_rel_dev_stretch < 1e-3, c.summary()
    assert c.max_rel_dev_current < 1e-2, c.summary()


_NUM = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _same_netlist(a: str, b: str) -> bool:
    """Equal up to the last digits of the numbers (1e-9 relative)."""
    if _NUM.sub("#", a) != _NUM.sub("#", b):
        return False
    x = np.array([float(v) for v in _NUM.findall(a)])
    y = np.array([float(v) for v in _NUM.findall(b)])
    return x.shape == y.shape and np.allclose(x, y, rtol=1e-9, atol=0)


@pytest.mark.parametrize("name", builtin.names())
def test_committed_netlists_match_fresh_exports(name):
    committed = (NETLISTS / f"{name}.cir").read_text()
    fresh = export_netlist(builtin.load(name))
    assert _same_netlist(committed.strip(), fresh.strip()), \
        f"netlists/{name}.cir drifted: regenerate with `dynsim netlist {name} -o netlists/{name}.cir`"


def test_committed_subckt_matches_a_fresh_export():
    committed = (NETLISTS / "vhb_sine.subckt.cir").read_text()
    fresh = subckt_text(planned_system(builtin.load("vhb_sine")))
    assert _same_netlist(committed.strip(), fresh.strip()), \
        "netlists/vhb_sine.subckt.cir drifted: regenerate with `dynsim netlist vhb_sine --subckt -o ...`"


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


# -- the parameterised subckt in a user's circuit (issue 9 item 12) -------------------------------------------
def _with_x_line(deck: str, overrides: dict) -> str:
    """The deck with parameters given on its actuator's X line (continued over short lines)."""
    x = next(ln for ln in deck.splitlines() if ln.startswith("Xdea "))
    extra = "\n".join(f"+ {k}={v!r}" for k, v in overrides.items())
    return deck.replace(x, f"{x}\n{extra}")


def test_user_deck_with_x_line_parameters_and_an_open_force_pin_matches_dynsim(tmp_path):
    # netlists/user_deck_vhb.cir as a user runs it: its own source and series resistor, .include of the
    # committed subckt, layers=2 H=0.8e-3 on the X line, the force pin left open
    for f in ("user_deck_vhb.cir", "vhb_sine.subckt.cir"):
        (tmp_path / f).write_text((NETLISTS / f).read_text())
    deck = (tmp_path / "user_deck_vhb.cir").read_text()
    assert re.search(r"^Xact tab 0 lam force dea_vhb_sine layers=2 H=0.8e-3$", deck, re.M)
    assert not re.search(r"^[^*].*\bforce\b", deck.replace("Xact tab 0 lam force", ""), re.M)  # pin open
    ng = run_ngspice(deck, keep_dir=tmp_path).plot("Transient")
    t = ng["time"]
    twin = builtin.load("vhb_sine").replace(
        device={"layers": 2, "layer_thickness_m": 0.8e-3},
        drive={"waveform": "pwl", "times_s": [0.0, 2e-3, 40e-3], "voltages_V": [0.0, 3e3, 3e3], "bias_V": 0.0,
               "series_resistance_ohm": 47e3},
        analysis={"t_end_s": 40e-3, "rtol": 1e-7})
    keep = np.r_[True, np.diff(t) > 1e-12]
    r = Simulation(twin).run(output_times=t[keep])
    lam_d, i_d = (np.interp(t[keep], r["time_s"], r[k]) for k in ("stretch", "current_A"))
    lam_n, i_n = ng["v(lam)"][keep], ng["i(vmeter)"][keep]
    assert np.max(np.abs(lam_d - lam_n)) / np.ptp(lam_d) < 1e-3
    assert np.max(np.abs(i_d - i_n)) / np.max(np.abs(i_d)) < 1e-2
    assert np.ptp(lam_d) > 1e-2  # it really moved


# every parameter of a rich subckt changed on the X line: Gent spring, three branches, one with a lock,
# percolating electrodes with memory, stiff electrodes, partial coverage, damping, prestretch
RICH = {"elastomer": {"preset": "VHB4910_Wang2016",
                      "branches": [{"shear_modulus_Pa": 26.06e3, "relaxation_time_s": 0.6074, "lock_Jm": 60.0},
                                   {"shear_modulus_Pa": 26.53e3, "relaxation_time_s": 6.56},
                                   {"shear_modulus_Pa": 10.83e3, "relaxation_time_s": 0.02}]},
        "electrodes": {"preset": "cnt_mat", "sheet_resistance_ohm_per_sq": 1e7, "thickness_m": 2e-6,
                       "shear_modulus_Pa": 5e5, "capacitance_factor": 0.9},
        "membrane": {"damping_Pa_s": 2.0}, "analysis": {"segments": 8}}
CHANGES = {"L0": ("device", "length_m", 0.023), "W0": ("device", "width_m", 0.017),
           "H": ("device", "layer_thickness_m", 0.8e-3), "layers": ("device", "layers", 3),
           "epsr": ("elastomer", "relative_permittivity", 4.1), "mu": ("elastomer", "shear_modulus_Pa", 17e3),
           "Jm": ("elastomer", "lock_Jm", 80.0), "rho": ("elastomer", "density_kg_per_m3", 1200.0),
           "kappa": ("membrane", "kappa", 10.0), "cd": ("membrane", "damping_Pa_s", 5.0),
           "rsq": ("electrodes", "sheet_resistance_ohm_per_sq", 2e7), "dratio": ("electrodes", "density_ratio", 2.5),
           "pexp": ("electrodes", "exponent", 1.4), "kc": ("electrodes", "capacitance_factor", 0.8),
           "tp": ("electrodes", "thickness_m", 3e-6), "mup": ("electrodes", "shear_modulus_Pa", 8e5),
           "lamp": ("load", "prestretch", 2.7)}
BRANCH_CHANGES = {"mu1": (0, "shear_modulus_Pa", 20e3), "tau1": (0, "relaxation_time_s", 0.3),
                  "Jm1": (0, "lock_Jm", 50.0), "mu2": (1, "shear_modulus_Pa", 30e3),
                  "tau2": (1, "relaxation_time_s", 3.0), "mu3": (2, "shear_modulus_Pa", 12e3),
                  "tau3": (2, "relaxation_time_s", 0.05)}


def test_x_line_parameters_give_the_small_signal_response_of_the_changed_scene():
    from dynsim.analysis.frequency import small_signal
    from dynsim.spice.export import subckt_parameters

    scene = builtin.load("vhb_small_signal").replace(**RICH)
    system = planned_system(scene)
    names = {p.name for p in subckt_parameters(system)}
    assert names == set(CHANGES) | set(BRANCH_CHANGES)  # every physical constant is a parameter
    deck = _with_x_line(small_signal_deck(system, 2.0, 3000.0, 8),
                        {k: v[2] for k, v in {**CHANGES, **BRANCH_CHANGES}.items()})
    ac = run_ngspice(deck).plot("AC")
    f = ac["frequency"].real
    changed = scene.to_dict()
    for section, key, value in CHANGES.values():
        changed[section][key] = value
    for k, key, value in BRANCH_CHANGES.values():
        changed["elastomer"]["branches"][k][key] = value
    ss = small_signal(Scene.from_dict(changed), f, ["stretch", "current_A"])
    base = small_signal(scene, f, ["stretch", "current_A"])
    assert np.max(np.abs(ac["v(lam)"] / ss["stretch"].data - 1)) < 1e-6
    assert np.max(np.abs(-ac["i(vsrc)"] / ss["current_A"].data - 1)) < 1e-6
    assert np.min(np.abs(ss["stretch"].data / base["stretch"].data - 1)) > 1e-2  # the changes do matter


def _capacitance(plots, f_Hz: float) -> np.ndarray:
    """Low-frequency capacitance Im(Y)/w of every .ac plot [F]."""
    return np.array([(-p["i(vsrc)"][0] / p["v(tab)"][0] / (2j * np.pi * f_Hz)).real for p in plots
                     if p.name.startswith("AC")])


def _run_control_deck(deck: str, work: Path):
    """ngspice on a deck whose .control block writes out.raw (``-r`` would skip the control block)."""
    import subprocess

    from dynsim.spice.ngspice import ngspice_path
    from dynsim.spice.rawfile import read_raw

    (work / "deck.cir").write_text(deck)
    p = subprocess.run([ngspice_path(), "-b", "deck.cir"], cwd=work, capture_output=True, text=True, timeout=300)
    # batch mode exits 1 after a control block ("no simulations run" for the netlist itself)
    assert (work / "out.raw").exists() and "error" not in (p.stdout + p.stderr).lower(), p.stdout + p.stderr
    return read_raw(work / "out.raw")


def test_capacitance_follows_the_closed_form_with_alterparam_and_x_line_changes(tmp_path):
    # at zero bias the film does not move (the Maxwell stress is quadratic): Y = j w C with
    # C = n eps0 eps_r L0 W0 lam**4 / H (MODEL.md section 1) at w R C ~ 1e-9
    scene = builtin.load("vhb_sine")
    sub = subckt_text(planned_system(scene))
    f = 1e-3
    eps0 = 8.8541878128e-12

    def closed(n=1, H=1e-3, L0=0.02, W0=0.02, epsr=4.8, lam=3.0):
        return n * eps0 * epsr * L0 * W0 * lam**4 / H

    x_line = {"": {}, "layers=2": {"layers": 2}, "H=0.25e-3": {"H": 0.25e-3}, "lamp=2": {"lamp": 2.0},
              "epsr=3 L0=0.01": {"epsr": 3.0, "L0": 0.01}}
    for label, over in x_line.items():
        args = " ".join(f"{k}={v!r}" for k, v in over.items())
        deck = f"C by the X line\n{sub}Vsrc tab 0 DC 0 AC 1\nXdea tab 0 lam force dea_vhb_sine {args}\n" \
               f".ac lin 1 {f} {f}\n.end\n"
        kw = {{"layers": "n", "lamp": "lam"}.get(k, k): v for k, v in over.items()}
        assert _capacitance(run_ngspice(deck).plots, f)[0] == pytest.approx(closed(**kw), rel=1e-9), label
    # ngspice's own sweep: alterparam + reset in a control block, both runs appended to the raw file
    deck = f"""C by alterparam
{sub}Vsrc tab 0 DC 0 AC 1
Xdea tab 0 lam force dea_vhb_sine
.control
set appendwrite
ac lin 1 {f} {f}
write out.raw
alterparam dea_vhb_sine layers=2
reset
ac lin 1 {f} {f}
write out.raw
.endc
.end
"""
    C1, C2 = _capacitance(_run_control_deck(deck, tmp_path), f)
    assert C1 == pytest.approx(closed(), rel=1e-9) and C2 == pytest.approx(closed(n=2), rel=1e-9)


def test_force_pin_is_a_dead_load_in_newtons_and_may_be_left_open():
    from scipy.optimize import brentq

    # an unloaded neo-Hookean equibiaxial film: mu (lam - lam**-5) = F / (W0 n H) at equilibrium (MODEL.md 2, 4)
    scene = builtin.load("seed_emi").replace(analysis={"kind": "transient"})
    sub = subckt_text(planned_system(scene))
    d, mu = scene.device, scene.elastomer.shear_modulus_Pa
    for F, pin in ((0.0, "nc"), (0.3, "f")):
        deck = f"force pin\n{sub}Vsrc tab 0 DC 0\nXdea tab 0 lam {pin} dea_seed_emi\n" \
               + (f"Vf f 0 DC {F}\n" if pin == "f" else "") + ".options reltol=1e-9\n.op\n.end\n"
        lam = run_ngspice(deck).plots[0]["v(lam)"][0]
        s = F / (d.width_m * d.layers * d.layer_thickness_m)
        expected = brentq(lambda x: mu * (x - x**-5) - s, 1.0, 3.0, xtol=1e-15) if F else 1.0
        assert lam == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("name", builtin.names())
def test_subckt_has_short_lines_a_header_and_no_repeated_numbers(name):
    from dynsim.spice.export import LINE_MAX, subckt_parameters

    scene = builtin.load(name)
    system = planned_system(scene)
    text = subckt_text(system)
    lines = text.splitlines()
    assert max(len(ln) for ln in [*lines, *export_netlist(scene).splitlines()]) <= LINE_MAX < 200
    header = [ln for ln in lines if ln.startswith("*")][:40]
    for pin in ("tab", "ret", "lam", "force"):
        assert any(re.match(rf"\*\s+{pin}\s+\S", ln) for ln in header), pin
    opening = " ".join(ln.lstrip("+ ") for ln in lines if ln.startswith((".subckt", "+")) and "params:" in text)
    for p in subckt_parameters(system):  # each parameter named with its unit and default in the header ...
        assert any(re.match(rf"\*\s+{p.name}=\S+\s+\[{re.escape(p.unit)}\]", ln) for ln in header), p.name
        assert f" {p.name}=" in opening  # ... and on the .subckt line
    # in the definitions and expressions (leak resistors aside), every constant of 3 digits or more is written once
    body = "\n".join(ln for ln in text[text.index("\n.param"):].splitlines() if not ln.startswith(("R", "*")))
    numbers = [x for x in _NUM.findall(body) if len(x.strip("-+.0").replace(".", "")) > 2]
    repeated = {x for x in numbers if numbers.count(x) > 1}
    assert not repeated, f"numbers written more than once: {repeated}"
    assert "3.0000000000000004" not in text


# -- complete decks for each analysis (issue 9 item 11) -------------------------------------------------------
def test_small_signal_scene_exports_an_ac_deck_that_matches_small_signal():
    from dynsim.analysis.frequency import small_signal

    scene = builtin.load("vhb_small_signal")  # percolating electrodes with memory: a peak follower at DC
    deck = export_netlist(scene)
    assert ".ac dec" in deck and ".tran" not in deck and "DC 2e3 AC 1" in deck
    ac = run_ngspice(deck).plot("AC")
    f = ac["frequency"].real
    assert f[0] == pytest.approx(scene.analysis.f_start_Hz) and f[-1] == pytest.approx(scene.analysis.f_stop_Hz)
    assert len(f) >= scene.analysis.frequency_points  # at least the scene's grid density
    ss = small_signal(scene, f, ["admittance_S", "stretch"])
    assert np.max(np.abs((-ac["i(vsrc)"] / ac["v(tab)"]) / ss["admittance_S"].data - 1)) < 1e-6
    assert np.max(np.abs(ac["v(lam)"] / ss["stretch"].data - 1)) < 1e-6


def test_blocking_scene_exports_an_ac_deck_whose_clamp_force_is_the_blocked_force():
    from dynsim.analysis.frequency import small_signal

    scene = builtin.load("cnt_blocking")
    ac = run_ngspice(export_netlist(scene)).plot("AC")
    f = ac["frequency"].real
    ss = small_signal(scene, f, ["admittance_S", "blocked_force_N"])
    assert np.max(np.abs((-ac["i(vsrc)"] / ac["v(tab)"]) / ss["admittance_S"].data - 1)) < 1e-6
    # v(react) is the force of the clamp on the film: the film pushes the clamp with its opposite
    assert np.max(np.abs(-ac["v(xdea.react)"] / ss["blocked_force_N"].data - 1)) < 1e-6


def test_quasistatic_scene_exports_a_dc_sweep_along_the_closed_form_curve():
    from dynsim.analysis.quasistatic import solve_quasistatic

    # seed_emi: equibiaxial neo-Hookean, lam**2 - lam**-4 = phi~**2 lam**4 with phi~ = sqrt(eps/mu) V/H (MODEL.md 4)
    scene = builtin.load("seed_emi")
    deck = export_netlist(scene)
    assert ".dc Vsrc 0 " in deck and ".tran" not in deck
    dc = run_ngspice(deck).plot("DC")
    V, lam = dc["v(tab)"], dc["v(lam)"]
    el, H = scene.elastomer, scene.device.layer_thickness_m
    eps = 8.8541878128e-12 * el.relative_permittivity
    phi = np.sqrt((lam**2 - lam**-4) / lam**4) * H * np.sqrt(el.shear_modulus_Pa / eps)
    k = V > 0.01 * V[-1]
    assert np.max(np.abs(phi[k] / V[k] - 1)) < 1e-6
    emi = solve_quasistatic(scene).emi
    assert 0.95 * emi.voltage_V < V[-1] < emi.voltage_V and lam[-1] < emi.stretch  # the whole stable branch


def test_large_signal_scene_cannot_be_exported_and_says_why():
    scene = builtin.load("vhb_small_signal").replace(analysis={"kind": "large_signal"})
    with pytest.raises(SpiceError, match="large-signal.*transient.*small_signal"):
        export_netlist(scene)


def test_netlist_cli_writes_the_deck_of_the_scenes_analysis(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "ss.cir"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "netlist", "vhb_small_signal", "-o", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    text = out.read_text()
    assert ".ac dec" in text and ".tran" not in text
