import math

import numpy as np
import pytest

from dynsim.scene import Scene


def film(mode="equibiaxial", mu=1e5, Jm=math.inf, H=50e-6, **sections):
    """A minimal scene: one layer, given modulus and lock, any extra sections as dicts."""
    data = {
        "device": {"mode": mode, "layer_thickness_m": H},
        "elastomer": {"shear_modulus_Pa": mu, "lock_Jm": Jm, "relative_permittivity": 4.0},
    }
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


@pytest.fixture
def make_film():
    return film


def random_state(system, rng) -> np.ndarray:
    """A state near rest: stretch and viscous stretches within ~5 %, segment charges of a few hundred volts."""
    y = np.zeros(system.n)
    y[system.iL] = 0.05 * rng.standard_normal()
    if system.iW is not None:
        y[system.iW] = rng.standard_normal()
    y[system.sX] = 0.05 * rng.standard_normal(system.K)
    y[system.sU] = 300 + 100 * rng.standard_normal(system.N)
    return y


@pytest.fixture
def make_state():
    return random_state
