"""The work-precision benchmark's quick mode (issue 12 item 3) runs end to end: every ratio at equal error is
computed and finite, every method's errors were measured, and the plots were written. Not its values: those
are benchmarks on a shared machine, not tests."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from dynsim.spice.ngspice import ngspice_path

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    ngspice_path()  # a clear SpiceError if ngspice is missing
    out = tmp_path_factory.mktemp("wp")
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_work_precision.py"), "--quick",
                        "--out-dir", str(out)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    return out, json.loads((out / "wp_results.json").read_text())


def test_every_ratio_is_computed_and_finite(quick):
    _, res = quick
    (case,) = res["cases"]
    against = {(r["error"], r["against"]) for r in case["ratios"]}
    # both error targets, against the best scipy method, both ngspice decks and the scikit-sundae path
    for error in ("stretch", "current"):
        for other in ("best scipy", "ngspice tuned deck", "dynsim scikit-sundae"):
            assert (error, other) in against, (error, other)
    for r in case["ratios"]:
        assert r["ratio"] is not None and math.isfinite(r["ratio"]) and r["ratio"] > 0, r
        assert r["bound"] in ("exact", "lower", "upper", "unknown"), r


def test_every_method_ran_with_finite_errors_and_the_reference_converged(quick):
    _, res = quick
    (case,) = res["cases"]
    methods = {row[0] for row in case["rows"]}
    assert methods == {"dynsim compiled", "dynsim scikit-sundae", "scipy BDF", "scipy Radau", "scipy LSODA",
                       "ngspice tuned deck"}
    for method, setting, wall, e_stretch, e_current, _steps in case["rows"]:
        assert wall > 0 and math.isfinite(e_stretch) and math.isfinite(e_current), (method, setting)
    # the second reference (Radau, an independent integrator) agrees far below the targets: a reference
    # that had not converged would make every error meaningless
    assert max(case["reference_check"]) < 1e-5


def test_plots_and_the_results_section_are_written(quick):
    out, res = quick
    for png in [res["cases"][0]["png"], "wp_scaling_N.png", "wp_scaling_time.png"]:
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, png
    text = (out / "RESULTS.md").read_text()
    assert "## Work-precision" in text and "bench_work_precision.py --quick" in text
    assert {r["method"] for r in res["scaling"]} >= {"dynsim compiled", "dynsim scikit-sundae"}


@pytest.mark.parametrize("band", [None, 3])
def test_ida_floor_driver_integrates_its_trivial_system(band):
    """benchmarks/ida_floor.py, the floor dynsim's cost per step is measured against (issue 12), drives the
    bundled IDA for real: every state reaches the closed-form solution of y' = -a (y - sin w t) from rest
    (the coupling cancels between equal states), with dense and band Newton matrices, in a step count that
    resolves the drive. A sign slip in its Newton matrix or a residual that IDA never evaluated would not."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import ida_floor

    f, t_end = 200.0, 0.0123
    a = 20.0 * 2 * math.pi * f
    r = ida_floor.solve(67, band, t_end, f=f, rtol=1e-8, atol=1e-10)
    assert r["t_end"] == pytest.approx(t_end, abs=1e-12)
    y = ida_floor.exact(t_end, a, 2 * math.pi * f)
    assert abs(y) > 0.1
    assert max(abs(v - y) for v in r["y_end"]) < 1e-6
    assert r["steps"] > 100 and r["residuals"] >= r["steps"]
