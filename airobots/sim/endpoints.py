"""The simulator's UDP endpoints: two listening channels, the telemetry destinations, the filter.

- Vehicle channel (PROTOCOL.md port 9020): WRENCH, CINPUTS, SIMCTL.
- Manipulator channel (9021): MINPUTS, EEFORCE; and the ground station's plan
  (WAYPOINTS) and REFERENCE, which are counted and recorded (the tap) and
  change nothing (docs/architecture.md).
- Out: POSE and OMEGA to the ground station's 9030, MSTATE to 9031,
  WAYPOINTS to 9032 (every port plus the offset).

Sockets are non-blocking and bound to 127.0.0.1 unless told otherwise.
Datagrams are taken only from the ground-station host and the `allow_from`
hosts; the rest are rejected as `foreign_source`. From the ground-station
host, the commands that drive the vehicle (WRENCH, CINPUTS, EEFORCE, MINPUTS)
are taken from one source port per channel: `gs_port` if given, else the
port of the first valid command (learnt again once that port has been silent
for `relearn_ns`, so a restarted ground station or relay is heard again);
the same commands from another port are `foreign_source` too. SIMCTL is the
supervisor's, and comes from any port of an allowed host (`airobots send`). A datagram that does not
decode is rejected with the codec's reason, a valid packet on the wrong
channel as `wrong_channel`. Rejected datagrams are counted and change nothing.

`packet_tap(direction, data, src, dst, time_ns, reason)` (optional) sees every
datagram received ('in', accepted or not, `reason` the rejection's or None) and
sent ('out', without `reason`); `time_ns` is UTC wall time, the recorder's log
time. The reason goes to the log, so a datagram this filter refused that decodes
well (`foreign_source`, `wrong_channel`) is recorded as rejected, not as flown.
"""

from __future__ import annotations

import socket
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

from airobots.clock import wall_time_ns
from airobots.codecs import DEFAULT_HOST, Packet, PacketType, Ports, RejectCounter, decode
from airobots.errors import PacketError, SimError
from airobots.frozen import fast_init
from airobots.net import ReadyWait, bind_udp

Address = tuple[str, int]


class PacketTap(Protocol):
    """What sees every datagram: `reason` is why an 'in' one was rejected, None if accepted."""

    def __call__(
        self,
        direction: str,
        data: bytes,
        src: Address,
        dst: Address,
        time_ns: int,
        reason: str | None = None,
    ) -> None: ...


VEHICLE_TYPES = frozenset({PacketType.WRENCH, PacketType.CINPUTS, PacketType.SIMCTL})
PINNED_TYPES = frozenset(
    {PacketType.WRENCH, PacketType.CINPUTS, PacketType.EEFORCE, PacketType.MINPUTS}
)
RELEARN_NS = 1_000_000_000  # a learnt source port silent this long is learnt again
MANIPULATOR_TYPES = frozenset({PacketType.MINPUTS, PacketType.EEFORCE})
# the ground station's plan and reference: recorded through the tap, counted, not acted on
RECORD_ONLY_TYPES = frozenset({PacketType.WAYPOINTS, PacketType.REFERENCE})
MAX_DATAGRAM = 65536
# enough to absorb a burst from a fast lockstep client without drops
SOCKET_BUFFER_BYTES = 1 << 20
DRAIN_LIMIT = 1024  # datagrams read from one channel at a time, so a flood cannot hold the loop


@fast_init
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
        gs_port: int | None = None,
        relearn_ns: int = RELEARN_NS,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.ports = ports
        self.gs_port = gs_port
        self.relearn_ns = relearn_ns
        self._clock_ns = clock_ns
        # channel -> (the ground station's source port, when it was last heard, ns)
        self._learnt: dict[str, tuple[int, int]] = {}
        self.events: list[str] = []  # what the filter learnt, for the server to log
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
        received, reason = self._verdict(data, src, channel, allowed_types)
        if reason is not None:
            self.rejected.add(reason)
        if self.packet_tap is not None:
            local = self._local_vehicle if channel == "vehicle" else self._local_manip
            self.packet_tap("in", data, src, local, wall_time_ns(), reason)
        return received

    def _verdict(
        self, data: bytes, src: Address, channel: str, allowed_types: frozenset[PacketType]
    ) -> tuple[Received | None, str | None]:
        """(the accepted packet or None, the rejection's reason or None)."""
        if src[0] not in self.allowed:
            return None, "foreign_source"
        try:
            packet = decode(data)
        except PacketError as err:
            return None, err.reason
        if packet.TYPE in RECORD_ONLY_TYPES and channel == "manipulator":
            self.received[packet.TYPE.name] += 1
            return None, None
        if packet.TYPE not in allowed_types:
            return None, "wrong_channel"
        pinned = packet.TYPE in PINNED_TYPES and src[0] == self.gs_host
        if pinned and not self._from_gs(channel, src):
            return None, "foreign_source"
        self.received[packet.TYPE.name] += 1
        return Received(channel, packet, src), None

    def _from_gs(self, channel: str, src: Address) -> bool:
        """Is `src` the ground station's source port on `channel` (pinned or learnt)?"""
        port = src[1]
        if self.gs_port is not None:
            return port == self.gs_port
        now = self._clock_ns()
        learnt = self._learnt.get(channel)
        if learnt is None or (learnt[0] != port and now - learnt[1] > self.relearn_ns):
            if learnt is None:
                self.events.append(f"{channel} commands from port {port} (learnt)")
            else:
                self.events.append(
                    f"{channel} commands now from port {port} "
                    f"(port {learnt[0]} silent for {(now - learnt[1]) / 1e9:.2f} s)"
                )
            self._learnt[channel] = (port, now)
            return True
        if learnt[0] != port:
            return False
        self._learnt[channel] = (port, now)
        return True

    def _drain(
        self, sock: socket.socket, channel: str, allowed: frozenset[PacketType], limit: int
    ) -> list[Received]:
        out: list[Received] = []
        for _ in range(limit):  # bounded: a flood must not hold the loop here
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
        return out

    def drain_manipulator(self, limit: int = DRAIN_LIMIT) -> list[Received]:
        """The accepted packets waiting on the manipulator channel (at most `limit` datagrams
        read), in arrival order."""
        if not self._manipulator_ready.ready_now():  # the usual case, without a failed recv
            return []
        return self._drain(self.manipulator_sock, "manipulator", MANIPULATOR_TYPES, limit)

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
