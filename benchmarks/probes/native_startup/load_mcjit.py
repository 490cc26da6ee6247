"""Candidate (a): numba's object code of the cfuncs loaded by llvmlite's MCJIT alone (no numba import)."""
import json, os, time
HERE = os.path.dirname(os.path.abspath(__file__))

def load(obj_path=HERE + "/cb.numba.o", meta_path=HERE + "/meta.json"):
    """{callback name: address} of the cfuncs in numba's object file."""
    T = {}
    t0 = time.perf_counter()
    import llvmlite.binding as llvm
    T["import llvmlite.binding"] = time.perf_counter() - t0
    from helpers import numba_helpers
    t0 = time.perf_counter()
    helpers, *_keep = numba_helpers()
    for name, addr in helpers.items():
        llvm.add_symbol(name, addr)
    T["numba helpers"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    tm = llvm.Target.from_default_triple().create_target_machine(
        cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(), opt=0, reloc="static",
        codemodel="jitdefault", jit=True)
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), tm)
    T["engine"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    engine.add_object_file(llvm.ObjectFileRef.from_data(open(obj_path, "rb").read()))
    engine.finalize_object()
    meta = json.load(open(meta_path))
    addr = {k: engine.get_function_address(sym) for k, sym in meta["symbols"].items()}
    T["load object + resolve"] = time.perf_counter() - t0
    assert all(addr.values()), addr
    load.keep = (engine, tm, _keep)  # the engine owns the code: keep it alive
    return addr, T

if __name__ == "__main__":
    t0 = time.perf_counter()
    import numpy
    import sys; sys.path.insert(0, HERE)
    t1 = time.perf_counter()
    addr, T = load()
    print(f"numpy {t1-t0:.4f}", {k: round(v, 4) for k, v in T.items()}, f"total {time.perf_counter()-t0:.4f}",
          "numba" in sys.modules)
