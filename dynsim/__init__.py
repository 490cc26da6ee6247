"""dynsim: circuit-level dynamic simulator for dielectric elastomer actuators.

The physics contract is MODEL.md (shipped as docs/model.md); the way through is
scene -> plan -> system -> solve | linearize -> result -> analyses (docs/architecture.md).
"""

from .errors import DynsimError, SceneError, SolverError, SpiceError
from .scene import Scene
from .sweep import sweep  # the function; its module: ``from dynsim.sweep import ...`` (docs/sweeps.md)

__all__ = ["Scene", "sweep", "DynsimError", "SceneError", "SolverError", "SpiceError"]
__version__ = "0.1.0"
