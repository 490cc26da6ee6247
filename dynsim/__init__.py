"""dynsim: circuit-level dynamic simulator for dielectric elastomer actuators.

The physics contract is MODEL.md (shipped as docs/model.md); the way through is
scene -> plan -> system -> solve | linearize -> result -> analyses (docs/architecture.md).
"""

import importlib
import sys
import types

from .errors import DynsimError, SceneError, SolverError, SpiceError
from .scene import Scene

__all__ = ["Scene", "sweep", "DynsimError", "SceneError", "SolverError", "SpiceError"]
__version__ = "0.1.0"


class _Package(types.ModuleType):
    """``dynsim.sweep`` is the function (docs/sweeps.md), its module ``dynsim.sweep`` is imported on first use
    (a run does not need its reports, hashing and pool: issue 12 item 5). The import system binds a loaded
    submodule as an attribute of its package; here that binding is not allowed to replace the function."""

    @property
    def sweep(self):
        return importlib.import_module(".sweep", __name__).sweep

    @sweep.setter
    def sweep(self, value):  # the import system binding the submodule: the attribute stays the function
        if not isinstance(value, types.ModuleType):
            raise AttributeError("dynsim.sweep is the sweep function; it cannot be reassigned")


sys.modules[__name__].__class__ = _Package
