"""The production route for the MCJIT artifact: in a process where numba has just loaded dynsim's cfuncs from
its cache (no recompilation, no IR: inspection is disabled for cached code), take each cfunc library's object
code as numba cached it and write it out with the symbol names and a validation key. Run with cwd
/work/wt/merge12, PYTHONPATH=/work/wt/merge12, NUMBA_CACHE_DIR=/tmp/probe-startup/nbcache."""
import hashlib, json, os, sys, time
HERE = os.path.dirname(os.path.abspath(__file__))
t0 = time.perf_counter()
import numba, llvmlite, llvmlite.binding as llvm
from numba.core import codegen
# numba hands a cached object to MCJIT and drops it; keep a copy as it is unserialized (kind 'object')
SEEN = {}
_orig = codegen.CPUCodeLibrary._unserialize.__func__
def _spy(cls, cg, state):
    name, kind, data = state
    lib = _orig(cls, cg, state)
    if kind == "object":
        SEEN[id(lib)] = data[0]
    return lib
codegen.CPUCodeLibrary._unserialize = classmethod(_spy)
from dynsim import kernel as K, ida_direct as D
cbs = dict(zip(("residual", "jacobian", "root"), K.ida_callbacks()))
t1 = time.perf_counter()
out = dict(objects={}, symbols={})
for name, cb in cbs.items():
    blob = SEEN[id(cb._library)]  # numba's cached object code (static relocation, large code model)
    path = f"{HERE}/cache_{name}.o"
    open(path, "wb").write(blob)
    out["objects"][name], out["symbols"][name] = os.path.basename(path), cb.native_name
src = b"".join(open(f, "rb").read() for f in (K.__file__, D.__file__))
out["key"] = dict(sources_sha256=hashlib.sha256(src).hexdigest(), numba=numba.__version__, llvmlite=llvmlite.__version__,
                  python=sys.implementation.cache_tag, cpu=llvm.get_host_cpu_name(),
                  features=llvm.get_host_cpu_features().flatten(), format=1)
json.dump(out, open(HERE + "/cache_meta.json", "w"), indent=1)
print(f"numba import + cfuncs from cache {t1 - t0:.3f} s; export {time.perf_counter() - t1:.4f} s;",
      {k: os.path.getsize(f"{HERE}/{v}") for k, v in out["objects"].items()})
