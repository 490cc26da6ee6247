"""A plain run loads neither scipy.optimize nor the scikit-sundae package (issue 12 item 5: 0.2-0.3 s each in a
fresh process), and the compiled path still checks the bundled SUNDIALS against the wheel's build
configuration, refusing clearly on a mismatch. Timings are benchmarks/bench_startup.py's, not tested."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dynsim import ida_direct as D

HEAVY = ["scipy.optimize", "scipy.sparse", "sksundae", "matplotlib", "dynsim.sweep", "dynsim.analysis.crosscheck"]


def _loaded_after(code: str) -> list[str]:
    code += f"\nimport sys, json; print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_a_plain_run_on_the_compiled_path_imports_no_optimizer_no_sksundae_no_sweep():
    code = ("from dynsim import builtin\nfrom dynsim.simulation import Simulation\n"
            "res = Simulation(builtin.load('vhb_sine')).run()\n"
            "assert res.solution.stats['solver'] == 'compiled', res.solution.stats['solver']\n"
            "assert res['stretch'].size > 100\n")
    assert _loaded_after(code) == []


def test_the_cli_run_imports_no_optimizer_no_sksundae_no_crosscheck(tmp_path):
    code = (f"from dynsim import cli\nassert cli.main(['run', 'vhb_sine', '--no-plots', '--out', {str(tmp_path / 'o')!r}]) == 0\n")
    assert _loaded_after(code) == []
    assert (tmp_path / "o" / "summary.json").is_file()


def test_a_quasistatic_scene_with_folds_needs_no_scipy_optimize():
    code = ("from dynsim import builtin\nfrom dynsim.analysis.quasistatic import solve_quasistatic\n"
            "q = solve_quasistatic(builtin.load('gent_snap_through'))\nassert q.emi and q.snap.stretch\n")
    assert _loaded_after(code) == []


def test_dynsim_sweep_stays_the_function_after_its_module_is_imported():
    code = ("import dynsim\nfrom dynsim.sweep import parse_set\nimport dynsim.sweep\n"
            "assert callable(dynsim.sweep) and dynsim.sweep.__name__ == 'sweep', dynsim.sweep\n"
            "from dynsim import sweep\nassert sweep is dynsim.sweep\n")
    subprocess.run([sys.executable, "-c", code], check=True)


# -- the wheel's build configuration, read without importing sksundae ----------------------------------------
def test_the_build_configuration_read_from_the_wheel_is_sksundaes_own():
    from sksundae._cy_common import config  # the package's own view (imports sksundae: fine in a test)

    ours = D._build_config(D._package_dir())
    for key, value in config.items():
        assert ours[key] == str(value), key
    assert D.load().version == ours["SUNDIALS_VERSION"]


def _fake_wheel(tmp_path, config_text: str) -> str:
    """A package directory with the given py_config.pxi beside links to the real bundled libraries."""
    real = D.load()
    pkg = tmp_path / "sksundae"
    pkg.mkdir()
    (pkg / D.CONFIG_FILE).write_text(config_text)
    libs = tmp_path / "scikit_sundae.libs"
    libs.mkdir()
    for path in real.paths:
        os.symlink(path, libs / os.path.basename(path))
    return str(pkg)


@pytest.mark.parametrize("change, reason", [
    ({"SUNDIALS_VERSION": "7.1.0"}, "describes SUNDIALS 7.1.0, the bundled library is 7."),
    ({"SUNDIALS_INT_TYPE": "short"}, "sunindextype is 'short'"),
    ({"SUNDIALS_FLOAT_TYPE": "float"}, "sunrealtype is 'float'"),
    ({"SUNDIALS_INT_TYPE": None}, "lacks ['SUNDIALS_INT_TYPE']"),
])
def test_a_build_configuration_that_does_not_match_the_libraries_is_refused(tmp_path, change, reason):
    config = dict(D._build_config(D._package_dir()))
    for k, v in change.items():
        if v is None:
            del config[k]
        else:
            config[k] = v
    pkg = _fake_wheel(tmp_path, "".join(f'{k} = "{v}"\n' for k, v in config.items()))
    with pytest.raises(D.DirectUnavailable) as info:
        D._Lib(pkg)
    assert reason in str(info.value)


def test_the_real_configuration_in_a_copied_wheel_loads(tmp_path):
    text = open(os.path.join(D._package_dir(), D.CONFIG_FILE)).read()
    lib = D._Lib(_fake_wheel(tmp_path, text))
    assert lib.version == D.load().version and lib.index is D.load().index
    assert np.array_equal(lib.fn != 0, [True, True])


def test_a_wheel_without_its_configuration_file_is_refused(tmp_path):
    pkg = _fake_wheel(tmp_path, "")
    os.remove(os.path.join(pkg, D.CONFIG_FILE))
    with pytest.raises(D.DirectUnavailable, match="cannot read scikit-sundae's build configuration"):
        D._Lib(pkg)
