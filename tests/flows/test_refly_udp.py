"""Logs recorded on the simulator's tap over real UDP re-fly exactly: SIMCTL, buttons, real time."""

from __future__ import annotations

import itertools
import socket
import threading
import time
from pathlib import Path

import pytest
from flow_helpers import copy_log, wrench_first

from airobots.codecs import (
    DEFAULT_PORTS,
    EEForce,
    Packet,
    Ports,
    SimCommand,
    SimCtl,
    Wrench,
)
from airobots.control.gains import load_gains
from airobots.control.pilot import MissionPilot
from airobots.control.station import StationCore
from airobots.control.udp import GroundStation, GroundStationOptions
from airobots.flows.check import check_log
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.sim_recording import sim_log
from airobots.sim import ServerOptions, SimServer, Simulator

pytestmark = pytest.mark.slow


class _Recording:
    """A FlightRecorder on a simulator server's packet tap."""

    def __init__(self, path: Path) -> None:
        self.recorder = FlightRecorder(path)
        self.lock = threading.Lock()

    def __call__(self, direction: str, data: bytes, src, dst, time_ns: int, reason=None) -> None:  # type: ignore[no-untyped-def]
        with self.lock:
            self.recorder.record(direction, data, src, dst, time_ns, reason)


class _Client:
    """Sends commands, waits for each step's POSE, OMEGA and MSTATE."""

    def __init__(self, ports: Ports) -> None:
        self.ports = ports
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rx = []
        for port in (ports.telemetry, ports.mstate, ports.waypoints):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", port))
            s.settimeout(5.0)
            self.rx.append(s)

    def send(self, packet: Packet, manipulator: bool = False) -> None:
        port = self.ports.manipulator if manipulator else self.ports.vehicle
        self.tx.sendto(packet.pack(), ("127.0.0.1", port))

    def wait_steps(self, n: int) -> None:
        for _ in range(n):
            for _ in range(2):
                self.rx[0].recv(65536)  # POSE and OMEGA
            self.rx[1].recv(65536)  # MSTATE

    def close(self) -> None:
        for s in (self.tx, *self.rx):
            s.close()


def test_simctl_pause_step_reset_and_reset_buttons_re_fly(tmp_path: Path) -> None:
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    vehicle = load_vehicle()
    lift = -1.1 * vehicle.hover_thrust_n
    path = tmp_path / "simctl.mcap"
    rec = _Recording(path)
    client = _Client(ports)
    with Simulator(vehicle, load_scene()) as sim:
        server = SimServer(sim, ServerOptions(ports=ports, lockstep=True), packet_tap=rec)
        server.start()
        try:
            stamps = itertools.count(1)  # a lockstep command with the last one's stamp is a repeat

            def fly(n: int, buttons: int = 0, push_n: float = 0.0) -> None:
                for _ in range(n):
                    ts = next(stamps)
                    client.send(EEForce(push_n, 0.0, 0.0, 0.0, ts), manipulator=True)
                    client.send(Wrench(0.0, 0.0, lift, 0.01, 0.0, 0.0, buttons, ts))
                    client.wait_steps(1)

            fly(30, push_n=0.5)
            client.send(SimCtl(SimCommand.RESET, 0, 0))
            fly(10)
            client.send(SimCtl(SimCommand.PAUSE, 0, 0))
            client.send(Wrench(0.0, 0.0, lift, 0.0, 0.02, 0.0, 0, next(stamps)))  # held, no step
            client.send(SimCtl(SimCommand.STEP, 4, 0))
            client.wait_steps(4)
            client.send(SimCtl(SimCommand.RESUME, 0, 0))
            fly(5)
            fly(1, buttons=32, push_n=2.0)  # global reset on the press edge clears the push
            fly(5, push_n=1.0)
        finally:
            server.stop()
            server.join(5.0)
            server.close()
            client.close()
    rec.recorder.close()
    report = check_log(path, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
    assert report.channels[0].compared == 30 + 10 + 4 + 5 + 1 + 5
    # the same flight as if the server had read each WRENCH before draining its EEFORCE:
    # it applies the EEFORCE first all the same, so the reset still clears the 2 N push
    swapped = copy_log(path, tmp_path / "swapped.mcap", reorder=wrench_first)
    report = check_log(swapped, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())


def test_a_real_time_flight_re_flies_exactly(tmp_path: Path) -> None:
    """In real time commands land between steps; the re-fly steps on the recorded timestamps."""
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    vehicle, scene = load_vehicle(), load_scene()
    path = tmp_path / "realtime.mcap"
    rec = _Recording(path)
    with Simulator(vehicle, scene) as sim:
        server = SimServer(
            sim,
            ServerOptions(ports=ports, duration_ns=1_500_000_000),
            packet_tap=rec,
            log=sim_log(rec.recorder, lambda line: None),  # a starved client's watchdog shows
        )
        gs = GroundStation(
            StationCore(vehicle, load_gains()),
            GroundStationOptions(ports=ports, duration_ns=1_400_000_000),
            pilot=MissionPilot(),
        )
        server.start()
        try:
            gs.run()
        finally:
            server.stop()
            server.join(5.0)
            server.close()
            gs.close()
    rec.recorder.close()
    report = check_log(path, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
    assert report.channels[0].compared > 100


def test_a_real_time_watchdog_trip_re_flies(tmp_path: Path) -> None:
    """The pilot goes quiet for 0.7 s: the simulator's watchdog stops the engine, and says so."""
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    vehicle = load_vehicle()
    path = tmp_path / "watchdog.mcap"
    rec = _Recording(path)
    client = _Client(ports)
    lift = Wrench(0.0, 0.0, -1.3 * vehicle.hover_thrust_n, 0.0, 0.0, 0.0, 0, 0)
    with Simulator(vehicle, load_scene()) as sim:
        server = SimServer(
            sim,
            ServerOptions(ports=ports, duration_ns=1_600_000_000),
            packet_tap=rec,
            log=sim_log(rec.recorder, lambda line: None),
        )
        server.start()
        try:
            for quiet in (False, True, False):
                if quiet:
                    time.sleep(0.7)
                    continue
                for _ in range(30):
                    client.send(lift)
                    time.sleep(0.01)
        finally:
            server.join(5.0)
            server.stop()
            server.close()
            client.close()
        trips = server.stats().watchdog_trips
    rec.recorder.close()
    assert trips >= 1
    report = check_log(path, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
