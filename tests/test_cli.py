"""The command line on the built-in scenes: files written, the seed's instability reproduced."""

import json
import math
import subprocess
import sys

import numpy as np

from dynsim import builtin


def run(*args):
    return subprocess.run([sys.executable, "-m", "dynsim.cli", *args], capture_output=True, text=True)


def test_scenes_lists_builtin_scenes():
    p = run("scenes")
    assert p.returncode == 0
    for name in builtin.names():
        assert name in p.stdout
    assert "seed_emi" in p.stdout


def test_help_explains_options():
    p = run("run", "--help")
    assert p.returncode == 0 and "--out" in p.stdout and "status 2" in p.stdout


def test_run_seed_emi_writes_summary_csv_and_plots(tmp_path):
    p = run("run", "seed_emi", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    emi = summary["emi"]
    assert set(emi) >= {"voltage_V", "stretch", "nominal_field_V_per_m", "phi_nondim"}
    assert abs(emi["stretch"] - 4 ** (1 / 6)) < 1e-8
    assert abs(emi["phi_nondim"] - 0.6874) < 1e-4
    H = summary["parameters"]["device"]["layer_thickness_m"]
    assert math.isclose(emi["nominal_field_V_per_m"], emi["voltage_V"] / H, rel_tol=1e-12)
    curve = np.genfromtxt(tmp_path / "curve.csv", delimiter=",", names=True)
    assert "voltage_V" in curve.dtype.names and "stretch" in curve.dtype.names
    assert curve["voltage_V"].max() <= 2 * emi["voltage_V"] * (1 + 1e-9)
    for png in ("stretch_vs_voltage.png", "blocking_stress.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"


def test_monotonic_scene_reports_null_emi(tmp_path):
    p = run("run", "pure_shear_silicone", "--out", str(tmp_path), "--no-plots")
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["emi"] is None


def test_docs_scene_table_is_current():
    from pathlib import Path

    p = run("keys", "--markdown")
    assert p.returncode == 0
    doc = (Path(__file__).parent.parent / "docs" / "scenes.md").read_text()
    assert p.stdout.strip() in doc, "docs/scenes.md is stale: regenerate it with `dynsim keys --markdown`"


def test_run_transient_writes_timeseries_energy_and_solver(tmp_path):
    p = run("run", "cnt_multilayer", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["energy"]["relative_residual"] < 1e-4
    assert set(s["energy"]) >= {"source_energy_J", "electrostatic_change_J", "elastic_change_J", "kinetic_change_J",
                                "electrode_dissipation_J", "viscous_dissipation_J", "work_on_load_J"}
    assert s["solver"]["steps"] > 0 and s["solver"]["wall_time_s"] > 0
    assert set(s["solver"]) >= {"residual_evaluations", "jacobian_evaluations"}
    ts = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    assert {"time_s", "stretch", "current_A", "terminal_voltage_V"} <= set(ts.dtype.names)
    assert np.all(np.isfinite(ts["current_A"]))
    assert s["outputs"]["stretch"]["max"] >= ts["stretch"].max() - 1e-9
    assert (tmp_path / "timeseries.png").read_bytes()[:4] == b"\x89PNG"


def test_run_pull_in_reports_event(tmp_path):
    p = run("run", "vhb_pull_in", "--out", str(tmp_path), "--no-plots")
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stopped_early"] and s["events"][0]["name"] == "pull_in"
    assert s["events"][0]["time_s"] < 1e-3 and s["events"][0]["stretch"] > 1.0


def test_bias_beyond_instability_is_a_scene_error_and_writes_nothing(tmp_path):
    from dynsim import builtin as b

    text = b.path("vhb_small_signal").read_text().replace("bias_V = 2000.0", "bias_V = 60000.0")
    scene_file = tmp_path / "s.toml"
    scene_file.write_text(text)
    out = tmp_path / "out"
    p = run("run", str(scene_file), "--out", str(out))
    assert p.returncode == 2 and "drive.bias_V" in p.stderr and "instability" in p.stderr
    assert not out.exists()


def test_frequency_jobs_write_the_frequency_summary(tmp_path):
    """small_signal and blocking jobs: summary key 'frequency' with f_Hz, magnitudes and phases, and for
    blocking the DC force and the -3 dB bandwidth (which the RC-line estimate must match within 2 %)."""
    p = run("run", "vhb_small_signal", "--out", str(tmp_path / "ss"), "--no-plots")
    assert p.returncode == 0, p.stderr
    fr = json.loads((tmp_path / "ss" / "summary.json").read_text())["frequency"]
    assert len(fr["f_Hz"]) == 200 and len(fr["stretch"]["magnitude"]) == 200
    assert fr["bias_V"] == 2000.0 and fr["operating_stretch"] > 3.0
    p = run("run", "cnt_blocking", "--out", str(tmp_path / "bl"), "--no-plots")
    assert p.returncode == 0, p.stderr
    b = json.loads((tmp_path / "bl" / "summary.json").read_text())["frequency"]
    assert b["blocking_force_dc_N"] > 0 and b["bandwidth_3db_Hz"] > 0
    assert abs(b["bandwidth_3db_Hz"] / b["line_rc_bandwidth_3db_Hz"] - 1) < 0.02
    assert abs(b["large_signal"]["magnitude"][0] - 1) < 0.01  # normalized to DC


def test_large_signal_job_reports_harmonics_and_convergence(tmp_path):
    from dynsim import builtin as b

    text = b.path("vhb_small_signal").read_text().replace('kind = "small_signal"', 'kind = "large_signal"')
    text = text.replace("f_start_Hz = 1.0", "f_start_Hz = 50.0").replace("f_stop_Hz = 1e4", "f_stop_Hz = 500.0")
    text += "large_signal_points = 2\n"
    scene_file = tmp_path / "ls.toml"
    scene_file.write_text(text)
    p = run("run", str(scene_file), "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    fr = json.loads((tmp_path / "out" / "summary.json").read_text())["frequency"]
    rows = fr["harmonics"]["stretch"]
    assert len(rows) == 2 and all(r["converged"] and r["periods"] >= 2 for r in rows)
    # 20 V on 2 kV: the second harmonic is about a hundredth of the first, or less
    assert all(r["harmonic_magnitudes"][1] < 0.05 * r["harmonic_magnitudes"][0] for r in rows)
    assert (tmp_path / "out" / "hysteresis_loops.png").exists()
