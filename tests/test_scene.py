"""Scene validation: every malformed scene raises an error that names the key, the value and the valid range,
and the CLI exits 2 for it without writing anything."""

import json
import math
import pickle
import subprocess
import sys
import tomllib

import pytest

from dynsim import SceneError, builtin
from dynsim.report import write_summary
from dynsim.scene import Scene

GOOD = {
    "device": {"mode": "equibiaxial", "layers": 2, "layer_thickness_m": 50e-6},
    "elastomer": {"shear_modulus_Pa": 1e5, "lock_Jm": 20.0, "relative_permittivity": 4.0},
}

# (description, changes to GOOD, key named in the error, words the message must contain)
MALFORMED = [
    ("unknown section", {"devise": {"mode": "equibiaxial"}}, "devise", "did you mean 'device'"),
    ("unknown key", {"device": {"layer_thicknes_m": 1e-5}}, "device.layer_thicknes_m", "did you mean 'layer_thickness_m'"),
    ("negative thickness", {"device": {"layer_thickness_m": -1e-5}}, "device.layer_thickness_m", "0 < value <= 0.1 [m]"),
    ("Jm <= 0", {"elastomer": {"lock_Jm": 0.0}}, "elastomer.lock_Jm", "0 < value"),
    ("permittivity below vacuum", {"elastomer": {"relative_permittivity": 0.5}}, "elastomer.relative_permittivity", "1 <= value"),
    ("prestretch beyond the Gent lock", {"load": {"prestretch": 4.0}}, "load.prestretch", "Gent lock"),
    ("unknown mode", {"device": {"mode": "biaxial"}}, "device.mode", "one of 'equibiaxial', 'pure_shear'"),
    ("fractional layers", {"device": {"layers": 1.5}}, "device.layers", "whole number"),
    ("zero layers", {"device": {"layers": 0}}, "device.layers", "1 <= value"),
    ("text for a number", {"device": {"length_m": "2 cm"}}, "device.length_m", "a number [m]"),
    ("lumped with many segments", {"analysis": {"electrode_model": "lumped", "segments": 8}},
     "analysis.segments", "1 when analysis.electrode_model"),
    ("pwl times not increasing", {"drive": {"waveform": "pwl", "times_s": [0.0, 0.2, 0.1], "voltages_V": [0, 1, 2]}},
     "drive.times_s", "strictly increasing"),
    ("pwl lengths differ", {"drive": {"waveform": "pwl", "times_s": [0.0, 0.1], "voltages_V": [0.0]}},
     "drive.voltages_V", "one per time"),
    ("unknown preset", {"elastomer": {"preset": "VHB4190"}}, "elastomer.preset", "VHB4910"),
    ("stiff electrode without thickness", {"electrodes": {"shear_modulus_Pa": 1e6}}, "electrodes.thickness_m", "needs a thickness"),
    ("dead load and prestretch", {"load": {"prestretch": 1.5, "dead_load_N": 1.0}}, "load.dead_load_N", "prestretch sets"),
    ("unknown branch key", {"elastomer": {"branches": [{"shear_modulus_Pa": 1e4, "tau_s": 1.0}]}},
     "elastomer.branches[0].tau_s", "relaxation_time_s"),
    ("negative relaxation time", {"elastomer": {"branches": [{"shear_modulus_Pa": 1e4, "relaxation_time_s": -1.0}]}},
     "elastomer.branches[0].relaxation_time_s", "0 < value"),
    ("duty of 1", {"drive": {"waveform": "square", "duty": 1.0}}, "drive.duty", "value < 1"),
    ("NaN modulus", {"elastomer": {"shear_modulus_Pa": math.nan}}, "elastomer.shear_modulus_Pa", "NaN"),
]


def _merge(changes):
    data = {k: dict(v) for k, v in GOOD.items()}
    for k, v in changes.items():
        data.setdefault(k, {}).update(v)
    return data


def _toml_value(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _to_toml(data):
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        for k, v in table.items():
            if isinstance(v, list) and v and isinstance(v[0], dict):
                continue
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in table.items():
            if isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines.append(f"[[{section}.{k}]]")
                    lines += [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def test_good_scene_validates_and_pickles():
    s = Scene.from_dict(_merge({}))
    assert s.device.layers == 2
    s2 = pickle.loads(pickle.dumps(s))
    assert s2.to_dict() == s.to_dict()


@pytest.mark.parametrize("what, changes, key, words", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_scene_names_key_value_and_range(what, changes, key, words):
    with pytest.raises(SceneError) as err:
        Scene.from_dict(_merge(changes))
    assert err.value.key == key
    assert words in str(err.value)


@pytest.mark.parametrize("what, changes, key, words", MALFORMED[:12], ids=[m[0] for m in MALFORMED[:12]])
def test_cli_exits_2_on_malformed_scene_and_writes_nothing(tmp_path, what, changes, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(_to_toml(_merge(changes)))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "run", str(path), "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert key in p.stderr and words in p.stderr
    assert not out.exists()


def test_bad_toml_syntax_exits_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[device\nmode = 1\n")
    p = subprocess.run([sys.executable, "-m", "dynsim.cli", "run", str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "valid TOML" in p.stderr


def test_python_built_scene_is_validated_like_toml():
    from dynsim.scene import Device

    with pytest.raises(SceneError) as err:
        Scene(device=Device(layer_thickness_m=-1.0))
    assert err.value.key == "device.layer_thickness_m"


def test_preset_values_are_overridden_by_scene_keys():
    s = Scene.from_dict({"elastomer": {"preset": "VHB4910_Wang2016", "relative_permittivity": 4.5}})
    assert s.elastomer.shear_modulus_Pa == 15.36e3
    assert s.elastomer.relative_permittivity == 4.5
    assert [b.relaxation_time_s for b in s.elastomer.branches] == [0.6074, 6.56, 61.25]
    # Arruda-Boyce locking stretch 5.99 <-> Gent Jm = 3 (5.99**2 - 1)
    assert s.elastomer.lock_Jm == pytest.approx(3 * (5.99**2 - 1))


# -- round trips (issue 9 item 8) ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", builtin.names())
def test_to_toml_round_trips_every_builtin_scene(tmp_path, name):
    s = builtin.load(name)
    text = s.to_toml()
    assert Scene.from_dict(tomllib.loads(text)).to_dict() == s.to_dict()
    # and through summary.json's JSON, where infinity is the string "inf"
    write_summary(tmp_path / "summary.json", {"parameters": s.to_dict()})
    parameters = json.loads((tmp_path / "summary.json").read_text())["parameters"]
    assert Scene.from_dict(parameters).to_dict() == s.to_dict()


def test_to_toml_writes_infinity_quotes_and_newlines():
    s = Scene.from_dict({"scene": {"name": 'a "quoted"\\ name', "description": "two\nlines\tand é"},
                         "elastomer": {"lock_Jm": math.inf,
                                       "branches": [{"shear_modulus_Pa": 1e4, "relaxation_time_s": 0.1}]},
                         "drive": {"waveform": "pwl", "times_s": [0.0, 1e-3], "voltages_V": [0.0, -1.5e3]},
                         "analysis": {"kind": "transient", "atol_stretch": 1e-9}})
    text = s.to_toml()
    assert "lock_Jm = inf" in text and "current_limit_A" not in text  # None: omitted, i.e. the default
    back = Scene.from_dict(tomllib.loads(text))
    assert back.to_dict() == s.to_dict() and back.description == "two\nlines\tand é"


def test_json_infinity_strings_are_numbers_only_where_a_number_is_expected():
    assert Scene.from_dict({"elastomer": {"lock_Jm": "inf"}}).elastomer.lock_Jm == math.inf
    with pytest.raises(SceneError) as err:
        Scene.from_dict({"device": {"layer_thickness_m": "inf"}})
    assert err.value.key == "device.layer_thickness_m" and "finite" in str(err.value)
    with pytest.raises(SceneError):
        Scene.from_dict({"elastomer": {"lock_Jm": "infinity"}})


def test_replace_of_a_selection_drops_the_keys_it_no_longer_reads_but_a_stated_scene_may_not():
    """A derived scene (the analyses clamp a film, switch a drive) resets the keys the new selection ignores,
    so that it is itself a valid stated scene (it reloads from summary.json); the same call setting such a
    key, or a scene stated with the contradiction, is refused, naming the key and the selection that reads it."""
    step = builtin.load("vhb_step")
    dc = step.replace(drive={"waveform": "dc"})
    assert dc.drive.rise_s == 1e-4 and dc.drive.start_s == 0.0  # the defaults
    assert dc.drive.amplitude_V == step.drive.amplitude_V  # still read by a dc source
    assert Scene.from_dict(dc.to_dict()) == dc
    with pytest.raises(SceneError) as err:
        step.replace(drive={"waveform": "dc", "rise_s": 1e-3})
    assert err.value.key == "drive.rise_s"
    with pytest.raises(SceneError) as err:
        Scene.from_dict({**step.to_dict(), "drive": {**step.to_dict()["drive"], "waveform": "dc"}})
    assert err.value.key == "drive.start_s" and "drive.waveform = 'step'" in str(err.value)


@pytest.mark.parametrize("section, times", [
    ("load", [5e-324, 1e-3]),  # a corner a denormal after t = 0 (found by the fuzzer: IDA's tstop fails)
    ("load", [0.0, 1e-3, 1e-3 + 1e-17]),
    ("drive", [0.0, 2e-3, 2e-3 + 1e-17]),
])
def test_history_corners_closer_than_the_time_resolution_are_refused(section, times):
    """Corners one rounding apart are one instant: refused, naming the key, not a SolverError mid-run."""
    data = {"analysis": {"t_end_s": 0.01}}
    if section == "load":
        data["load"] = {"kind": "prescribed", "times_s": times, "stretches": [1.0 + 0.1 * k for k in range(len(times))]}
    else:
        data["drive"] = {"waveform": "pwl", "times_s": times, "voltages_V": [100.0 * k for k in range(len(times))]}
    with pytest.raises(SceneError) as err:
        Scene.from_dict(data)
    assert err.value.key == f"{section}.times_s" and "apart" in str(err.value)
