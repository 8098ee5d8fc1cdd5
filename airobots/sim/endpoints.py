"""The simulator's UDP endpoints: two listening channels, the telemetry destinations, the filter.

- Vehicle channel (PROTOCOL.md port 9020): WRENCH, CINPUTS, SIMCTL.
- Manipulator channel (9021): MINPUTS, EEFORCE.
- Out: POSE and OMEGA to the ground station's 9030, MSTATE to 9031,
  WAYPOINTS to 9032 (every port plus the offset).

Sockets are non-blocking and bound to 127.0.0.1 unless told otherwise.
Datagrams are taken only from the ground-station host and the `allow_from`
hosts; the rest are rejected as `foreign_source`. A datagram that does not
decode is rejected with the codec's reason, a valid packet on the wrong
channel as `wrong_channel`. Rejected datagrams are counted and change nothing.

`packet_tap(direction, data, src, dst, time_ns)` (optional) sees every datagram
received ('in', accepted or not) and sent ('out'); `time_ns` is UTC wall time,
the recorder's log time.
"""

from __future__ import annotations

import socket
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from airobots.clock import wall_time_ns
from airobots.codecs import DEFAULT_HOST, Packet, PacketType, Ports, RejectCounter, decode
from airobots.errors import PacketError, SimError
from airobots.net import ReadyWait, bind_udp

Address = tuple[str, int]
PacketTap = Callable[[str, bytes, Address, Address, int], None]

VEHICLE_TYPES = frozenset({PacketType.WRENCH, PacketType.CINPUTS, PacketType.SIMCTL})
MANIPULATOR_TYPES = frozenset({PacketType.MINPUTS, PacketType.EEFORCE})
MAX_DATAGRAM = 65536
# enough to absorb a burst from a fast lockstep client without drops
SOCKET_BUFFER_BYTES = 1 << 20


@dataclass(frozen=True, slots=True)
class Received:
    """One accepted packet and the channel it came on ('vehicle' or 'manipulator')."""

    channel: str
    packet: Packet
    src: Address


def _resolve(host: str) -> str:
    try:
        return socket.gethostbyname(host)
    except OSError as err:
        raise SimError(f"cannot resolve host {host!r}: {err}") from err


class SimEndpoints:
    """Bound sockets, the source filter, the counters and the tap."""

    def __init__(
        self,
        ports: Ports,
        listen_host: str = DEFAULT_HOST,
        gs_host: str = DEFAULT_HOST,
        allow_from: Iterable[str] = (),
        packet_tap: PacketTap | None = None,
    ) -> None:
        self.ports = ports
        self.listen_host = listen_host
        self.gs_host = _resolve(gs_host)
        self.allowed = frozenset({self.gs_host, *(_resolve(h) for h in allow_from)})
        self.packet_tap = packet_tap
        self.received: Counter[str] = Counter()
        self.sent: Counter[str] = Counter()
        self.rejected = RejectCounter()
        self.send_errors = 0  # sends the kernel refused (no receiver yet, full buffer)
        self.vehicle_sock = self._bind(ports.vehicle, "vehicle")
        self.manipulator_sock = self._bind(ports.manipulator, "manipulator")
        self._manipulator_ready = ReadyWait([self.manipulator_sock])
        self._local_vehicle: Address = self.vehicle_sock.getsockname()[:2]
        self._local_manip: Address = self.manipulator_sock.getsockname()[:2]
        self.telemetry_dst: Address = (self.gs_host, ports.telemetry)
        self.mstate_dst: Address = (self.gs_host, ports.mstate)
        self.waypoints_dst: Address = (self.gs_host, ports.waypoints)

    def _bind(self, port: int, name: str) -> socket.socket:
        try:
            return bind_udp(port, self.listen_host, rcvbuf_bytes=SOCKET_BUFFER_BYTES)
        except OSError as err:
            raise SimError(
                f"cannot listen on {self.listen_host}:{port} ({name} channel): "
                f"{err.strerror or err}"
            ) from err

    @property
    def sockets(self) -> tuple[socket.socket, socket.socket]:
        """The two listening sockets (vehicle, manipulator), for select()."""
        return self.vehicle_sock, self.manipulator_sock

    def close(self) -> None:
        """Close both sockets."""
        self.vehicle_sock.close()
        self.manipulator_sock.close()

    def _accept(
        self, data: bytes, src: Address, channel: str, allowed_types: frozenset[PacketType]
    ) -> Received | None:
        local = self._local_vehicle if channel == "vehicle" else self._local_manip
        if self.packet_tap is not None:
            self.packet_tap("in", data, src, local, wall_time_ns())
        if src[0] not in self.allowed:
            self.rejected.add("foreign_source")
            return None
        try:
            packet = decode(data)
        except PacketError as err:
            self.rejected.add(err.reason)
            return None
        if packet.TYPE not in allowed_types:
            self.rejected.add("wrong_channel")
            return None
        self.received[packet.TYPE.name] += 1
        return Received(channel, packet, src)

    def _drain(
        self, sock: socket.socket, channel: str, allowed: frozenset[PacketType]
    ) -> list[Received]:
        out: list[Received] = []
        while True:
            try:
                data, src = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                # ICMP port unreachable from an earlier send; nothing to read
                continue
            r = self._accept(data, (src[0], src[1]), channel, allowed)
            if r is not None:
                out.append(r)

    def drain_manipulator(self) -> list[Received]:
        """Every accepted packet waiting on the manipulator channel, in arrival order."""
        if not self._manipulator_ready.ready_now():  # the usual case, without a failed recv
            return []
        return self._drain(self.manipulator_sock, "manipulator", MANIPULATOR_TYPES)

    def recv_vehicle(self) -> Received | bool | None:
        """One vehicle-channel datagram: the packet, None if rejected, False if none waits."""
        try:
            data, src = self.vehicle_sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return False
        return self._accept(data, (src[0], src[1]), "vehicle", VEHICLE_TYPES)

    def send(self, packet: Packet, dst: Address) -> None:
        """Send one packet; a send the kernel refuses is counted, never fatal.

        UDP: a closed or missing receiver (ICMP port unreachable), a full
        buffer, or a ground-station host that is unreachable for a while
        (ENETUNREACH, EHOSTUNREACH) must not stop the simulation.
        """
        data = packet.pack()
        sock = self.manipulator_sock if packet.TYPE == PacketType.MSTATE else self.vehicle_sock
        try:
            sock.sendto(data, dst)
        except OSError:
            self.send_errors += 1
            return
        self.sent[packet.TYPE.name] += 1
        if self.packet_tap is not None:
            local = self._local_manip if packet.TYPE == PacketType.MSTATE else self._local_vehicle
            self.packet_tap("out", data, local, dst, wall_time_ns())
