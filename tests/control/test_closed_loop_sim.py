"""Closed loop with the real simulator, over real UDP on 127.0.0.1, in lockstep."""

from __future__ import annotations

import numpy as np
import pytest
from sim_harness import Flight, fly

from airobots.codecs import Joystick
from airobots.control.gains import load_gains
from airobots.control.metrics import hold_error_m, settling_time_s
from airobots.control.modes import FlightMode
from airobots.control.station import ReceivedTelemetry, StationStep
from airobots.control.udp import GroundStation

pytestmark = pytest.mark.slow

GAINS = load_gains()
S = 1_000_000_000


def _buttons_at(schedule: list[tuple[float, int]], t_s: float) -> int:
    """The bitmap a time-scripted pilot holds at `t_s`: the last entry not after it."""
    value = 0
    for start, buttons in schedule:
        if t_s >= start:
            value = buttons
    return value


# start engine, take off (held 4 s: 1 m at 0.4 m/s), release: free flight
TAKE_OFF = [(0.05, 8), (0.1, 0), (0.2, 160), (4.5, 0)]


def _joystick_pilot(schedule: list[tuple[float, int]], sticks=None):
    """A hook that sends, every period, the JOYSTICK a scripted pilot would."""

    def hook(step: StationStep, telemetry: ReceivedTelemetry, flight: Flight) -> None:
        t = (step.time_ns - flight.trace.time_ns[0]) / S if len(flight.trace) else 0.0
        a, b, c, d = sticks(t) if sticks else (512, 512, 512, 512)
        flight.send_joystick(Joystick(a, b, c, d, _buttons_at(schedule, t), 0))

    return hook


def test_hover_holds_position_within_2_cm_for_10_s() -> None:
    flight = fly(duration_s=17.0, hook=_joystick_pilot(TAKE_OFF))
    t = flight.trace.time_ns - flight.trace.time_ns[0]
    hover = t >= 7 * S  # 2.5 s after the take-off ended
    assert t[-1] - 7 * S >= 10 * S - 20_000_000
    assert all(
        m == FlightMode.FREE_FLIGHT.value
        for m, h in zip(flight.trace.modes, hover, strict=True)
        if h
    )
    target = flight.trace.ref_ned_m[hover][0]
    assert np.allclose(flight.trace.ref_ned_m[hover], target)  # the reference holds still
    assert target[2] == pytest.approx(-0.25 - 1.0, abs=0.01)  # 1 m above the landed height
    assert hold_error_m(flight.trace.pos_ned_m[hover], target) < 0.02


def test_altitude_step_settles_within_the_gains_file_time() -> None:
    step_m = GAINS.expect.altitude_step_m
    when = {"ns": None}

    def hook(step: StationStep, telemetry: ReceivedTelemetry, flight: Flight) -> None:
        _joystick_pilot(TAKE_OFF)(step, telemetry, flight)
        t = step.time_ns - flight.trace.time_ns[0]
        if when["ns"] is None and t >= 7 * S:
            x, y, z = flight.core.ref_pos_ned_m  # a 3-tuple of floats
            flight.core.ref_pos_ned_m = (x, y, z - step_m)  # a step up in the held reference
            when["ns"] = step.time_ns

    flight = fly(duration_s=7 + GAINS.expect.altitude_settle_s + 3.0, hook=hook)
    start = when["ns"]
    assert start is not None
    target = float(flight.trace.ref_ned_m[-1, 2])
    z = flight.trace.pos_ned_m[:, 2]
    settle = settling_time_s(
        flight.trace.time_ns, z, target, GAINS.expect.altitude_settle_band_m, start
    )
    assert settle <= GAINS.expect.altitude_settle_s
    # and it was a real step: the vehicle started half a metre away
    assert abs(z[np.searchsorted(flight.trace.time_ns, start)] - target) > 0.9 * step_m


@pytest.mark.parametrize(
    ("output", "tool_output"),
    [("wrench", "eeforce"), ("cinputs", "eeforce"), ("wrench", "minputs")],
)
def test_default_mission_reaches_every_waypoint_and_slides_at_2_n(
    output: str, tool_output: str
) -> None:
    flight = fly(output=output, tool_output=tool_output, autopilot=True, duration_s=90.0)
    gs: GroundStation = flight.gs
    assert gs.pilot is not None and gs.pilot.done  # landed and stopped the engine
    assert flight.trace.modes[-1] == FlightMode.ENGINE_OFF.value
    assert flight.mission is not None
    summary = flight.trace.summary(flight.core.planned_path_ned_m(), flight.mission)
    assert len(summary.waypoint_errors_m) == 4
    assert max(summary.waypoint_errors_m) < 0.05
    f = summary.slide_force
    assert f.samples > 400  # 0.5 m at 0.1 m/s
    assert f.mean_n == pytest.approx(2.0, rel=0.10)
    assert f.lost_samples == 0 and f.min_n > 0.5
    assert gs.stats().missing_mstate == 0 and gs.stats().rejected == {}
    # the slide really went 0.5 m along the wall
    sliding = flight.trace.in_phase("slide")
    y = flight.trace.pos_ned_m[sliding, 1]
    assert y[-1] - y[0] == pytest.approx(0.5, abs=0.05)


def test_a_recorded_joystick_stream_from_a_scripted_pilot_flies_the_vehicle(tmp_path) -> None:
    # the scripted pilot: take off, push the right stick forward for 2 s, land, stop
    schedule = [*TAKE_OFF[:-1], (4.5, 0), (11.0, 16), (16.0, 0), (16.2, 80)]

    def sticks(t: float) -> tuple[int, int, int, int]:
        return (512, 512, 512, 1024 if 6.0 <= t < 8.0 else 512)

    period = 0.01
    stream = [
        Joystick(*sticks(k * period), _buttons_at(schedule, k * period), k & 0xFFFF).pack()
        for k in range(int(17.0 / period))
    ]
    recorded = tmp_path / "pilot.joystick"
    recorded.write_bytes(b"".join(stream))  # fixed 18-byte datagrams, back to back

    data = recorded.read_bytes()
    replay = [data[i : i + 18] for i in range(0, len(data), 18)]

    def hook(step: StationStep, telemetry: ReceivedTelemetry, flight: Flight) -> None:
        k = len(flight.trace)
        if k < len(replay):
            assert flight.joystick_sock is not None
            flight.joystick_sock.sendto(replay[k], ("127.0.0.1", flight.gs.options.ports.joystick))

    flight = fly(duration_s=17.0, hook=hook)
    modes = flight.trace.modes
    seen = [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] != m]
    assert seen == [
        "engine_off",
        "idle",
        "take_off",
        "free_flight",
        "landing",
        "idle",
        "engine_off",
    ]
    assert flight.gs.stats().received.get("JOYSTICK", 0) >= len(replay) - 5
    # 2 s of full forward stick at max_forward_mps, in the heading (north)
    moved = flight.trace.pos_ned_m[-1] - flight.trace.pos_ned_m[0]
    assert moved[0] == pytest.approx(2.0 * GAINS.sticks.max_forward_mps, abs=0.05)
    assert abs(moved[1]) < 0.05
    assert flight.trace.pos_ned_m[-1, 2] == pytest.approx(flight.trace.pos_ned_m[0, 2], abs=0.02)
