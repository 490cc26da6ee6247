"""A stand-in for numba (measurement only): decorators return the function, types are placeholders. It lets
dynsim's modules import without numba so that their own import time can be measured."""
class _Any:
    def __init__(self, name="x"): self.name = name
    def __getattr__(self, n): return _Any(n)
    def __call__(self, *a, **k): return _Any()
    def __getitem__(self, k): return _Any()
    def __hash__(self): return hash(self.name)
    def __eq__(self, o): return self is o
def _deco(*a, **k):
    if a and callable(a[0]) and not k and len(a) == 1:
        return a[0]
    return lambda f: f
njit = jit = cfunc = generated_jit = vectorize = guvectorize = _deco
types = _Any("types")
carray = farray = _Any("carray")
prange = range
__version__ = "stub"
