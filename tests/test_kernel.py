"""The compiled kernel (dynsim.kernel) evaluates the blocks' equations: rows, ledger rates and Jacobian
entries equal the block-by-block evaluation, the specification, in a matrix of configurations that exercises
every row and option of the blocks."""

import numpy as np
import pytest

from dynsim.scene import Scene
from dynsim.system import DeaSystem

BRANCHES = [{"shear_modulus_Pa": 40e3, "relaxation_time_s": 0.05, "lock_Jm": 30.0},
            {"shear_modulus_Pa": 20e3, "relaxation_time_s": 0.5}]
PERCOLATION = {"law": "percolation", "sheet_resistance_ohm_per_sq": 1e5, "density_ratio": 3.0}
IDEAL = {"sheet_resistance_ohm_per_sq": 0.0}
IDEAL_DRIVE = {"series_resistance_ohm": 0.0}

CASES = {
    "inertia_damped_percolation_memory": dict(membrane={"inertia": True, "damping_Pa_s": 3.0},
                                              electrodes={**PERCOLATION, "memory": True}),
    "pure_shear_inertia_no_memory": dict(mode="pure_shear", electrodes={**PERCOLATION, "memory": False}),
    "damped_no_inertia_limit": dict(membrane={"inertia": False, "damping_Pa_s": 5.0},
                                    drive={"current_limit_A": 1e-3}),
    "algebraic_pure_shear": dict(mode="pure_shear", membrane={"inertia": False}, electrodes=PERCOLATION),
    "clamp": dict(load={"kind": "clamp", "stretch": 1.2}, electrodes=PERCOLATION),
    "prescribed_history": dict(mode="pure_shear", load={"kind": "prescribed", "times_s": [0.0, 0.01],
                                                        "stretches": [1.0, 1.3]}),
    "loads_and_stiff_electrodes": dict(load={"spring_N_per_m": 20.0, "true_stress_Pa": 5e3, "dead_load_N": 0.3,
                                             "mass_kg": 1e-3},
                                       electrodes={**PERCOLATION, "thickness_m": 2e-6, "shear_modulus_Pa": 1e6,
                                                   "capacitance_factor": 0.8}),
    "pure_shear_stiff_electrodes_prestretch": dict(mode="pure_shear", load={"prestretch": 1.3},
                                                   electrodes={**PERCOLATION, "thickness_m": 3e-6,
                                                               "shear_modulus_Pa": 2e6}),
    "one_distributed_segment": dict(analysis={"segments": 1}, electrodes=PERCOLATION,
                                    membrane={"damping_Pa_s": 2.0}),
    "neo_hookean_no_branches": dict(elastomer={"lock_Jm": float("inf"), "branches": []}),
    "lumped": dict(analysis={"electrode_model": "lumped", "segments": 1}, electrodes=PERCOLATION),
    # random states stretch the mat past its threshold: both sides clip X at the same floor
    "past_percolation_threshold": dict(electrodes={**PERCOLATION, "density_ratio": 1.02, "memory": False}),
    "ideal_electrodes": dict(electrodes={"sheet_resistance_ohm_per_sq": 0.0}, analysis={"segments": 1}),
    # an ideal source on ideal electrodes: the charge row is algebraic, the ledger's current d(C v_s)/dt reads
    # the stretch rate of each kind of membrane row (state, damper, prescribed, quasi-static force balance)
    "ideal_source_inertia": dict(electrodes=IDEAL, drive=IDEAL_DRIVE, analysis={"segments": 1},
                                 load={"spring_N_per_m": 20.0, "true_stress_Pa": 5e3}),
    "ideal_source_damped": dict(electrodes=IDEAL, drive=IDEAL_DRIVE, analysis={"segments": 1},
                                membrane={"inertia": False, "damping_Pa_s": 5.0}),
    "ideal_source_quasi_static": dict(mode="pure_shear", electrodes=IDEAL, drive=IDEAL_DRIVE,
                                      analysis={"segments": 1}, membrane={"inertia": False},
                                      load={"spring_N_per_m": 20.0, "true_stress_Pa": 5e3}),
    "ideal_source_clamp": dict(electrodes=IDEAL, drive=IDEAL_DRIVE, analysis={"segments": 1},
                               load={"kind": "clamp", "stretch": 1.2}),
}


def build(mode="equibiaxial", ledger=True, **sections):
    data = {
        "device": {"mode": mode, "layer_thickness_m": 50e-6, "length_m": 0.01, "width_m": 0.01, "layers": 2},
        "elastomer": {"shear_modulus_Pa": 50e3, "lock_Jm": 40.0, "relative_permittivity": 4.0,
                      "branches": BRANCHES},
        "electrodes": {"law": "constant", "sheet_resistance_ohm_per_sq": 1e4},
        "drive": {"waveform": "sine", "bias_V": 200.0, "amplitude_V": 500.0, "frequency_Hz": 50.0,
                  "series_resistance_ohm": 2e3},
        "analysis": {"kind": "transient", "segments": 6, "ledger": ledger},
    }
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    sc = Scene.from_dict(data)
    a = sc.analysis
    return DeaSystem(sc, 1 if a.electrode_model == "lumped" else a.segments, a.electrode_model == "lumped",
                     sc.membrane.inertia and sc.load.kind == "force", ledger)


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("ledger", [False, True])
def test_kernel_equals_blocks(name, ledger, make_state):
    case = dict(CASES[name])
    s = build(case.pop("mode", "equibiaxial"), ledger, **case)
    rng = np.random.default_rng(7)
    for trial in range(4):
        y = make_state(s, rng)
        s.lam_max = s.lam0 + (0.2 if trial % 2 else -0.2)  # above and below the remembered maximum
        t = 0.0037 + 0.001 * trial
        f_k, f_b = s.rhs(t, y), s.rhs_blocks(t, y)
        scale = np.maximum(np.abs(f_b), 1e-300)
        assert np.max(np.abs(f_k - f_b) / scale) < 1e-11, (name, np.argmax(np.abs(f_k - f_b) / scale))
        J_k, J_b = s.jac_values(t, y), s.jac_values_blocks(t, y)
        row_scale = np.zeros(s.n)
        np.maximum.at(row_scale, s.pat_rows, np.abs(J_b))
        err = np.abs(J_k - J_b) / np.maximum(row_scale[s.pat_rows], 1e-300)
        assert np.max(err) < 1e-11, (name, s.pat_rows[np.argmax(err)], s.pat_cols[np.argmax(err)])
        res = np.empty(s.n)
        yp = rng.standard_normal(s.n)
        s.residual(t, y, yp, res)
        assert np.allclose(res, s.mass * yp - f_b, rtol=1e-11, atol=1e-300)
        res_c = np.empty(s.n)
        s.residual_function()(t, y, yp, res_c)
        assert np.array_equal(res, res_c)
