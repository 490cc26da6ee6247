import time; t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import sys; sys.path.insert(0, "/tmp/probe-startup")
from helpers import numba_helpers
h, a, b = numba_helpers()
t2 = time.perf_counter()
print(f"numpy {t1-t0:.4f} helpers {t2-t1:.4f}", len(h), "numba" in sys.modules, sorted(k for k in h if k.startswith("NRT"))[:40])
need = "NRT_Allocate NRT_Free NRT_MemInfo_alloc NRT_MemInfo_alloc_aligned NRT_MemInfo_call_dtor numba_do_raise numba_gil_ensure numba_gil_release numba_runtime_build_excinfo_struct numba_unpickle numba_xxdot".split()
print("missing:", [s for s in need if s not in h])
