"""The ground station's watch: gaps, engine cuts, pose jumps, time going back, attitude, timeout."""

from __future__ import annotations

import math

import pytest

from airobots.codecs import Pose
from airobots.control.watch import FlightWatch, WatchLimits
from airobots.errors import ControlError

MS = 1_000_000


def pose(k: int, x: float = 0.0, z: float = -1.0, roll: float = 0.0) -> Pose:
    """Step k's POSE (10 ms a step)."""
    return Pose(x, 0.0, z, roll, 0.0, 0.0, 100 * k)


def test_a_short_gap_is_reported_but_not_fatal() -> None:
    w = FlightWatch()
    w.arrived(0)
    assert w.silent(150 * MS) == []
    (start,) = w.silent(250 * MS)
    assert start.kind == "gap" and "no telemetry for 0.25 s" in start.text
    events = w.arrived(400 * MS)
    assert [e.kind for e in events] == ["gap"] and "back after a 0.40 s gap" in events[0].text
    assert w.fatal is None


def test_a_silence_past_the_watchdog_is_an_engine_cut_in_real_time_only() -> None:
    rt = FlightWatch()
    rt.arrived(0)
    kinds = [e.kind for t in range(0, 1300, 50) for e in rt.silent(t * MS)]
    assert kinds == ["gap", "engine_cut"]  # each once
    assert rt.fatal is not None and rt.fatal.kind == "engine_cut"
    lockstep = FlightWatch(lockstep=True)
    lockstep.arrived(0)
    lockstep.silent(1300 * MS)
    assert lockstep.fatal is None


def test_pose_jump_and_time_back() -> None:
    w = FlightWatch()
    assert w.period(pose(1)) == [] and w.period(pose(2, x=0.05)) == []
    (jump,) = w.period(pose(3, x=2.0))
    assert jump.kind == "pose_jump" and jump.fatal
    w2 = FlightWatch()
    w2.period(pose(500))
    (back,) = w2.period(pose(1))
    assert back.kind == "time_back"
    # a long gap allows more motion: 1 s at up to 10 m/s
    w3 = FlightWatch()
    w3.period(pose(1))
    assert w3.period(pose(101, x=3.0)) == []


def test_attitude_past_the_limit_once_per_crossing() -> None:
    w = FlightWatch(WatchLimits(attitude_limit_rad=math.radians(45)))
    kinds = [e.kind for k in range(5) for e in w.period(pose(k + 1, roll=math.radians(80)))]
    assert kinds == ["attitude"]
    assert w.fatal is not None and "80 deg" in w.fatal.text


def test_mission_timeout_counts_flown_periods() -> None:
    w = FlightWatch(WatchLimits(mission_timeout_ns=50 * 10 * MS))
    kinds = [e.kind for k in range(60) for e in w.period(pose(k + 1))]
    assert kinds == ["mission_timeout"]
    assert w.fatal is not None and w.fatal.line().startswith("[t=0.51 s] event mission_timeout")


def test_resend_is_noted_but_not_fatal() -> None:
    w = FlightWatch()
    assert not w.note("resend", "again").fatal and w.fatal is None


def test_limits_are_checked() -> None:
    with pytest.raises(ControlError, match="mission timeout"):
        WatchLimits(mission_timeout_ns=0)
    with pytest.raises(ControlError, match="attitude"):
        WatchLimits(attitude_limit_rad=4.0)
