"""The command line on the built-in scenes: files written, the seed's instability reproduced."""

import datetime
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from dynsim import Scene, builtin
from dynsim.cli import main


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


# -- reproducible summaries, output rules, atomic output (issue 9 items 8 and 11, issue 13 items 1 and 8) -----

SHORT_STEP = builtin.path("vhb_step").read_text().replace("t_end_s = 2.0", "t_end_s = 0.02").replace(
    "segments = 8", "segments = 4") + "\n[outputs]\nplots = false\n"


def cli(argv):
    """``dynsim argv`` in-process: the exit status (an exception escaping main fails the test)."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


def test_summary_reproduces_its_run_bitwise(tmp_path):
    """Run, rebuild the scene from summary.json, run again: the same scene and bitwise the same CSV. The
    Maxwell branches' lock_Jm = inf goes through JSON as "inf"."""
    scene_file = tmp_path / "step.toml"
    scene_file.write_text(SHORT_STEP)
    assert cli(["run", scene_file, "--out", tmp_path / "a"]) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["parameters"]["elastomer"]["branches"][0]["lock_Jm"] == "inf"
    original = Scene.from_toml(scene_file)
    assert Scene.from_dict(summary["parameters"]).to_dict() == original.to_dict()
    assert cli(["run", tmp_path / "a" / "summary.json", "--out", tmp_path / "b"]) == 0
    for name in ("timeseries.csv", "segment_voltages.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    again = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert again["parameters"] == summary["parameters"]
    assert again["provenance"]["source"]["kind"] == "summary"
    assert Scene.from_dict(tomllib.loads(again["provenance"]["source"]["text"])).to_dict() == original.to_dict()


def test_summary_records_versions_date_and_source(tmp_path):
    import numpy, scipy, numba, platform, shutil

    assert cli(["run", "seed_emi", "--out", tmp_path / "o", "--no-plots"]) == 0
    prov = json.loads((tmp_path / "o" / "summary.json").read_text())["provenance"]
    v = prov["versions"]
    assert v["numpy"] == numpy.__version__ and v["scipy"] == scipy.__version__ and v["numba"] == numba.__version__
    assert v["python"] == platform.python_version() and v["scikit-sundae"] and v["dynsim"]
    assert (v["ngspice"] is None) == (shutil.which("ngspice") is None)
    date = datetime.datetime.fromisoformat(prov["date_utc"])
    assert date.utcoffset() == datetime.timedelta(0)
    assert abs((datetime.datetime.now(datetime.timezone.utc) - date).total_seconds()) < 600
    src = prov["source"]
    assert src["kind"] == "builtin" and src["argument"] == "seed_emi"
    assert src["text"] == builtin.path("seed_emi").read_text()
    assert prov["command"] == ["dynsim", "run", "seed_emi", "--out", str(tmp_path / "o"), "--no-plots"]


def test_a_directory_named_like_a_builtin_does_not_shadow_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli(["run", "seed_emi", "--out", "seed_emi"]) == 0
    first = set(os.listdir("seed_emi"))
    assert {"curve.csv", "stretch_vs_voltage.png", "summary.json"} <= first
    # again, now that ./seed_emi exists, and without plots: the folder holds only the new run's files
    assert cli(["run", "seed_emi", "--out", "seed_emi", "--no-plots"]) == 0
    second = set(os.listdir("seed_emi"))
    assert second == {"curve.csv", "blocking.csv", "summary.json"}
    assert json.loads(Path("seed_emi/summary.json").read_text())["files"] == ["blocking.csv", "curve.csv"]
    assert sorted(os.listdir(".")) == ["seed_emi"]  # no temporary or old directory left beside it


def test_netlist_to_standard_output(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli(["netlist", "vhb_sine", "-o", "-"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("* dynsim deck of scene 'vhb_sine'") and ".tran" in out and "Xdea" in out
    assert os.listdir(".") == []
    assert cli(["netlist", "vhb_sine", "-o", "deck.cir"]) == 0
    assert Path("deck.cir").read_text() == out and os.listdir(".") == ["deck.cir"]


def test_out_is_checked_before_the_analysis_runs(tmp_path, capsys):
    """A scene whose error shows only during the analysis (a bias beyond the instability) with an --out that
    is a file: the error names --out, so the output was checked first."""
    bad = Path(__file__).parent / "bad_scenes" / "analysis_bias_beyond_instability.toml"
    existing = tmp_path / "f"
    existing.write_text("x")
    assert cli(["run", bad, "--out", existing]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "drive.bias_V" not in err


def _old_output(tmp_path) -> tuple[Path, dict]:
    out = tmp_path / "out"
    assert cli(["run", "seed_emi", "--out", out, "--no-plots"]) == 0
    return out, {p.name: p.read_bytes() for p in out.iterdir()}


def test_a_failure_while_writing_leaves_the_previous_output(tmp_path, monkeypatch, capsys):
    """Injected failures in the middle of writing (a disk-full error in the plots, an interrupt after a
    truncated CSV): the earlier output is untouched, nothing is left beside it."""
    from dynsim import plots, report

    out, before = _old_output(tmp_path)

    def disk_full(fig, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "save", disk_full)
    assert cli(["run", "seed_emi", "--out", out]) == 1
    assert "No space left" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    monkeypatch.undo()

    real = report.write_csv
    calls = []

    def interrupted(path, columns):
        calls.append(path)
        if len(calls) == 2:  # half of the second file, then the user presses Ctrl-C
            path.write_text("voltage_V,blocking_stress_Pa\n1,2\n")
            raise KeyboardInterrupt
        return real(path, columns)

    monkeypatch.setattr(report, "write_csv", interrupted)
    assert cli(["run", "seed_emi", "--out", out]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(os.listdir(tmp_path)) == ["out"]


def _complete(out: Path, rows: int) -> None:
    """Every file of a finished output is whole: the summary parses and lists them, the CSVs have every row."""
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary["files"]) == sorted(p.name for p in out.iterdir() if p.name != "summary.json")
    for name in summary["files"]:
        if name.endswith(".csv"):
            assert len((out / name).read_text().splitlines()) == rows + 1, name


@pytest.mark.parametrize("earlier", [False, True], ids=["new", "replacing"])
def test_sigterm_while_writing_leaves_the_old_state_or_nothing(tmp_path, earlier):
    """SIGTERM to a real process while it writes a 50,000-row output (9 MB): afterwards --out holds the earlier
    output unchanged (or nothing), or, if the run won the race, the complete new output; never a part."""
    rows = 50_000
    scene_file = tmp_path / "big.toml"
    scene_file.write_text(SHORT_STEP.replace("rtol = 1e-6", f"rtol = 1e-6\noutput_points = {rows}\n"
                                                            'output_grid = "uniform"'))
    out = tmp_path / "out"
    before = _old_output(tmp_path)[1] if earlier else None
    p = subprocess.Popen([sys.executable, "-m", "dynsim.cli", "run", str(scene_file), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        work = [d for d in tmp_path.iterdir() if ".dynsim-tmp-" in d.name]
        if work and (work[0] / "timeseries.csv").exists() and (work[0] / "timeseries.csv").stat().st_size > 10**6:
            p.send_signal(signal.SIGTERM)  # in the middle of timeseries.csv
            break
        time.sleep(0.005)
    _, err = p.communicate(timeout=120)
    assert "Traceback" not in err, err
    assert sorted(d.name for d in tmp_path.iterdir() if d.name.startswith(".")) == []  # no temporary left
    if p.returncode == 143:
        assert "terminated" in err
        if earlier:
            assert {q.name: q.read_bytes() for q in out.iterdir()} == before
        else:
            assert not out.exists()
    else:  # finished before the signal arrived
        assert p.returncode == 0, err
        _complete(out, rows)


def test_crosscheck_refuses_a_run_estimated_beyond_its_timeout(tmp_path, capsys):
    scene_file = tmp_path / "cc.toml"
    scene_file.write_text(builtin.path("vhb_sine").read_text().replace("t_end_s = 0.2", "t_end_s = 0.02")
                          .replace("segments = 8", "segments = 64"))
    assert cli(["crosscheck", scene_file, "--out", tmp_path / "o", "--timeout", "0.3"]) == 2
    err = capsys.readouterr().err
    assert "--timeout" in err and "estimated" in err and "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["cc.toml"]


def test_crosscheck_estimate_is_within_a_factor_3_of_ngspice_time():
    """The calibrated estimate (a run at 4 segments, scaled) against ngspice's measured time at N = 32, on a
    deck with a coarser maximum step than the default to keep the test short (the step count scales both)."""
    from dynsim.analysis.crosscheck import estimate_ngspice_s
    from dynsim.plan import planned_system
    from dynsim.spice.export import SpiceSettings, transient_deck
    from dynsim.spice.ngspice import run_ngspice

    scene = builtin.load("vhb_sine").replace(analysis={"segments": 32, "t_end_s": 0.02})
    settings = SpiceSettings(max_step_s=2e-5)
    estimate, how = estimate_ngspice_s(scene, 32, 0.02, settings, timeout_s=600)
    measured = run_ngspice(transient_deck(planned_system(scene), t_end=0.02, settings=settings)).wall_time_s
    assert measured / 3 < estimate < 3 * measured, (estimate, measured, how)


def test_crosscheck_cli_writes_a_complete_output_with_provenance(tmp_path, capsys):
    scene_file = tmp_path / "cc.toml"
    scene_file.write_text(builtin.path("vhb_sine").read_text().replace("t_end_s = 0.2", "t_end_s = 0.02")
                          .replace("segments = 8", "segments = 4"))
    assert cli(["crosscheck", scene_file, "--out", tmp_path / "o", "--timeout", "600"]) == 0
    assert "ngspice: N = 4 segments, no estimate below N = 32; timeout 600 s" in capsys.readouterr().err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["analysis"] == "crosscheck" and s["crosscheck"]["max_rel_dev_stretch"] < 1e-2
    assert s["provenance"]["versions"]["ngspice"].startswith("ngspice-")
    assert s["provenance"]["source"]["text"] == scene_file.read_text()
    assert sorted(s["files"]) == ["crosscheck.csv", "crosscheck.png"]
    assert sorted(os.listdir(tmp_path / "o")) == ["crosscheck.csv", "crosscheck.png", "summary.json"]


def test_sigterm_during_ngspice_removes_its_temporary_folder(tmp_path):
    """A crosscheck killed with SIGTERM while ngspice runs: exit 143, no dynsim_ng_* folder, no output."""
    scene_file = tmp_path / "cc.toml"
    scene_file.write_text(builtin.path("vhb_sine").read_text().replace("segments = 8", "segments = 24"))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = subprocess.Popen([sys.executable, "-m", "dynsim.cli", "crosscheck", str(scene_file), "--out",
                          str(tmp_path / "o")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "TMPDIR": str(tmp)})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if any(d.name.startswith("dynsim_ng_") and (d / "deck.cir").exists() for d in tmp.iterdir()):
            time.sleep(0.2)  # ngspice is running
            p.send_signal(signal.SIGTERM)
            break
        time.sleep(0.01)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    assert list(tmp.iterdir()) == []
    assert not (tmp_path / "o").exists()
