"""Drive waveforms (MODEL.md section 7): values at known times and the breakpoints where IDA restarts."""

import math

import numpy as np
import pytest

from dynsim.blocks.drive import SourcePort, Waveform
from dynsim.scene import Scene


def wave(**kw):
    return Waveform(Scene.from_dict({"drive": kw}).drive)


def test_step_and_ramp():
    w = wave(waveform="step", amplitude_V=1000.0, bias_V=100.0, start_s=1e-3, rise_s=1e-4)
    assert w(0.0) == 100.0 and w(1e-3 + 5e-5) == pytest.approx(600.0) and w(1.0) == 1100.0
    assert w.breakpoints(1.0) == pytest.approx([1e-3, 1.1e-3])


def test_sine_with_bias_has_its_mean_and_amplitude():
    w = wave(waveform="sine", amplitude_V=500.0, bias_V=1500.0, frequency_Hz=200.0)
    t = np.linspace(0, 0.005, 1001)[:-1]
    v = np.array([w(x) for x in t])
    assert v.mean() == pytest.approx(1500.0, abs=1e-9) and v.max() == pytest.approx(2000.0, rel=1e-6)
    assert w.breakpoints(1.0) == []


def test_square_pwm_duty_and_finite_edges():
    w = wave(waveform="square", amplitude_V=1.0, frequency_Hz=100.0, duty=0.3, rise_s=1e-4)
    T = 0.01
    t = np.linspace(0, T, 100001)[:-1]
    v = np.array([w(x) for x in t])
    # time above zero: the high plateau plus half of each edge = duty * T
    assert np.mean(v > 0) == pytest.approx(0.3, abs=2e-4)
    assert w(5e-5) == pytest.approx(0.0, abs=1e-12)  # mid-edge
    bp = w.breakpoints(0.02)
    assert bp[:4] == pytest.approx([1e-4, 0.003, 0.0031, 0.01])


def test_staircase_and_pwl():
    w = wave(waveform="staircase", step_V=100.0, step_duration_s=0.1, steps=3, rise_s=1e-3)
    assert [w(t) for t in (0.05, 0.15, 0.25, 0.5)] == pytest.approx([100.0, 200.0, 300.0, 300.0])
    p = wave(waveform="pwl", times_s=[0.0, 1.0, 2.0], voltages_V=[0.0, 10.0, -10.0])
    assert p(0.5) == 5.0 and p(1.5) == 0.0 and p.breakpoints(3.0) == [1.0, 2.0]


def test_user_function_drive():
    w = wave(waveform="function", function="math:sin")
    assert w(0.3) == math.sin(0.3)


def test_current_limit_saturates_smoothly():
    w = wave(waveform="dc", amplitude_V=1000.0)
    port = SourcePort(w, 1e3, 1e-3)
    i, di_dv, _ = port.current(0.0, 0.0, 0.0)  # 1 A asked, 1 mA allowed
    assert i == pytest.approx(1e-3, rel=1e-5) and i < 1e-3
    small, _, _ = port.current(0.0, 999.999, 0.0)  # 1 uA asked: passes unchanged
    assert small == pytest.approx(1e-6, rel=1e-6)
