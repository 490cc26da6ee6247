"""A fresh process without numba: load dynsim's compiled IDA callbacks (--loader so | mcjit), drive the
scikit-sundae wheel's libsundials_ida through ctypes on vhb_sine's packed inputs (scene.npz, captured from
dynsim's own compiled run), compare with that run, print the wall time since the interpreter started.
The stepping loop (IDA_ONE_STEP, dynsim.ida_direct._drive_steps' job) is Python here."""
import time
T_START = time.perf_counter()
import ctypes, glob, importlib.util, os, sys
from ctypes import POINTER, byref, c_double, c_int, c_long, c_void_p
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
loader = sys.argv[sys.argv.index("--loader") + 1] if "--loader" in sys.argv else "so"
marks = {}
def mark(what):
    marks[what] = time.perf_counter()
import numpy as np
mark("import numpy")
addr, T_load = __import__("load_" + loader).load()
mark("load callbacks")

# -- the bundled IDA (as dynsim.ida_direct._Lib finds it, without importing sksundae) ---------------------
pkg = list(importlib.util.find_spec("sksundae").submodule_search_locations)[0]
libs = os.path.join(os.path.dirname(pkg), "scikit_sundae.libs")
core = ctypes.CDLL(glob.glob(libs + "/libsundials_core-*.so*")[0], mode=os.RTLD_LOCAL)
ida = ctypes.CDLL(glob.glob(libs + "/libsundials_ida-*.so*")[0], mode=os.RTLD_LOCAL)
assert 'SUNDIALS_INT_TYPE = "int"' in open(pkg + "/py_config.pxi").read()
ix, P_, R = ctypes.c_int32, c_void_p, c_double
def fn(lib, name, res, *args):
    f = getattr(lib, name); f.restype, f.argtypes = res, list(args); return f
SUNContext_Create = fn(core, "SUNContext_Create", c_int, c_int, POINTER(c_void_p))
N_VGetArrayPointer = fn(core, "N_VGetArrayPointer", c_void_p, P_)
N_VSetArrayPointer = fn(core, "N_VSetArrayPointer", None, c_void_p, P_)
N_VNew_Serial = fn(ida, "N_VNew_Serial", P_, ix, P_)
SUNDenseMatrix = fn(ida, "SUNDenseMatrix", P_, ix, ix, P_)
SUNLinSol_Dense = fn(ida, "SUNLinSol_Dense", P_, P_, P_, P_)
IDACreate = fn(ida, "IDACreate", P_, P_)
IDAInit = fn(ida, "IDAInit", c_int, P_, c_void_p, R, P_, P_)
IDASVtolerances = fn(ida, "IDASVtolerances", c_int, P_, R, P_)
IDASetUserData = fn(ida, "IDASetUserData", c_int, P_, c_void_p)
IDASetLinearSolver = fn(ida, "IDASetLinearSolver", c_int, P_, P_, P_)
IDASetJacFn = fn(ida, "IDASetJacFn", c_int, P_, c_void_p)
IDASetMaxNonlinIters = fn(ida, "IDASetMaxNonlinIters", c_int, P_, c_int)
IDASetMaxConvFails = fn(ida, "IDASetMaxConvFails", c_int, P_, c_int)
IDARootInit = fn(ida, "IDARootInit", c_int, P_, c_int, c_void_p)
IDASetRootDirection = fn(ida, "IDASetRootDirection", c_int, P_, POINTER(c_int))
IDASetId = fn(ida, "IDASetId", c_int, P_, P_)
IDASetInitStep = fn(ida, "IDASetInitStep", c_int, P_, R)
IDASetMinStep = fn(ida, "IDASetMinStep", c_int, P_, R)
IDASetMaxStep = fn(ida, "IDASetMaxStep", c_int, P_, R)
IDASetMaxOrd = fn(ida, "IDASetMaxOrd", c_int, P_, c_int)
IDASetMaxNumSteps = fn(ida, "IDASetMaxNumSteps", c_int, P_, c_long)
IDASetStopTime = fn(ida, "IDASetStopTime", c_int, P_, R)
IDASolve = fn(ida, "IDASolve", c_int, P_, R, POINTER(c_double), P_, P_, c_int)
counters = {k: fn(ida, f"IDAGet{k}", c_int, P_, POINTER(c_long)) for k in ("NumSteps", "NumResEvals", "NumJacEvals")}
mark("load IDA")

# -- the scene's packed inputs and the user-data table (dynsim.ida_direct._UserData) ------------------------
Z = np.load(HERE + "/scene.npz")
n = int(Z["n"])
arrays = {k: np.ascontiguousarray(Z[k]) for k in ("dims", "P", "B", "mass", "S", "rows", "cols", "keep", "pwl_t", "pwl_v")}
arrays["scal"] = Z["scal0"].copy()
arrays["cnt"] = np.zeros(4, np.int64)
arrays["vals"] = np.zeros(len(arrays["rows"]))
order = ["dims", "scal", "cnt", "P", "B", "mass", "S", "rows", "cols", "keep", "vals", "pwl_t", "pwl_v"]  # T_*
table = (c_void_p * len(order))(*[arrays[k].ctypes.data for k in order])
y0, yp0 = Z["y0"].copy(), Z["yp0"].copy()

# the rows cfunc (kernel.rows, as system.rhs calls it): f(0, y0) * mass must give the captured yp0's
# differential entries
rows_ok = "n/a"
if "rows" in addr:
  rows_fn = ctypes.CFUNCTYPE(c_int, R, c_void_p, R, R, R, R, R, c_void_p, ctypes.c_int64, c_void_p, ctypes.c_int64,
                           c_void_p, ctypes.c_int64)(addr["rows"])
  f = np.empty(n)
  s = arrays["scal"]
  vs0 = s[0] + s[1] * np.sin(2 * np.pi * s[2] * 0.0)  # the sine drive at t = 0 (bias + amp sin)
  rc = rows_fn(0.0, y0.ctypes.data, vs0, 0.0, 0.0, 0.0, float(Z["lam_max0"]), arrays["P"].ctypes.data, len(arrays["P"]),
               arrays["B"].ctypes.data, len(arrays["B"]), f.ctypes.data, n)
  diff = arrays["mass"] != 0
  rows_ok = rc == 0 and np.array_equal((f * arrays["mass"])[diff], yp0[diff])
mark("scene inputs + rows check")

# -- IDA, in dynsim.ida_direct._Solver.start's order ---------------------------------------------------------
ctx = c_void_p()
assert SUNContext_Create(0, byref(ctx)) == 0
yy, yp, atol, idv = (N_VNew_Serial(n, ctx) for _ in range(4))
view = lambda v: np.ctypeslib.as_array(ctypes.cast(N_VGetArrayPointer(v), POINTER(c_double)), (n,))
view(yy)[:], view(yp)[:], view(atol)[:] = y0, yp0, Z["atol"]
view(idv)[:] = 1.0
view(idv)[Z["algebraic"]] = 0.0
A = SUNDenseMatrix(n, n, ctx)
LS = SUNLinSol_Dense(yy, A, ctx)
mem = c_void_p(IDACreate(ctx))
chk = lambda flag, what: flag >= 0 or sys.exit(f"{what} failed: {flag}")
chk(IDASetUserData(mem, ctypes.addressof(table)), "IDASetUserData")
chk(IDAInit(mem, addr["residual"], 0.0, yy, yp), "IDAInit")
chk(IDASVtolerances(mem, float(Z["rtol"]), atol), "IDASVtolerances")
chk(IDASetLinearSolver(mem, LS, A), "IDASetLinearSolver")
chk(IDASetJacFn(mem, addr["jacobian"]), "IDASetJacFn")
chk(IDASetMaxNonlinIters(mem, 4), "")
chk(IDASetMaxConvFails(mem, 10), "")
dirs = Z["directions"]
if len(dirs):
    chk(IDARootInit(mem, len(dirs), addr["root"]), "IDARootInit")
    rd = (c_int * len(dirs))(*dirs)
    chk(IDASetRootDirection(mem, rd), "")
chk(IDASetId(mem, idv), "")
chk(IDASetInitStep(mem, float(Z["first_step"])), "")
chk(IDASetMinStep(mem, 0.0), "")
chk(IDASetMaxStep(mem, float(Z["max_step"])), "")
chk(IDASetMaxOrd(mem, int(Z["max_order"])), "")
chk(IDASetMaxNumSteps(mem, 100001), "")
t_end = float(Z["t_end"])
chk(IDASetStopTime(mem, t_end), "")
# the stepping loop: every accepted step into a preallocated array (the row thinning is left out)
cap = 200000
ts, ys = np.empty(cap), np.empty((cap, n))
ys_v = N_VNew_Serial(n, ctx); yps_v = N_VNew_Serial(n, ctx)
tret = c_double()
k, t_solve = 0, time.perf_counter()
while True:
    N_VSetArrayPointer(ys[k].ctypes.data, ys_v)
    flag = IDASolve(mem, t_end, byref(tret), ys_v, yps_v, 2)  # IDA_ONE_STEP
    if flag < 0:
        sys.exit(f"IDASolve failed: {flag} at t = {tret.value}")
    ts[k] = tret.value
    k += 1
    if flag == 2:
        continue  # a root (vhb_sine's Gent lock, direction -1, is never met)
    if tret.value >= t_end:
        break
t_solve = time.perf_counter() - t_solve
mark("IDA solve")
c = {}
for name, g in counters.items():
    v = c_long(); g(mem, byref(v)); c[name] = v.value
same_end = np.array_equal(ys[k - 1], Z["ref_y"][-1])
ok = (isinstance(rows_ok, str) or bool(rows_ok)) and same_end and c["NumSteps"] == int(Z["ref_steps"]) and c["NumResEvals"] == int(Z["ref_res"]) \
    and c["NumJacEvals"] == int(Z["ref_jac"])
prev, parts = T_START, []
for what, t in marks.items():
    parts.append(f"{what} {t - prev:.4f}")
    prev = t
print(f"loader={loader} ok={ok} steps={c['NumSteps']} res={c['NumResEvals']} jac={c['NumJacEvals']} "
      f"final state identical={same_end} rows check={rows_ok} solve {t_solve:.4f} s | " + "; ".join(parts)
      + f" | load detail {({k: round(v, 4) for k, v in T_load.items()})} | numba imported={'numba' in sys.modules} "
      f"llvmlite imported={'llvmlite' in sys.modules} scipy imported={'scipy' in sys.modules} "
      f"| total in-process {time.perf_counter() - T_START:.4f} s")
