"""Shared helpers of the simulator tests: free ports, a lockstep server, a UDP client."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from airobots.codecs import (
    DEFAULT_PORTS,
    MState,
    Omega,
    Packet,
    PacketType,
    Ports,
    Pose,
    Wrench,
    decode,
    peek_type,
)
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.sim import ServerOptions, SimOptions, SimServer, Simulator

# the bare vehicle (no manipulator) is the single rigid body of the closed forms
BARE = {"manipulator": False}
NO_GRAVITY = {"gravity_m_s2": 0.0}
G = 9.81


@dataclass
class Client:
    """A ground station stand-in: sends commands, collects telemetry by type (raw bytes kept)."""

    ports: Ports
    host: str = "127.0.0.1"
    expect_mstate: bool = True
    raw: dict[str, list[bytes]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.bind((self.host, 0))
        self.rx: dict[int, socket.socket] = {}
        for port in (self.ports.telemetry, self.ports.mstate, self.ports.waypoints):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.bind(("127.0.0.1", port))
            s.settimeout(5.0)
            self.rx[port] = s

    def close(self) -> None:
        self.tx.close()
        for s in self.rx.values():
            s.close()

    def send_vehicle(self, data: bytes | Packet) -> None:
        self.tx.sendto(
            data if isinstance(data, bytes) else data.pack(), ("127.0.0.1", self.ports.vehicle)
        )

    def send_manipulator(self, data: bytes | Packet) -> None:
        self.tx.sendto(
            data if isinstance(data, bytes) else data.pack(), ("127.0.0.1", self.ports.manipulator)
        )

    def _recv(self, port: int) -> bytes:
        data = self.rx[port].recv(65536)
        ptype = peek_type(data)
        name = ptype.name if ptype is not None else "?"
        self.raw.setdefault(name, []).append(data)
        return data

    def telemetry(self) -> tuple[Pose, Omega, MState | None]:
        """The next POSE, OMEGA (port telemetry) and MSTATE (port mstate, if sent) of one step."""
        pose = omega = None
        while pose is None or omega is None:
            pkt = decode(self._recv(self.ports.telemetry))
            if isinstance(pkt, Pose):
                pose = pkt
            elif isinstance(pkt, Omega):
                omega = pkt
        if not self.expect_mstate:
            return pose, omega, None
        mstate = decode(self._recv(self.ports.mstate))
        assert isinstance(mstate, MState)
        return pose, omega, mstate

    def step(
        self, command: Packet, manipulator: Packet | None = None
    ) -> tuple[Pose, Omega, MState | None]:
        """Lockstep: (manipulator packet first,) the vehicle command, then that step's telemetry."""
        if manipulator is not None:
            self.send_manipulator(manipulator)
        self.send_vehicle(command)
        return self.telemetry()

    def waypoints(self, timeout_s: float = 5.0) -> Packet:
        s = self.rx[self.ports.waypoints]
        s.settimeout(timeout_s)
        pkt = decode(self._recv(self.ports.waypoints))
        assert pkt.TYPE == PacketType.WAYPOINTS
        return pkt

    def drain_waypoints(self) -> list[Packet]:
        s = self.rx[self.ports.waypoints]
        s.settimeout(0.0)
        out = []
        try:
            while True:
                out.append(decode(self._recv(self.ports.waypoints)))
        except (BlockingIOError, TimeoutError):
            pass
        s.settimeout(5.0)
        return out


def wrench(
    fx: float = 0.0,
    fy: float = 0.0,
    fz: float = 0.0,
    tx: float = 0.0,
    ty: float = 0.0,
    tz: float = 0.0,
    buttons: int = 0,
    ts: int = 0,
) -> Wrench:
    """A WRENCH packet, body FRD (N, N m)."""
    return Wrench(fx, fy, fz, tx, ty, tz, buttons, ts)


def make_sim(
    vehicle: Mapping[str, Any] | None = None,
    scene: Mapping[str, Any] | None = None,
    **options: Any,
) -> Simulator:
    """A Simulator on the default files with dotted-key overrides."""
    return Simulator(
        load_vehicle(overrides=dict(vehicle or {})),
        load_scene(overrides=dict(scene or {})),
        SimOptions(**options),
    )


@contextmanager
def lockstep(
    vehicle: Mapping[str, Any] | None = None,
    scene: Mapping[str, Any] | None = None,
    server_options: Mapping[str, Any] | None = None,
    log: Callable[[str], None] | None = None,
    **sim_options: Any,
) -> Iterator[tuple[Simulator, SimServer, Client]]:
    """A lockstep SimServer in a thread on free ports, and a client bound to its telemetry ports."""
    sim = make_sim(vehicle, scene, **sim_options)
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    opts = ServerOptions(**{"ports": ports, "lockstep": True, **dict(server_options or {})})
    server = SimServer(sim, opts, log=log)
    client = Client(ports, expect_mstate=sim.has_manipulator)
    server.start()
    try:
        yield sim, server, client
    finally:
        server.stop()
        server.join(5.0)
        server.close()
        client.close()
        sim.close()


def wait_until(predicate: Any, timeout_s: float = 5.0) -> bool:
    """Poll `predicate()` until true or the timeout; returns its last value."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return bool(predicate())


def fit_quadratic(t_s: list[float], x: list[float]) -> tuple[float, float, float]:
    """Least-squares x = c + b t + a t^2 / 2; returns (a, b, c)."""
    import numpy as np

    coeffs = np.polyfit(np.asarray(t_s), np.asarray(x), 2)
    return 2.0 * float(coeffs[0]), float(coeffs[1]), float(coeffs[2])
