"""Stress scenes for tests/test_stress.py: numerically hard but valid, each with the outcome it must end in.

Each case is a scene (plain data) and the outcome the run must reach: ``"ledger"`` (it completes and the energy
ledger closes within ``ledger_factor x rtol``) or the name of the physical event that must stop it. Kept apart
from the test so that the benchmark and a user can run the same cases.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dynsim import builtin
from dynsim.scene import Scene


@dataclass
class StressCase:
    name: str
    scene: Scene
    outcome: str  # "ledger" or the event that must stop the run
    wall_limit_s: float = 60.0  # no hang: the run must end within this (generous: a shared 2-core machine)
    ledger_factor: float = 100.0
    slow: bool = False
    checks: dict = field(default_factory=dict)
    known_defect: str = ""  # a measured, open defect: the case is expected to fail (strict) until it is fixed


def _film(**sections) -> Scene:
    data = {
        "device": {"mode": "equibiaxial", "layer_thickness_m": 50e-6, "length_m": 0.01, "width_m": 0.01},
        "elastomer": {"shear_modulus_Pa": 50e3, "relative_permittivity": 4.0},
        "electrodes": {"law": "constant", "sheet_resistance_ohm_per_sq": 1e3},
        "drive": {"series_resistance_ohm": 1e3},
        "analysis": {"kind": "transient", "segments": 4, "rtol": 1e-6},
    }
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return Scene.from_dict(data)


def cases() -> list[StressCase]:
    out = []
    # snap-through under voltage control: past the EMI with no equilibrium to hold it (seed Sec. III B)
    out.append(StressCase("snap_through_voltage", builtin.load("vhb_pull_in"), "pull_in"))
    # the same Gent film under charge control (a current-limited source far above the EMI voltage): charge
    # control has no instability, the film passes the EMI stretch continuously onto the stiffening branch
    out.append(StressCase("snap_through_charge", _film(
        elastomer={"lock_Jm": 15.0}, membrane={"damping_Pa_s": 50.0},
        drive={"waveform": "dc", "amplitude_V": 6000.0, "current_limit_A": 2e-5, "series_resistance_ohm": 1e3},
        events={"pull_in": "flag"}, analysis={"t_end_s": 0.1}), "ledger", checks={"passes_emi": True}))
    # approach to the Gent lock: a film with Jm = 5 (no fold) driven far up its stiffening branch
    out.append(StressCase("gent_lock", _film(
        elastomer={"lock_Jm": 5.0}, drive={"waveform": "step", "amplitude_V": 30000.0, "rise_s": 1e-3},
        analysis={"t_end_s": 0.01}), "gent_lock"))
    # loss of percolation: a mat just above its threshold, stretched by the voltage
    out.append(StressCase("percolation_loss", _film(
        elastomer={"lock_Jm": 5.0},
        electrodes={"law": "percolation", "density_ratio": 1.2, "sheet_resistance_ohm_per_sq": 1e3},
        drive={"waveform": "step", "amplitude_V": 30000.0, "rise_s": 1e-3}, analysis={"t_end_s": 0.01}),
        "percolation_loss"))
    # an electrode RC of ~1 ns beside a viscous time of 1000 s in one run
    out.append(StressCase("rc_1ns_viscous_1000s", _film(
        elastomer={"branches": [{"shear_modulus_Pa": 30e3, "relaxation_time_s": 1000.0}]},
        electrodes={"sheet_resistance_ohm_per_sq": 1.0}, membrane={"damping_Pa_s": 5.0},
        drive={"waveform": "step", "amplitude_V": 1000.0, "rise_s": 1e-6, "series_resistance_ohm": 1.0},
        analysis={"t_end_s": 100.0}), "ledger"))
    # 1 ns edges at kilovolts: a 0-1 kV square wave at 1 kHz
    out.append(StressCase("edges_1ns_kV", _film(
        drive={"waveform": "square", "amplitude_V": 500.0, "bias_V": 500.0, "frequency_Hz": 1000.0,
               "rise_s": 1e-9, "series_resistance_ohm": 100.0},
        membrane={"damping_Pa_s": 5.0}, analysis={"t_end_s": 5e-3}), "ledger"))
    # a run of 10**4 drive periods
    out.append(StressCase("periods_1e4", _film(
        drive={"waveform": "sine", "amplitude_V": 500.0, "bias_V": 500.0, "frequency_Hz": 1e4},
        membrane={"damping_Pa_s": 5.0}, analysis={"t_end_s": 1.0, "segments": 1, "output_points": 2000}),
        "ledger", wall_limit_s=300.0, slow=True, ledger_factor=1.0))  # closes at its tolerance (0.18 rtol)
    # one segment and 4096 segments on a resistive line
    for N in (1, 4096):
        out.append(StressCase(f"segments_{N}", _film(
            electrodes={"sheet_resistance_ohm_per_sq": 1e5},
            drive={"waveform": "step", "amplitude_V": 1000.0, "rise_s": 1e-5},
            analysis={"t_end_s": 2e-3, "segments": N, "output_points": 200}), "ledger",
            wall_limit_s=120.0, slow=N > 1000))
    # 10**3 switching events: a buck-boost on the film (issue 10), every pulse a restart
    out.append(StressCase("switching_1e3", _film(
        drive={"series_resistance_ohm": 0.0},
        driver={"topology": "buck_boost", "peak_current_A": 0.01, "band_V": 20.0,
                "reference": {"waveform": "square", "bias_V": 500.0, "amplitude_V": 500.0, "frequency_Hz": 200.0,
                              "rise_s": 1e-3}},
        analysis={"t_end_s": 15e-3}), "ledger", wall_limit_s=180.0, checks={"switchings": 1000}))
    # 10**3 breakdown events: a staircase over a weak film (issue 11), every spike two restarts
    out.append(StressCase("breakdown_1e3", _film(
        device={"length_m": 0.05, "width_m": 0.05},
        breakdown={"enabled": True, "E0_V_per_m": 60e6, "beta": 8.0, "seed": 11, "cleared_area_m2": 1e-8},
        drive={"waveform": "staircase", "step_V": 500.0, "step_duration_s": 1e-4, "steps": 10, "rise_s": 2e-5},
        load={"kind": "clamp", "stretch": 1.0}, analysis={"t_end_s": 1e-3, "segments": 2}),
        "ledger", wall_limit_s=180.0, checks={"spikes": 1000}))
    return out


def smooth_pulse_V(t: float) -> float:
    """A user drive function for the fuzzer (``drive.function = "stress_cases:smooth_pulse_V"``) [V]."""
    import math

    return 800.0 * math.sin(math.pi * min(t / 2e-3, 1.0)) ** 2
