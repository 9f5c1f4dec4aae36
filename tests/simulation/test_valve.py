"""Pressure behind the valve: the seed's 28 ms delay, then a first-order rise and fall."""

import math

import pytest

from sim.valve import PressureLine, ValveConfig


def test_step_response_has_the_delay_then_the_time_constant() -> None:
    line = PressureLine(ValveConfig(delay_s=0.028, rise_s=0.05, fall_s=0.05))
    line.command(0.100, True)
    assert line.advance(0.1279) == 150e3  # nothing before the delay has passed
    # One time constant after the delay: 150 + 450 (1 - 1/e) = 434.46 kPa.
    assert line.advance(0.178) == pytest.approx(434.46e3, rel=1e-4)
    assert line.advance(0.428) == pytest.approx(600e3 - 450e3 * math.exp(-6.0), rel=1e-9)
    line.command(0.5, False)
    assert line.advance(0.5279) == pytest.approx(600e3, rel=1e-3)
    # Emptying: 150 + 450 e^-2 = 210.90 kPa two time constants after the delay.
    assert line.advance(0.628) == pytest.approx(150e3 + 450e3 * math.exp(-2.0), rel=1e-3)


def test_the_response_does_not_depend_on_the_sampling() -> None:
    fine, coarse = PressureLine(), PressureLine()
    fine.command(0.0, True)
    coarse.command(0.0, True)
    for k in range(1, 101):
        fine.advance(k * 0.001)
    assert coarse.advance(0.1) == pytest.approx(fine.pressure, rel=1e-12)


def test_rise_and_fall_can_differ_and_a_short_pulse_still_arrives() -> None:
    line = PressureLine(ValveConfig(rise_s=0.02, fall_s=0.08))
    line.command(0.0, True)
    line.command(0.010, False)  # shorter than the delay: both wait in the delay line
    assert line.advance(0.027) == 150e3
    # ON from 0.028 to 0.038 at 20 ms: 150 + 450 (1 - e^-0.5) = 327.07 kPa.
    assert line.advance(0.038) == pytest.approx(327.07e3, rel=1e-4)
    # Then 40 ms of emptying at 80 ms: 150 + 177.07 e^-0.5 = 257.40 kPa.
    assert line.advance(0.078) == pytest.approx(257.40e3, rel=1e-4)


def test_bad_pressures_are_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="off_pa"):
        ValveConfig(on_pa=100e3, off_pa=150e3)
    with pytest.raises(ValueError, match="rise_s"):
        ValveConfig(rise_s=0.0)
