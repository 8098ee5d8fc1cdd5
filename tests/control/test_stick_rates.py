"""JOYSTICK axes -> reference rates, against hand calculations."""

from __future__ import annotations

import math

import pytest

from airobots.codecs.packets import Joystick
from airobots.control.gains import load_gains
from airobots.control.sticks import StickRates, axis_fraction, rates_from_joystick

STICKS = load_gains().sticks


def test_axis_fraction_is_zero_in_the_deadband_and_full_at_the_ends() -> None:
    assert axis_fraction(512, 16) == 0.0
    assert axis_fraction(512 + 16, 16) == 0.0
    assert axis_fraction(1024, 16) == 1.0
    assert axis_fraction(0, 16) == -1.0
    # continuous at the deadband edge, linear outside it
    assert axis_fraction(512 + 16 + 248, 16) == pytest.approx(248 / 496)


def test_each_axis_drives_its_own_rate() -> None:
    full = rates_from_joystick(Joystick(1024, 1024, 0, 1024, 0, 0), STICKS)
    assert full.yaw_rate_rad_s == pytest.approx(STICKS.max_yaw_rate_rad_s)
    assert full.climb_mps == pytest.approx(STICKS.max_climb_mps)
    assert full.lateral_mps == pytest.approx(-STICKS.max_lateral_mps)
    assert full.forward_mps == pytest.approx(STICKS.max_forward_mps)
    centred = rates_from_joystick(Joystick(512, 512, 512, 512, 0, 0), STICKS)
    assert centred == StickRates(0.0, 0.0, 0.0, 0.0)


def test_forward_and_lateral_follow_the_heading() -> None:
    rates = StickRates(0.0, 0.5, 0.0, 1.0)  # forward 1 m/s, climbing 0.5 m/s
    assert rates.velocity_ned_mps(0.0) == pytest.approx((1.0, 0.0, -0.5))
    assert rates.velocity_ned_mps(math.pi / 2) == pytest.approx((0.0, 1.0, -0.5), abs=1e-12)
    right = StickRates(0.0, 0.0, 1.0, 0.0)
    assert right.velocity_ned_mps(math.pi / 2) == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)
