"""Candidate (c): the cfuncs' IR compiled position-independent, linked with shim.c into libdynsim_cb.so
(gcc); loaded with ctypes, the shim's table filled with numba's helper addresses. No numba, no llvmlite."""
import ctypes, json, os, time
HERE = os.path.dirname(os.path.abspath(__file__))
SHIM_ORDER = ["numba_do_raise", "numba_unpickle", "numba_runtime_build_excinfo_struct", "numba_gil_ensure",
              "numba_gil_release", "numba_xxdot", "NRT_Allocate", "NRT_Free", "NRT_MemInfo_alloc",
              "NRT_MemInfo_alloc_aligned", "NRT_MemInfo_call_dtor"]

def load(so_path=HERE + "/libdynsim_cb.so", meta_path=HERE + "/meta.json"):
    T = {}
    t0 = time.perf_counter()
    lib = ctypes.CDLL(so_path, mode=os.RTLD_LOCAL)
    T["dlopen"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    from helpers import numba_helpers
    helpers, *keep = numba_helpers()
    table = (ctypes.c_void_p * len(SHIM_ORDER)).in_dll(lib, "dynsim_numba_helpers")
    for i, name in enumerate(SHIM_ORDER):
        table[i] = helpers[name]
    T["numba helpers"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    meta = json.load(open(meta_path))
    addr = {k: ctypes.cast(lib[sym], ctypes.c_void_p).value for k, sym in meta["symbols"].items()}
    T["resolve"] = time.perf_counter() - t0
    load.keep = (lib, keep)
    return addr, T
