"""Numba's cached machine code, loaded without the cost of numba's first dispatch (issue 12 item 5).

In a fresh process, numba's first call of any cached function costs about 0.33 s before a single instruction of
it runs: ``Cache.load_overload`` first refreshes the CPU target context, which imports and installs every
typing and lowering registry of numba (``numba.np.arraymath`` among them, which imports ``scipy.linalg`` to
check for BLAS). None of that is needed to *run* code that is already compiled: it is for compiling. The code
itself is loaded by ``Cache._load_overload``: numba's index (checked against the source file's stamp), numba's
key (the signature, the CPU name and features, the hash of the bytecode and of the closure), numba's object
code handed to numba's own JIT engine.

:func:`load_cached` and :func:`cfunc` do exactly that load, skipping only the refresh, and install the result
where numba's dispatch puts it (an ``njit`` dispatcher's overloads; a ``cfunc``'s library and address);
:func:`install`, called at the end of a module, makes each of its cached dispatchers do it on its first call
from Python, so that a run loads what it calls and nothing else. So:

- the machine code is numba's, to the bit, and is invalidated exactly as numba's cache is (numba's own index
  and key decide: an edited source file or another CPU means no load);
- everything numba does on a cache hit is done (the NRT runtime initialised, the environment set, the user
  function registered), so later compiles in the same process work as usual;
- anything not loaded (no cache yet, a stale cache, a call with other argument types) goes through numba's
  normal path, which compiles, refreshes the cache and pays the refresh once. ``DYNSIM_NATIVE=0`` turns this
  module off (numba's own loading everywhere), for debugging and for the tests that compare the two.

This uses numba internals (``Cache._index_key``, the cache file's ``_load_index`` and ``_data_path``, the
cache implementation's ``rebuild``, ``environment._rebuild_env``, a dispatcher's ``_compile_for_args``);
:data:`TESTED_NUMBA` is the numba release series it was written against, and any other version takes numba's
path. ``tests/test_startup_native.py`` checks the trajectory against numba's own loading, bit for bit.
"""

from __future__ import annotations

import io
import os
import pickle
import sys
from typing import Callable

#: Set to ``0`` to load every compiled function through numba's own dispatch (the reference behaviour).
NATIVE_ENV = "DYNSIM_NATIVE"
#: The numba release series whose cache internals this module calls; another version uses numba's own path.
TESTED_NUMBA = ("0.68.",)
#: The qualified names of the functions loaded here in this process (diagnostics and tests).
LOADED: list[str] = []


def enabled() -> bool:
    """Whether the refresh-free loading is on: not turned off by :data:`NATIVE_ENV`, numba's JIT not disabled,
    and numba of a :data:`TESTED_NUMBA` series."""
    if os.environ.get(NATIVE_ENV, "1").strip() == "0":
        return False
    import numba
    from numba.core import config

    return not config.DISABLE_JIT and numba.__version__.startswith(TESTED_NUMBA)


def _load(cache, sig, target_context):
    """numba's ``Cache.load_overload`` without ``target_context.refresh()``: the CompileResult or None.

    As ``Cache._load_overload``, with one change in unpickling the entry (:class:`_Unpickler`)."""
    from numba.core.runtime import rtsys

    if not cache._enabled:
        return None
    rtsys.initialize(target_context)  # NRT symbols and its atomic helpers, as the refresh would set up first
    with cache._guard_against_spurious_io_errors():
        key = cache._index_key(sig, target_context.codegen())
        files = cache._cache_file
        name = files._load_index().get(key)
        if name is None:
            return None
        try:
            with open(files._data_path(name), "rb") as fh:
                data = _Unpickler(io.BytesIO(fh.read())).load()
        except OSError:
            return None
        return cache._impl.rebuild(target_context, data)
    return None  # the guard swallowed an I/O error: numba's path will report or recompile


def _rebuild_env(modname, consts, env_name):
    """numba's ``environment._rebuild_env``, except for the environment of one of numba's own implementation
    modules that is not imported yet: its globals are a stub instead of the module's namespace.

    A nopython function's environment is read by its code for ``consts`` only (boxing, exceptions); the
    globals serve object mode. Importing the module would cost more than the whole load: np.interp's
    implementation lives in ``numba.np.arraymath``, whose import imports ``scipy.linalg`` (0.15 s) to check
    for BLAS."""
    from numba.core import environment

    env = environment.lookup_environment(env_name)
    if env is not None:
        return env
    if modname.startswith("numba.") and modname not in sys.modules:
        env = environment.Environment({"__name__": modname})
        env.consts[:] = consts
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
        return env
    return environment._rebuild_env(modname, consts, env_name)


class _Unpickler(pickle.Unpickler):
    """numba's cache entries as ``pickle.loads`` reads them, environments through :func:`_rebuild_env`."""

    def find_class(self, module, name):
        if (module, name) == ("numba.core.environment", "_rebuild_env"):
            return _rebuild_env
        return super().find_class(module, name)


def _function_cache(obj):
    from numba.core.caching import FunctionCache

    cache = getattr(obj, "_cache", None)
    return cache if isinstance(cache, FunctionCache) else None


def load_cached(*dispatchers) -> int:
    """Install every overload numba has cached for each ``@njit(cache=True)`` dispatcher, as numba's dispatch
    would on the first call with those argument types; dispatchers that are already compiled, uncached or not
    dispatchers (``NUMBA_DISABLE_JIT``) are left alone.

    Parameters
    ----------
    *dispatchers
        numba ``CPUDispatcher`` objects.

    Returns
    -------
    int
        The number of overloads loaded (0 when off, or nothing is cached and fresh).
    """
    if not enabled():
        return 0
    from numba.core import sigutils
    from numba.core.compiler_lock import global_compiler_lock

    loaded = 0
    for disp in dispatchers:
        cache = _function_cache(disp)
        if cache is None or disp.overloads or not getattr(disp, "_can_compile", False):
            continue
        ctx = disp.targetctx
        try:
            with global_compiler_lock:
                codegen = ctx.codegen()
                # numba's index: empty when the source file's stamp changed; a key of another CPU or other
                # bytecode is skipped (its signature's current key differs), as numba's lookup would miss it
                for key in list(cache._cache_file._load_index()):
                    sig = key[0]  # the argument types, as Dispatcher.compile was given them
                    if cache._index_key(sig, codegen) != key or tuple(sigutils.normalize_signature(sig)[0]) in disp.overloads:
                        continue
                    cres = _load(cache, sig, ctx)
                    if cres is None or cres.objectmode:
                        continue
                    disp._cache_hits[sig] += 1  # what Dispatcher.compile does on a cache hit
                    ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
                    disp.add_overload(cres)
                    LOADED.append(disp.py_func.__qualname__)
                    loaded += 1
        except Exception:  # noqa: BLE001  (numba's own path loads or compiles it on the first call)
            continue
    return loaded


class _FirstCall:
    """Stands in for a dispatcher's ``_compile_for_args``, which numba's C dispatch calls when no compiled
    overload matches the arguments and which returns the function to call: it loads the cached overloads once
    (:func:`load_cached`), then hands over to numba's own ``_compile_for_args``, which types the arguments and
    returns the loaded overload that matches them, or compiles one."""

    def __init__(self, dispatcher):
        self.dispatcher = dispatcher

    def __call__(self, *args, **kws):
        disp = self.dispatcher
        try:
            del disp._compile_for_args  # numba's own method from now on
        except AttributeError:  # another thread was first
            pass
        load_cached(disp)
        return type(disp)._compile_for_args(disp, *args, **kws)


def install(namespace: dict) -> int:
    """Make every ``@njit(cache=True)`` dispatcher in ``namespace`` (a module's ``globals()``) load numba's
    cached code without the refresh on its first call from Python (:class:`_FirstCall`): only what a run
    calls is loaded. Calls from other compiled code are numba's business (typed at their compile). Returns
    the number of dispatchers prepared (0 when this module is off)."""
    if not enabled():
        return 0
    from numba.core.registry import CPUDispatcher

    n = 0
    for obj in list(namespace.values()):
        if isinstance(obj, CPUDispatcher) and _function_cache(obj) is not None and not obj.overloads:
            obj._compile_for_args = _FirstCall(obj)
            n += 1
    return n


def cfunc(sig) -> Callable:
    """``numba.cfunc(sig, cache=True)``, loading a cached callback without the refresh (numba compiles and
    caches it when there is no fresh cache entry, or when this module is off)."""
    from numba.core import sigutils
    from numba.core.ccallback import CFunc

    args, return_type = sigutils.normalize_signature(sig)

    def wrap(fn):
        cf = CFunc(fn, (args, return_type), locals={}, options={})
        cf.enable_caching()
        if not _load_cfunc(cf):
            cf.compile()
        return cf

    return wrap


def _load_cfunc(cf) -> bool:
    """CFunc.compile's cache-hit branch, with the refresh-free load; False when nothing was loaded."""
    if not enabled():
        return False
    from numba.core.compiler_lock import global_compiler_lock

    try:
        with global_compiler_lock:
            cres = _load(cf._cache, cf._sig, cf._targetdescr.target_context)
            if cres is None:
                return False
            cf._cache_hits += 1
            cf._library = cres.library
            cf._wrapper_name = cres.fndesc.llvm_cfunc_wrapper_name
            cf._wrapper_address = cf._library.get_pointer_to_function(cf._wrapper_name)
            LOADED.append(cf.__qualname__)
    except Exception:  # noqa: BLE001  (CFunc.compile loads or compiles it)
        return False
    return True
