import math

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
