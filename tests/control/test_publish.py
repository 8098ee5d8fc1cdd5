"""What the ground station publishes for the simulator's recording (control.publish)."""

from __future__ import annotations

import numpy as np
import pytest

from airobots.codecs import Reference, Waypoints, decode, phase_code, phase_name
from airobots.control.publish import PLAN_PERIOD_NS, StationPublisher, plan_waypoints
from airobots.control.station_files import make_station


def test_phase_codes_round_trip_the_station_phases() -> None:
    for name in ("take off", "waypoint 3", "approach", "touch", "press", "slide", "retract"):
        assert phase_name(phase_code(name)) == name
    assert phase_code("something else") == 0 and phase_name(0) == ""
    assert phase_name(99 * 256) == "phase 25344"


def test_the_plan_is_the_planned_path_with_the_mission_steps() -> None:
    core, mission = make_station(None, None, None, "wrench", "eeforce", mission_default=True)
    assert mission is not None
    plan = plan_waypoints(core)
    pos = np.array([[w.x_m, w.y_m, w.z_m] for w in plan])
    np.testing.assert_allclose(pos, core.planned_path_ned_m())
    # the default mission: steps 1-3 waypoints, 4 the contact (its stand-off), 5 a waypoint
    assert [w.id for w in plan if w.id] == [1, 2, 3, 4, 5]
    assert [w.hold_s for w in plan if w.id in (1, 2, 3, 5)] == [1.0, 1.0, 1.0, 1.0]
    # it fits one WAYPOINTS packet and survives the wire
    packet = decode(Waypoints(plan, 0).pack())
    assert isinstance(packet, Waypoints)
    assert [w.id for w in packet.waypoints] == [w.id for w in plan]


class _Ref:
    pos_ned_m = (1.0, -1.0, -1.2)
    yaw_rad = 0.5


class _Step:
    """What the publisher reads of a StationStep."""

    def __init__(self, time_ns: int, core: object) -> None:
        self.time_ns = time_ns
        self.phase = "waypoint 2"
        self.reference = _Ref()


def test_waypoints_every_two_seconds_and_a_reference_every_period() -> None:
    core, _ = make_station(None, None, None, "wrench", "eeforce", mission_default=True)
    pub = StationPublisher(core)
    kinds = []
    for k in range(450):  # 4.5 s of periods
        out = pub.packets(_Step(k * 10_000_000, core))  # type: ignore[arg-type]
        kinds.append([type(p).__name__ for p in out])
        ref = out[-1]
        assert isinstance(ref, Reference) and ref.phase == phase_code("waypoint 2")
        assert ref.timestamp == k * 100 and (ref.x_m, ref.yaw_rad) == (1.0, 0.5)
    sent = [k for k, names in enumerate(kinds) if "Waypoints" in names]
    assert sent == [0, PLAN_PERIOD_NS // 10_000_000, 2 * PLAN_PERIOD_NS // 10_000_000]
    # the plan moves with where the take-off starts: published at once
    core.home_ned_m = (0.5, 0.0, 0.0)
    out = pub.packets(_Step(4_510_000_000, core))  # type: ignore[arg-type]
    assert isinstance(out[0], Waypoints) and out[0].waypoints[0].x_m == 0.5


@pytest.mark.parametrize("publish", [True, False])
def test_the_ground_station_publishes_to_the_simulator_unless_told_not_to(publish: bool) -> None:
    """Over loopback: with publish_plan the simulator counts a REFERENCE every period and the
    plan once (then every 2 s); without, neither; the flight's telemetry is the same."""
    from airobots.codecs import DEFAULT_PORTS
    from airobots.control.pilot import MissionPilot
    from airobots.control.udp import GroundStation, GroundStationOptions
    from airobots.models.scene import load_scene
    from airobots.net import free_port_offset
    from airobots.sim import ServerOptions, SimServer, Simulator

    core, mission = make_station(None, None, None, "wrench", "eeforce", mission_default=True)
    assert mission is not None
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(core.vehicle, load_scene())
    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True))
    gs = GroundStation(
        core,
        GroundStationOptions(ports=ports, duration_ns=300_000_000, publish_plan=publish),
        pilot=MissionPilot(land=mission.land),
    )
    thread = server.start()
    try:
        gs.kick()
        stats = gs.run(lockstep=True)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        sim.close()
    received = server.stats().received
    assert server.stats().rejected == {}
    if publish:
        assert received["REFERENCE"] == stats.sent["REFERENCE"] == stats.steps
        # the plan at the first period, and again once the take-off anchors it
        assert received["WAYPOINTS"] == stats.sent["WAYPOINTS"] == 2
    else:
        assert "REFERENCE" not in received and "WAYPOINTS" not in stats.sent
