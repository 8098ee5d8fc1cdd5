"""A lockstep simulator stalled between a step's POSE and its OMEGA and MSTATE (its
recorder's fsync on a busy disk, a loaded machine) changes no command: the ground
station waits for the companions instead of running the period without them. A
simulator without its arm sends no MSTATE at all: the station stops waiting for one."""

from __future__ import annotations

import time

from airobots.codecs import DEFAULT_PORTS, PacketType, peek_type
from airobots.control.gains import load_gains
from airobots.control.station import StationCore
from airobots.control.udp import GroundStation, GroundStationOptions
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.sim.server import ServerOptions, SimServer
from airobots.sim.simulator import SimOptions, Simulator

STALL_S = 1.3  # past the 1 s the station used to wait for the companions
STALLED_POSE = 20


def test_a_stall_after_a_pose_leaves_no_period_without_its_companions() -> None:
    vehicle = load_vehicle()
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(vehicle, load_scene())
    poses = {"n": 0}

    def tap(
        direction: str,
        data: bytes,
        src: object,
        dst: object,
        time_ns: int,
        reason: str | None = None,
    ) -> None:
        # the simulator's tap runs after each send: stall once, between a POSE and its OMEGA
        if peek_type(data) == PacketType.POSE:
            poses["n"] += 1
            if poses["n"] == STALLED_POSE:
                time.sleep(STALL_S)

    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True), packet_tap=tap)
    core = StationCore(vehicle, load_gains(), None)
    gs = GroundStation(core, GroundStationOptions(ports=ports, duration_ns=400_000_000))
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
    assert poses["n"] >= STALLED_POSE + 10, poses  # the flight went on past the stall
    assert stats.resends > 0  # the station knocked while it waited
    assert (stats.missing_omega, stats.missing_mstate) == (0, 0), stats


def test_a_simulator_without_its_arm_is_flown_without_waiting_for_mstate() -> None:
    vehicle = load_vehicle()
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(vehicle, load_scene(), SimOptions(manipulator=False))
    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True))
    core = StationCore(vehicle, load_gains(), None)
    # 1 s of flight: 100 steps, each of which waited out the companion wait (5 s, and the
    # telemetry timeout ended the flight) before the station stopped expecting MSTATE
    gs = GroundStation(core, GroundStationOptions(ports=ports, duration_ns=1_000_000_000))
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
    assert stats.steps >= 100, stats
    assert stats.missing_omega == 0 and stats.missing_mstate == stats.steps, stats
