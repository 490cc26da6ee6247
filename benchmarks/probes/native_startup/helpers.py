"""The C helpers numba's compiled code calls (numba_*, NRT_*), found without importing numba: numba's two
extension modules (_helperlib, _nrt_python) loaded by file, outside the numba package. Their module init
needs only numpy's C API. Returns {symbol: address}."""
import importlib.machinery, importlib.util, os, sys

def _load_ext(name, path):
    loader = importlib.machinery.ExtensionFileLoader(name, path)
    spec = importlib.util.spec_from_file_location(name, path, loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod

def numba_helpers():
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    # the installed numba's directory, found on sys.path without running its __init__
    root = next(os.path.join(p, "numba") for p in sys.path
                if os.path.isfile(os.path.join(p, "numba", "_helperlib" + suffix)))
    helper = _load_ext("numba._helperlib", os.path.join(root, "_helperlib" + suffix))
    nrt = _load_ext("numba.core.runtime._nrt_python", os.path.join(root, "core", "runtime", "_nrt_python" + suffix))
    out = {}
    for py_name, addr in helper.c_helpers.items():
        out["numba_" + py_name] = addr
    for py_name, addr in nrt.c_helpers.items():
        out[py_name if py_name.startswith("_") else "NRT_" + py_name] = addr
    return out, helper, nrt
