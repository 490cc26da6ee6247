"""Sweeps (dynsim/sweep.py, ``dynsim sweep``): the physics of a point, axis parsing and bad input, resumption,
failure isolation, and the same bits from a serial run, the local pool and a Dask cluster."""

import concurrent.futures as cf
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dynsim import SceneError, builtin
from dynsim.jobs import run_scene
from dynsim.report import ArgumentError
from dynsim.sweep import SweepPointError, local_pool, scalars, parse_set, parse_values, point_hash, points, sweep
from dynsim.cli import main

EPS0 = 8.8541878128e-12


def short_sine(**analysis):
    """vhb_sine cut to a few milliseconds: a real transient of the coupled model in ~10 ms."""
    return builtin.load("vhb_sine").replace(analysis={"t_end_s": 0.004, "output_points": 40, **analysis})


def no_timing(scalars: dict) -> dict:
    return {k: v for k, v in scalars.items() if not k.endswith("wall_time_s")}


# -- physics ----------------------------------------------------------------------------------------------------
def test_emi_voltage_scales_with_layer_thickness():
    """MODEL.md section 4: for the unloaded equibiaxial neo-Hookean film the EMI is at phi~ = sqrt(eps/mu)
    V/H = sqrt(3/4) 4**(-1/6), so V_EMI = phi~ H sqrt(mu/eps): proportional to the swept thickness."""
    H = [12.5e-6, 50e-6, 200e-6]
    r = sweep(builtin.load("seed_emi"), {"device.layer_thickness_m": H}, workers=1)
    assert [p.status for p in r.points] == ["ok"] * 3
    el = r.points[0].point.scene.elastomer
    phi = math.sqrt(0.75) * 4 ** (-1 / 6)
    expected = phi * np.array(H) * math.sqrt(el.shear_modulus_Pa / (EPS0 * el.relative_permittivity))
    np.testing.assert_allclose(r.column("emi.voltage_V"), expected, rtol=1e-6)
    np.testing.assert_array_equal(r.column("device.layer_thickness_m"), H)


def test_point_equals_a_direct_run_of_its_scene(tmp_path):
    """A point's summary scalars and data files are those of ``run_scene`` on the point's scene, and the
    swept amplitude moves the stretch the way physics says (a larger drive thins the film further)."""
    r = sweep(short_sine(), {"drive.amplitude_V": [500.0, 1500.0]}, out=tmp_path / "sw", workers=1)
    for p in r.points:
        direct = run_scene(p.point.scene, tmp_path / f"direct{p.point.index}")
        written = json.loads((tmp_path / f"direct{p.point.index}" / "summary.json").read_text())
        assert no_timing(p.scalars()) == no_timing(scalars(written))
        assert direct["t_end_s"] == p.summary["t_end_s"]
        for name in ("timeseries.csv", "segment_voltages.csv"):
            assert (p.path / name).read_bytes() == (tmp_path / f"direct{p.point.index}" / name).read_bytes()
    smax = r.column("outputs.stretch.max")
    assert smax[1] > smax[0] > 3.0  # prestretch 3, 2 kV bias: more sine amplitude, more stretch


# -- axes and bad input -----------------------------------------------------------------------------------------
def test_axis_values_lists_and_ranges():
    assert parse_values("k", "1,2,5").values == (1, 2, 5)
    assert parse_values("k", "sine, square").values == ("sine", "square")
    assert parse_values("k", "1e3,inf").values == (1000.0, math.inf)
    a = parse_values("k", "lin:0:1:5")
    assert a.values == (0.0, 0.25, 0.5, 0.75, 1.0) and a.spacing == "lin"
    g = parse_values("k", "log:1e-5:1e-3:3")
    assert g.spacing == "log" and g.values[0] == 1e-5 and g.values[-1] == 1e-3
    assert math.isclose(g.values[1], 1e-4, rel_tol=1e-12)
    assert parse_set("drive.frequency_Hz=log:1:100:3").key == "drive.frequency_Hz"
    for bad in ("lin:1:2", "log:0:1:3", "log:1:10:0", "lin:a:b:3", "1,,2", ""):
        with pytest.raises(ArgumentError, match="k"):
            parse_values("k", bad)


def test_product_zip_and_overrides():
    base = builtin.load("seed_emi")
    axes, pts = points(base, {"device.layer_thickness_m": [1e-5, 2e-5, 3e-5], "seed": [0, 1]})
    assert len(pts) == 6 and pts[1].values == {"device.layer_thickness_m": 1e-5, "seed": 1}
    assert len({p.hash for p in pts}) == 6  # the seed is part of the hash
    axes, pts = points(base, {"device.layer_thickness_m": [1e-5, 2e-5], "device.layers": [1, 3]}, zip=True)
    assert [(p.scene.device.layer_thickness_m, p.scene.device.layers) for p in pts] == [(1e-5, 1), (2e-5, 3)]
    with pytest.raises(ArgumentError, match=r"device.layer_thickness_m \(2 values\), device.layers \(3 values\)"):
        points(base, {"device.layer_thickness_m": [1e-5, 2e-5], "device.layers": [1, 2, 3]}, zip=True)
    axes, pts = points(base, [{"device.layers": 2}, {"device.layer_thickness_m": 1e-4}])
    assert [p.scene.device.layers for p in pts] == [2, 1] and [a.key for a in axes] == ["device.layers",
                                                                                       "device.layer_thickness_m"]
    # the hash is of the resolved parameters: an override equal to the base value is the base point
    assert point_hash(base.replace(outputs={"plots": False})) == points(base, [{"device.layers": 1}])[1][0].hash


def test_bad_keys_and_points_are_named_before_anything_runs(tmp_path):
    base = builtin.load("seed_emi")
    with pytest.raises(SceneError, match="device.layer_thicknes_m.*did you mean 'layer_thickness_m'"):
        sweep(base, {"device.layer_thicknes_m": [1e-5]}, out=tmp_path / "a")
    with pytest.raises(SweepPointError, match=r"sweep point 2 \(device.layer_thickness_m = 0.5\).*0.1"):
        sweep(base, {"device.layer_thickness_m": [1e-5, 2e-5, 0.5]}, out=tmp_path / "a")
    with pytest.raises(SweepPointError, match="drive.frequency_Hz"):  # a quasistatic scene reads no drive key
        sweep(base, {"drive.frequency_Hz": [1.0]}, out=tmp_path / "a")
    assert not (tmp_path / "a").exists()


def test_cli_bad_key_or_value_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sw"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "sweep", "seed_emi", "--set",
                        "device.layer_thicknes_m=1e-5,2e-5", "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 2 and "device.layer_thicknes_m" in p.stderr and "Traceback" not in p.stderr
    for args, named in ((["--set", "device.layer_thickness_m=1e-5,-2e-5"], "sweep point 1 (device.layer_thickness_m"),
                        (["--set", "device.layers=lin:1:3"], "--set device.layers"),
                        (["--set", "seed=1,2", "--set", "device.layers=1,2,3", "--zip"], "seed (2 values)"),
                        (["--set", "seed=1", "--set", "seed=2"], "seed is already an axis"),
                        (["--set", "seed=1", "--executor", "dask"], "--scheduler"),
                        (["--set", "seed=1", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler")):
        assert main(["sweep", "seed_emi", *args, "--out", str(out)]) == 2
        assert named in capsys.readouterr().err
    assert not out.exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    assert main(["sweep", "seed_emi", "--set", "device.layers=1,2", "--out", str(tmp_path / "mine")]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert os.listdir(tmp_path / "mine") == ["notes.txt"]


def test_cli_sweep_writes_table_and_points(tmp_path):
    out = tmp_path / "sw"
    assert main(["sweep", "seed_emi", "--set", "device.layer_thickness_m=log:25e-6:100e-6:3",
                 "--set", "seed=0,1", "--out", str(out), "--workers", "1"]) == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 6 and {r["status"] for r in rows} == {"ok"}
    for r in rows:  # each row's point directory is a dynsim output that reproduces it
        s = json.loads((out / "points" / r["hash"] / "summary.json").read_text())
        assert s["sweep"]["seed"] == int(r["seed"])
        assert s["parameters"]["device"]["layer_thickness_m"] == float(r["device.layer_thickness_m"])
        assert float(r["emi.voltage_V"]) == s["emi"]["voltage_V"]
    again = tmp_path / "again"  # a point's directory reproduces its run
    assert main(["run", str(out / "points" / rows[-1]["hash"] / "summary.json"), "--out", str(again)]) == 0
    assert json.loads((again / "summary.json").read_text())["emi"]["voltage_V"] == float(rows[-1]["emi.voltage_V"])
    v = np.array([float(r["emi.voltage_V"]) / float(r["device.layer_thickness_m"]) for r in rows])
    np.testing.assert_allclose(v, v[0], rtol=1e-9)
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow not installed: no Parquet table")
    t = pq.read_table(out / "sweep.parquet").to_pydict()
    assert t["emi.voltage_V"] == [float(r["emi.voltage_V"]) for r in rows]


# -- resume and failures ----------------------------------------------------------------------------------------
class Stop(Exception):
    pass


def test_interrupted_sweep_resumes_running_only_the_missing_points(tmp_path):
    out = tmp_path / "sw"
    grid = {"device.layer_thickness_m": [10e-6, 20e-6, 30e-6, 40e-6, 50e-6, 60e-6]}
    seen = []

    def stop_after_two(p):
        seen.append(p.point.index)
        if len(seen) == 2:
            raise Stop

    with pytest.raises(Stop):
        sweep(builtin.load("seed_emi"), grid, out=out, workers=1, on_point=stop_after_two)
    stored = sorted(os.listdir(out / "points"))
    assert len(stored) == 2
    mtimes = {h: (out / "points" / h / "summary.json").stat().st_mtime_ns for h in stored}
    statuses = [r["status"] for r in csv.DictReader((out / "sweep.csv").open())]
    assert statuses == ["ok", "ok", "pending", "pending", "pending", "pending"]
    ran = []
    r = sweep(builtin.load("seed_emi"), grid, out=out, workers=1, on_point=lambda p: ran.append(p.point.index))
    assert ran == [2, 3, 4, 5] and r.ran == 4
    assert [p.reused for p in r.points] == [True, True, False, False, False, False]
    assert {h: (out / "points" / h / "summary.json").stat().st_mtime_ns for h in stored} == mtimes
    r = sweep(builtin.load("seed_emi"), grid, out=out, workers=1)
    assert r.ran == 0 and all(p.reused and p.status == "ok" for p in r.points)
    # two overrides that resolve to the same parameters are one point, run once
    r = sweep(builtin.load("seed_emi"), [{"device.layers": 1}, {"device.layer_thickness_m": 50e-6}], workers=1)
    assert r.ran == 1 and r.points[0].summary == r.points[1].summary


def test_pool_interrupted_by_a_callback_keeps_finished_points(tmp_path):
    out = tmp_path / "sw"
    grid = {"drive.frequency_Hz": [50.0, 60.0, 70.0, 80.0, 90.0, 100.0]}

    def stop(p):
        raise Stop

    with pytest.raises(Stop):
        sweep(short_sine(), grid, out=out, workers=2, on_point=stop)
    first = set(os.listdir(out / "points"))
    assert len(first) == 1
    r = sweep(short_sine(), grid, out=out, workers=2)
    assert r.ran == 5 and all(p.status == "ok" for p in r.points)


def test_a_failed_point_is_recorded_and_the_others_complete(tmp_path):
    """A bias beyond the instability has no operating point: that point's analysis raises; it is stored
    with its error, the others complete, a repeat reuses the failure and --retry-failed runs it again."""
    base = builtin.load("vhb_small_signal").replace(analysis={"frequency_points": 5, "transfer_functions": ["stretch"]})
    grid = {"drive.bias_V": [1000.0, 1e5, 2000.0]}
    out = tmp_path / "sw"
    r = sweep(base, grid, out=out, workers=1)
    assert [p.status for p in r.points] == ["ok", "failed", "ok"]
    bad = r.points[1]
    err = json.loads((out / "points" / bad.point.hash / "error.json").read_text())
    assert err["type"] == "SceneError" and "instability" in err["message"] and err["sweep"]["values"] == {
        "drive.bias_V": 1e5}
    # the operating stretch rises with the bias (more Maxwell stress): the good points are physical
    lam = r.column("frequency.operating_stretch")
    assert lam[2] > lam[0] > base.load.prestretch * 0.999 and math.isnan(lam[1])
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert rows[1]["status"] == "failed" and "instability" in rows[1]["error"] and rows[1]["frequency.operating_stretch"] == ""
    assert sweep(base, grid, out=out, workers=1).ran == 0
    r = sweep(base, grid, out=out, workers=1, retry_failed=True)
    assert r.ran == 1 and r.points[1].status == "failed" and not r.points[1].reused


# -- executors: the same bits --------------------------------------------------------------------------------
def point_data(result) -> list:
    """Each point's summary scalars (no timings) and the bytes of its data files."""
    return [(p.point.hash, p.status, no_timing(p.scalars()),
             {n: (p.path / n).read_bytes() for n in sorted(os.listdir(p.path)) if n.endswith(".csv")})
            for p in result.points]


GRID = {"drive.frequency_Hz": [40.0, 160.0], "drive.amplitude_V": [500.0, 1000.0]}


@pytest.fixture(scope="module")
def serial_reference(tmp_path_factory):
    return point_data(sweep(short_sine(), GRID, out=tmp_path_factory.mktemp("serial") / "sw", workers=1))


def test_local_pool_and_thread_pool_match_a_serial_run_bit_for_bit(tmp_path, serial_reference):
    assert all(s == "ok" for _, s, _, _ in serial_reference)
    assert point_data(sweep(short_sine(), GRID, out=tmp_path / "pool", workers=2)) == serial_reference
    with local_pool(2) as pool:
        assert point_data(sweep(short_sine(), GRID, pool, out=tmp_path / "given")) == serial_reference
    with cf.ThreadPoolExecutor(2) as pool:
        assert point_data(sweep(short_sine(), GRID, pool, out=tmp_path / "threads")) == serial_reference


def test_dask_cluster_matches_a_serial_run_bit_for_bit(tmp_path, serial_reference):
    distributed = pytest.importorskip("dask.distributed", reason="dask.distributed is not installed (the "
                                                                 "optional 'sweep' extra)")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            assert point_data(sweep(short_sine(), GRID, client, out=tmp_path / "client")) == serial_reference
        # the command line against the same scheduler
        scene_file = tmp_path / "short.toml"
        scene_file.write_text(short_sine().to_toml())
        argv = ["sweep", str(scene_file), "--set", "drive.frequency_Hz=40,160", "--set", "drive.amplitude_V=500,1000",
                "--executor", "dask", "--scheduler", cl.scheduler_address, "--out", str(tmp_path / "cli")]
        assert main(argv) == 0
    rows = list(csv.DictReader((tmp_path / "cli" / "sweep.csv").open()))
    assert [r["hash"] for r in rows] == [h for h, _, _, _ in serial_reference]
    for (h, _, _, files) in serial_reference:
        for name, data in files.items():
            assert (tmp_path / "cli" / "points" / h / name).read_bytes() == data


# -- plots ------------------------------------------------------------------------------------------------------
def test_map_and_scalar_plots_put_each_point_where_it_belongs():
    """V_EMI = phi~ H sqrt(mu/eps) over thickness (x, log range) and shear modulus (y): the map's cell (j, i)
    holds the closed form at (H_i, mu_j); the line plot draws V against H on a log axis."""
    import matplotlib

    matplotlib.use("Agg")  # the test chooses the backend (the library never does)
    import matplotlib.pyplot as plt
    from dynsim.sweep_plots import grid, plot_map, plot_scalar

    r = sweep(builtin.load("seed_emi"), {"elastomer.shear_modulus_Pa": [5e4, 2e5],
                                         "device.layer_thickness_m": "log:10e-6:90e-6:3"}, workers=1)
    H, mu = np.array([10e-6, 30e-6, 90e-6]), np.array([5e4, 2e5])
    eps = EPS0 * r.points[0].point.scene.elastomer.relative_permittivity
    closed = math.sqrt(0.75) * 4 ** (-1 / 6) * H[None, :] * np.sqrt(mu[:, None] / eps)
    xv, yv, Z = grid(r, "device.layer_thickness_m", "elastomer.shear_modulus_Pa", "emi.voltage_V")
    np.testing.assert_allclose(xv, H, rtol=1e-12)
    np.testing.assert_allclose(Z, closed, rtol=1e-6)
    fig = plot_map(r, "device.layer_thickness_m", "elastomer.shear_modulus_Pa", "emi.voltage_V", levels=3)
    ax = fig.axes[0]
    mesh = ax.collections[0]
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(Z.shape), closed, rtol=1e-6)
    assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
    plt.close(fig)
    fig = plot_scalar(r, "device.layer_thickness_m", "emi.voltage_V")
    lines = fig.axes[0].get_lines()
    assert len(lines) == 2 and fig.axes[0].get_xscale() == "log"
    for line in lines:  # one line per shear modulus, V proportional to H along it
        x, y = line.get_data()
        np.testing.assert_allclose(y / x, y[0] / x[0], rtol=1e-9)
    plt.close(fig)


def test_progress_bar_only_when_asked_or_on_a_terminal(capsys):
    grid = {"device.layer_thickness_m": [10e-6, 20e-6, 30e-6]}
    sweep(builtin.load("seed_emi"), grid, workers=1)  # stderr is not a terminal here: quiet
    assert capsys.readouterr().err == ""
    sweep(builtin.load("seed_emi"), grid, workers=1, progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "point/s" in err


class LosesOnePoint(cf.ThreadPoolExecutor):
    """An executor whose second task is lost (as a dead worker or a lost Dask worker would lose it)."""

    def __init__(self):
        super().__init__(1)
        self.calls = 0

    def submit(self, fn, *args, **kwargs):
        self.calls += 1
        if self.calls == 2:
            fut = cf.Future()
            fut.set_exception(cf.process.BrokenProcessPool("a worker died"))
            return fut
        return super().submit(fn, *args, **kwargs)


def test_a_point_the_executor_loses_is_not_recorded_and_runs_next_time(tmp_path):
    import concurrent.futures.process  # noqa: F401  (cf.process)

    out, grid = tmp_path / "sw", {"device.layer_thickness_m": [10e-6, 20e-6, 30e-6]}
    with LosesOnePoint() as ex:
        r = sweep(builtin.load("seed_emi"), grid, ex, out=out)
    lost = r.points[1]
    assert lost.status == "failed" and lost.error["transient"] and lost.error["type"] == "BrokenProcessPool"
    assert not (out / "points" / lost.point.hash).exists() and len(os.listdir(out / "points")) == 2
    r = sweep(builtin.load("seed_emi"), grid, out=out, workers=1)
    assert r.ran == 1 and [p.reused for p in r.points] == [True, False, True] and not r.failed
