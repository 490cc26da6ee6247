"""The callbacks' guards in a numba-free process: an exception raised inside the kernel (here numba's
ZeroDivisionError from P[C0_SEG] = 0) must make the residual return -1, a non-finite value must return 1."""
import ctypes, sys, os
import numpy as np
HERE = os.path.dirname(os.path.abspath(__file__)); sys.path.insert(0, HERE)
loader = sys.argv[1]
addr, _ = __import__("load_" + loader).load()
Z = np.load(HERE + "/scene.npz")
n = int(Z["n"])
arrays = {k: np.ascontiguousarray(Z[k]) for k in ("dims", "P", "B", "mass", "S", "rows", "cols", "keep", "pwl_t", "pwl_v")}
arrays["scal"] = Z["scal0"].copy(); arrays["cnt"] = np.zeros(4, np.int64); arrays["vals"] = np.zeros(len(arrays["rows"]))
order = ["dims", "scal", "cnt", "P", "B", "mass", "S", "rows", "cols", "keep", "vals", "pwl_t", "pwl_v"]
table = (ctypes.c_void_p * 13)(*[arrays[k].ctypes.data for k in order])
def nvec(a):  # a serial N_Vector as the callbacks read it: v[0] -> content, content word 1 (int32 index) -> data
    content = (ctypes.c_void_p * 2)(len(a), a.ctypes.data)  # {int32 length, int32 own_data}, data
    v = (ctypes.c_void_p * 1)(ctypes.addressof(content)); nvec.keep.append((content, v)); return ctypes.addressof(v)
nvec.keep = []
res_fn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)(addr["residual"])
y, yp, r = Z["y0"].copy(), Z["yp0"].copy(), np.zeros(n)
args = (nvec(y), nvec(yp), nvec(r), ctypes.addressof(table))
print("good state:", res_fn(0.0, *args), "max |res|", abs(r).max())
y_bad = y.copy(); y[int(Z["iL"])] = np.nan
print("NaN stretch:", res_fn(1e-6, *args))
y[:] = Z["y0"]; arrays["P"][3] = 0.0  # C0_SEG = 0: 1/C0 raises ZeroDivisionError in numba's python error model
print("division by zero inside the kernel:", res_fn(2e-6, *args))
print("still alive")
print("numba imported after the error paths:", "numba" in sys.modules)
