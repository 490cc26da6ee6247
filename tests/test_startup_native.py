"""dynsim.native: numba's cached code loaded without numba's first-dispatch cost (issue 12 item 5) is numba's
code: the same trajectory to the bit as numba's own loading, the guards intact, and a cache that numba would
not use (an edited source) not used either. Every case runs in fresh processes: that is where the loading
happens. Timings are benchmarks/bench_startup.py's."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

RUN = textwrap.dedent("""
    import json, sys, warnings
    import numpy as np
    warnings.simplefilter("ignore")
    from dynsim import builtin, native
    from dynsim.simulation import Simulation
    scene = builtin.load("vhb_sine")
    if sys.argv[2] == "uniform":
        scene = scene.replace(analysis={"output_grid": "uniform", "output_points": 301})
    res = Simulation(scene).run()
    sol = res.solution
    np.savez(sys.argv[1], t=sol.t, y=sol.y, current=res["current_A"])
    from numba.core.registry import cpu_target
    print(json.dumps({"stats": {k: v for k, v in sol.stats.items() if isinstance(v, (int, str))},
                      "loaded": native.LOADED,
                      # numba's refresh installs its registries: never needed to run cached code
                      "refreshed": bool(cpu_target.target_context._registries),
                      "heavy": [m for m in ("numba.np.arraymath", "scipy.linalg", "scipy.optimize", "sksundae")
                                if m in sys.modules]}))
""")


def _fresh(code: str, *args: str, env: dict | None = None) -> dict:
    full = dict(os.environ, **(env or {}))
    p = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, env=full, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("grid", ["steps", "uniform"])
def test_a_run_on_natively_loaded_code_is_numbas_run_to_the_bit(tmp_path, grid):
    _fresh(RUN, str(tmp_path / "warm.npz"), grid)  # numba's cache exists and is fresh (compiles if not)
    ref = _fresh(RUN, str(tmp_path / "numba.npz"), grid, env={"DYNSIM_NATIVE": "0"})
    nat = _fresh(RUN, str(tmp_path / "native.npz"), grid)
    assert ref["loaded"] == [] and ref["refreshed"]  # the reference went through numba's own dispatch
    # the callbacks, the drivers and the kernel's rows: all loaded, numba never refreshed, scipy never imported
    assert {"ida_callbacks.<locals>.residual_cb", "ida_callbacks.<locals>.jacobian_cb",
            "ida_callbacks.<locals>.root_cb", "rows"} <= set(nat["loaded"]), nat["loaded"]
    assert not nat["refreshed"] and nat["heavy"] == [], nat
    # each function is loaded on its first call: the driver of this output grid, not the other one
    driver, other = ("_drive_outputs", "_drive_steps") if grid == "uniform" else ("_drive_steps", "_drive_outputs")
    assert driver in nat["loaded"] and other not in nat["loaded"], nat["loaded"]
    a, b = np.load(tmp_path / "numba.npz"), np.load(tmp_path / "native.npz")
    for key in ("t", "y", "current"):
        assert a[key].shape == b[key].shape and np.array_equal(a[key], b[key]), key
    assert nat["stats"] == ref["stats"]


GUARD = textwrap.dedent("""
    import json, sys, warnings
    import numpy as np
    warnings.simplefilter("ignore")
    from dynsim import builtin, ida_direct as D, kernel, native
    from dynsim.errors import SolverError
    from dynsim.simulation import Simulation
    sim = Simulation(builtin.load("vhb_sine"))
    index, value = {"raise": (kernel.C0_SEG, 0.0), "nan": (kernel.R_S, np.nan)}[sys.argv[1]]
    plain = D._UserData.__init__
    def planted(self, *args, **kwargs):
        plain(self, *args, **kwargs)
        self.P[index] = value
    D._UserData.__init__ = planted
    try:
        D.integrate(sim.system, 0.01, sim.tolerances, event_policy=sim.plan.events)
        message = None
    except SolverError as exc:
        message = str(exc)
    print(json.dumps({"message": message, "loaded": native.LOADED}))
""")


@pytest.mark.parametrize("case, flag", [("raise", "IDA_RES_FAIL"), ("nan", "IDA_REP_RES_ERR")])
def test_the_guards_hold_in_natively_loaded_callbacks(case, flag):
    """An exception in the compiled residual is -1 to IDA and a NaN is 1, both a SolverError, with the
    callbacks loaded by dynsim.native (as tests/test_ida_direct.py checks for numba's loading)."""
    out = _fresh(GUARD, case)
    assert "ida_callbacks.<locals>.residual_cb" in out["loaded"], out
    assert out["message"] is not None and flag in out["message"], out


MODULE = textwrap.dedent('''
    import numpy as np
    from numba import njit, types
    from dynsim.native import cfunc, install

    SCALE = {scale}

    @njit(cache=True)
    def scaled(x):
        return SCALE * x

    def callback():
        @cfunc(types.float64(types.float64))
        def cb(x):
            return SCALE * x + 1.0
        return cb

    install(globals())  # as dynsim.kernel and dynsim.ida_direct do
''')

PROBE = textwrap.dedent("""
    import ctypes, json, sys
    sys.path.insert(0, sys.argv[1])
    import nbmod
    from dynsim import native
    value = nbmod.scaled(2.0)  # the first call from Python: loaded from the cache, or compiled by numba
    cb = nbmod.callback()
    f = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double)(cb.address)
    from numba.core.registry import cpu_target
    print(json.dumps({"loaded": native.LOADED, "value": value, "cb": f(2.0),
                      "refreshed": bool(cpu_target.target_context._registries)}))
""")


def test_an_edited_source_is_not_loaded_and_numba_recompiles_it(tmp_path):
    """The cache is numba's: the same source loads natively; an edited constant (a new stamp, new code) is
    not loaded, numba compiles the new code, and the next process loads that."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    mod = tmp_path / "nbmod.py"
    mod.write_text(MODULE.format(scale=3.0))
    first = _fresh(PROBE, str(tmp_path), env=env)  # nothing cached: numba compiles and caches
    assert first["loaded"] == [] and first["refreshed"] and (first["value"], first["cb"]) == (6.0, 7.0)
    again = _fresh(PROBE, str(tmp_path), env=env)
    assert set(again["loaded"]) == {"scaled", "callback.<locals>.cb"} and not again["refreshed"]
    assert (again["value"], again["cb"]) == (6.0, 7.0)
    st = mod.stat()
    mod.write_text(MODULE.format(scale=5.0))
    os.utime(mod, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a later stamp, as an edit makes
    edited = _fresh(PROBE, str(tmp_path), env=env)
    assert edited["loaded"] == [] and edited["refreshed"] and (edited["value"], edited["cb"]) == (10.0, 11.0)
    reloaded = _fresh(PROBE, str(tmp_path), env=env)
    assert set(reloaded["loaded"]) == {"scaled", "callback.<locals>.cb"}
    assert (reloaded["value"], reloaded["cb"]) == (10.0, 11.0)
    off = _fresh(PROBE, str(tmp_path), env=dict(env, DYNSIM_NATIVE="0"))
    assert off["loaded"] == [] and (off["value"], off["cb"]) == (10.0, 11.0)
