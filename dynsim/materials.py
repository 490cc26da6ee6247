"""Material presets: elastomers and electrodes, each with its source.

A preset is a plain dict of scene keys; a scene names it with ``preset = "..."`` and any key it states
overrides the preset's. Values are SI. Where a source does not give a parameter the model needs, the value
chosen here is marked as ours in ``notes``.
"""

from __future__ import annotations

import math

# Gent stand-in for an Arruda-Boyce network with locking stretch lam_L: the chains lock where
# I1 = 3 lam_L**2, so Jm = I1_lock - 3 = 3 (lam_L**2 - 1).
_WANG_LOCK_STRETCH = 5.99
_WANG_JM = 3.0 * (_WANG_LOCK_STRETCH**2 - 1.0)

ELASTOMERS: dict[str, dict] = {
    "VHB4910_Wang2016": {
        "shear_modulus_Pa": 15.36e3,
        "lock_Jm": _WANG_JM,
        "relative_permittivity": 4.8,
        "density_kg_per_m3": 1000.0,
        "branches": [
            {"shear_modulus_Pa": 26.06e3, "relaxation_time_s": 0.6074},
            {"shear_modulus_Pa": 26.53e3, "relaxation_time_s": 6.56},
            {"shear_modulus_Pa": 10.83e3, "relaxation_time_s": 61.25},
        ],
        "citation": "Wang, Decker, Henann & Chester, J. Mech. Phys. Solids 93 (2016): VHB 4910 parameters",
        "notes": "Arruda-Boyce equilibrium network (locking stretch 5.99) represented by Gent with "
                 "Jm = 3 (5.99**2 - 1) = 104.6; non-equilibrium branches taken neo-Hookean (J_k = inf), our choice.",
    },
    "VHB4910_Hossain2012": {
        "shear_modulus_Pa": 13.7e3,
        "lock_Jm": math.inf,
        "relative_permittivity": 4.7,
        "density_kg_per_m3": 960.0,
        "branches": [
            {"shear_modulus_Pa": 56.4e3, "relaxation_time_s": 0.82},
            {"shear_modulus_Pa": 31.5e3, "relaxation_time_s": 10.7},
            {"shear_modulus_Pa": 19.8e3, "relaxation_time_s": 500.0},
        ],
        "citation": "Hossain, Vu & Steinmann, Comput. Mater. Sci. 59 (2012): VHB 4910 viscoelastic fit",
        "notes": "Purely mechanical study: relative permittivity 4.7 and density 960 kg/m3 are the usual "
                 "VHB 4910 values (our choice); springs neo-Hookean.",
    },
    "Sylgard184_10to1": {
        "shear_modulus_Pa": 0.44e6,
        "lock_Jm": math.inf,
        "relative_permittivity": 2.7,
        "density_kg_per_m3": 1030.0,
        "branches": [],
        "citation": "Seed tutorial, Table I (PDMS Sylgard 184, 10:1)",
        "notes": "Elastic set only; neo-Hookean.",
    },
    "acrylic_seed": {
        "shear_modulus_Pa": 0.3e6,
        "lock_Jm": math.inf,
        "relative_permittivity": 5.5,
        "density_kg_per_m3": 960.0,
        "branches": [],
        "citation": "Seed tutorial, Table I (acrylic)",
        "notes": "The extracted table reads '55' for the permittivity; the extraction drops decimal points "
                 "(LDPE reads '22' for 2.2), so 5.5 is taken.",
    },
    "Ecoflex_seed": {
        "shear_modulus_Pa": 0.1e6,
        "lock_Jm": math.inf,
        "relative_permittivity": 3.2,
        "density_kg_per_m3": 1050.0,
        "branches": [],
        "citation": "Seed tutorial, Table I (Ecoflex)",
        "notes": "Elastic set only; neo-Hookean.",
    },
}

ELECTRODES: dict[str, dict] = {
    "cnt_mat": {
        "law": "percolation",
        "sheet_resistance_ohm_per_sq": 1.0e6,
        "density_ratio": 3.0,
        "exponent": 1.8,
        "thickness_m": 0.0,
        "shear_modulus_Pa": 0.0,
        "citation": "Seed tutorial Sec. V A-C: percolating CNT mat, sigma_sq = sigma0 (rho - rho_c)**t, t = 1.8 measured",
        "notes": "Sheet resistance at rest (MOhm/sq range, seed Sec. VI) and rho0/rho_c = 3 are representative "
                 "values of ours; loss of percolation at lam1 lam2 = 3.",
    },
    "carbon_grease": {
        "law": "constant",
        "sheet_resistance_ohm_per_sq": 1.0e4,
        "density_ratio": 2.0,
        "exponent": 1.8,
        "thickness_m": 0.0,
        "shear_modulus_Pa": 0.0,
        "citation": "Carbon grease electrodes: a fluid film with no stiffness, roughly constant sheet resistance",
        "notes": "10 kOhm/sq is a representative value of ours; the film adds no stress.",
    },
}

#: Keys of a preset that document it rather than set a scene parameter.
DOC_KEYS = ("citation", "notes")


def preset_values(table: dict[str, dict], name: str) -> dict:
    """Scene keys of preset ``name`` from ``table`` (without its citation), as a fresh copy."""
    import copy

    values = copy.deepcopy(table[name])
    for k in DOC_KEYS:
        values.pop(k, None)
    return values
