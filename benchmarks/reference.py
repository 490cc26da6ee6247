"""The benchmark reference scene of issue 3: equibiaxial Gent film, one viscous branch, inertia, N-segment
line with stretch-dependent sheet resistance, 1500 V bias + 1000 V sine at 200 Hz for 50 ms."""

from dynsim.scene import Scene


def reference_scene(N: int = 64, rtol: float = 1e-6, linear_solver: str = "auto", ledger: bool = False) -> Scene:
    return Scene.from_dict({
        "scene": {"name": f"bench_N{N}", "description": "issue 3 benchmark reference"},
        "device": {"mode": "equibiaxial", "layers": 1, "layer_thickness_m": 1e-3, "length_m": 0.02, "width_m": 0.02},
        "elastomer": {"shear_modulus_Pa": 15.36e3, "lock_Jm": 104.6, "relative_permittivity": 4.8,
                      "density_kg_per_m3": 1000.0,
                      "branches": [{"shear_modulus_Pa": 26.06e3, "relaxation_time_s": 0.6074}]},
        # memory off: the hysteresis needs a per-step update that solve_ivp cannot do, and the comparison must
        # integrate the same equations
        "electrodes": {"law": "percolation", "sheet_resistance_ohm_per_sq": 1e6, "density_ratio": 3.0,
                       "exponent": 1.8, "memory": False},
        "drive": {"waveform": "sine", "bias_V": 1500.0, "amplitude_V": 1000.0, "frequency_Hz": 200.0,
                  "series_resistance_ohm": 1e3},
        "load": {"prestretch": 1.5},
        # scipy integrates the equations only: dynsim watches no events here either (same work)
        "events": {"pull_in": "off", "gent_lock": "off", "percolation_loss": "off"},
        "analysis": {"kind": "transient", "t_end_s": 0.05, "segments": N, "rtol": rtol,
                     "linear_solver": linear_solver, "ledger": ledger, "output_points": 2001,
                     "output_grid": "uniform"},  # errors are measured on 2001 uniform samples
    })
