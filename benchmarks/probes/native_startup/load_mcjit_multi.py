"""MCJIT with one object per cfunc, as numba caches them (export_from_cache.py): several objects in one
engine, their shared helper functions (linkonce_odr, weak) defined in each."""
import json, os, time
HERE = os.path.dirname(os.path.abspath(__file__))

def load(meta_path=HERE + "/cache_meta.json"):
    T = {}
    t0 = time.perf_counter()
    import llvmlite.binding as llvm
    T["import llvmlite.binding"] = time.perf_counter() - t0
    from helpers import numba_helpers
    t0 = time.perf_counter()
    helpers, *keep = numba_helpers()
    for name, a in helpers.items():
        llvm.add_symbol(name, a)
    T["numba helpers"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    meta = json.load(open(meta_path))
    key = meta["key"]
    if key["cpu"] != llvm.get_host_cpu_name() or key["features"] != llvm.get_host_cpu_features().flatten():
        raise RuntimeError("object code built for another CPU")
    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    tm = llvm.Target.from_default_triple().create_target_machine(
        cpu=key["cpu"], features=key["features"], opt=0, reloc="static", codemodel="jitdefault", jit=True)
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), tm)
    for obj in meta["objects"].values():
        engine.add_object_file(llvm.ObjectFileRef.from_data(open(os.path.join(HERE, obj), "rb").read()))
    engine.finalize_object()
    addr = {k: engine.get_function_address(sym) for k, sym in meta["symbols"].items()}
    T["engine + load + resolve"] = time.perf_counter() - t0
    assert all(addr.values()), addr
    load.keep = (engine, tm, keep)
    return addr, T
