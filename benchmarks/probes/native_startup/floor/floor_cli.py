"""`dynsim run ...` in a process that never imports numba, scipy.optimize or sksundae: the floor of the design.
usage: python floor_cli.py [--scipy] [--mcjit] [--first-run SCENE] run vhb_sine --no-plots --out DIR   (cwd /work/wt/merge12)

- numba is a stand-in (stubnumba/: the decorators return the Python function, wrapped to count calls, so any
  kernel code that ran in Python instead of compiled is reported on stderr);
- the compiled code (libdynsim_cb.so: dynsim's three IDA callbacks, kernel.rows and ida_direct._drive_steps
  as C-ABI functions) is loaded with ctypes, numba's C helpers found from its two extension modules;
- sksundae is not imported: its libraries are found by find_spec and its config read from py_config.pxi;
- scipy.optimize is a port of brentq (floor/pybrentq.py) unless --scipy.
"""
import time
T0 = time.perf_counter()
import ctypes, importlib.util, os, sys, types as pytypes
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [ROOT + "/stubnumba", "/work/wt/merge12", ROOT, HERE]
use_scipy = "--scipy" in sys.argv
use_mcjit = "--mcjit" in sys.argv
first_run = "--first-run" in sys.argv  # import dynsim + Simulation(builtin.load(SCENE)).run(), no CLI
argv = [a for a in sys.argv[1:] if a not in ("--scipy", "--mcjit", "--first-run")]
import numpy as np
import numba as stub  # the stand-in
assert stub.__version__ == "stub"

# -- count calls of functions the stand-in left in Python ------------------------------------------------
CALLS = {}
def _counting(f):
    import functools
    @functools.wraps(f)
    def w(*a, **k):
        CALLS[f.__module__ + "." + f.__qualname__] = CALLS.get(f.__module__ + "." + f.__qualname__, 0) + 1
        return f(*a, **k)
    return w
def _deco(*a, **k):
    if a and callable(a[0]) and not k and len(a) == 1:
        return _counting(a[0])
    return lambda f: _counting(f)
stub.njit = stub.jit = _deco

# -- sksundae without its package import (which loads scipy.optimize and scipy.sparse) ---------------------
spec = importlib.util.find_spec("sksundae")
fake = pytypes.ModuleType("sksundae"); fake.__spec__ = spec; fake.__path__ = list(spec.submodule_search_locations)
cfg = {}
exec(open(os.path.join(fake.__path__[0], "py_config.pxi")).read(), {}, cfg)
common = pytypes.ModuleType("sksundae._cy_common"); common.config = cfg
sys.modules["sksundae"], sys.modules["sksundae._cy_common"] = fake, common
if not use_scipy:
    import pybrentq
    sys.modules["scipy.optimize"] = pybrentq
T_setup = time.perf_counter()

import dynsim
from dynsim import kernel as K, ida_direct as D, builtin
from dynsim.simulation import Simulation
if not first_run:
    from dynsim import cli
T_import = time.perf_counter()

# -- the compiled library ---------------------------------------------------------------------------------
if use_mcjit:  # numba's own (static-relocation) object code through llvmlite's MCJIT
    import load_mcjit
    addr, _ = load_mcjit.load(ROOT + "/cb.numba.o", ROOT + "/meta.json")
else:  # the PIC object linked into a shared library, through ctypes
    import load_so
    addr, _ = load_so.load(ROOT + "/libdynsim_cb.so", ROOT + "/meta.json")
class _Cb:
    def __init__(self, a): self.address = a
K.ida_callbacks = lambda: (_Cb(addr["residual"]), _Cb(addr["jacobian"]), _Cb(addr["root"]))
c_d, c_p, c_i = ctypes.c_double, ctypes.c_void_p, ctypes.c_int64
_rows = ctypes.CFUNCTYPE(ctypes.c_int32, c_d, c_p, c_d, c_d, c_d, c_d, c_d, c_p, c_i, c_p, c_i, c_p, c_i)(addr["rows"])
def rows(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, f):
    for a in (y, P, B, f):
        assert a.dtype == np.float64 and a.flags.c_contiguous
    if _rows(t, y.ctypes.data, vs, vs_rate, lam_p, dlam_p, lam_max, P.ctypes.data, len(P), B.ctypes.data, B.shape[0],
             f.ctypes.data, len(f)) != 0:
        raise FloatingPointError("kernel.rows raised in compiled code")
K.rows = rows
_drive = ctypes.CFUNCTYPE(c_i, c_p, c_d)(addr["drive_steps"])
def drive_steps(fn, mem, b, vy, vyp, tret, ys, yps, outs, oy, oyp, olam, ft, fy, fyp, flam, fidx, iv, fv, recent,
                scal, il, hook, keep):
    arrs = (fn, tret, ys, yps, outs, oy, oyp, olam, ft, fy, fyp, flam, fidx, iv, fv, recent, scal)
    for a in arrs:
        assert a.flags.c_contiguous and a.dtype.itemsize == 8
    tab = np.array([fn.ctypes.data, mem, vy, vyp, tret.ctypes.data, ys.ctypes.data, yps.ctypes.data,
                    outs.ctypes.data, oy.ctypes.data, oyp.ctypes.data, olam.ctypes.data, ft.ctypes.data,
                    fy.ctypes.data, fyp.ctypes.data, flam.ctypes.data, fidx.ctypes.data, iv.ctypes.data,
                    fv.ctypes.data, recent.ctypes.data, scal.ctypes.data, il, int(hook), int(keep), len(ys),
                    len(outs), len(ft), len(recent)], dtype=np.int64)
    return _drive(tab.ctypes.data, b)
D._drive_steps = drive_steps
T_load = time.perf_counter()

if first_run:
    result = Simulation(builtin.load(argv[0])).run()
    status = 0
else:
    status = cli.main(argv)
T_end = time.perf_counter()
print(f"floor: setup {T_setup - T0:.4f} (numpy incl.) dynsim imports {T_import - T_setup:.4f} load .so "
      f"{T_load - T_import:.4f} cli.main {T_end - T_load:.4f} | in-process {T_end - T0:.4f} s | "
      f"numba real: {'numba.core' in sys.modules} scipy.optimize real: {'scipy.optimize' in sys.modules and sys.modules['scipy.optimize'].__name__ == 'scipy.optimize'} "
      f"sksundae real: {'sksundae._cy_ida' in sys.modules}", file=sys.stderr)
print("python-level calls of would-be-compiled functions:", CALLS, file=sys.stderr)
sys.exit(status)
