"""Live capture: listen on UDP ports, or relay between two hosts, recording every datagram.

One selectors loop over non-blocking sockets, in the calling thread. A relay
forwards each datagram before recording it, so recording never delays the
datagram; replies that come back from the target go to the last client that
sent through the relay, and are recorded as the other direction.

Receive times are UTC wall time in ns (`time.time_ns`), so logs of real
flights carry real dates.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from airobots.codecs import peek_type
from airobots.errors import LogError
from airobots.log import layout
from airobots.recorder.flight_recorder import FlightRecorder

Address = tuple[str, int]
RECV_BUFFER_BYTES = 8 << 20
MAX_DATAGRAM = 65535
# Linux: the kernel reports, with each datagram, how many it dropped on that socket
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
_ANCILLARY = socket.CMSG_SPACE(4)
# Linux: SO_MEMINFO gives a socket's counters; SK_MEMINFO_DROPS is the ninth
SO_MEMINFO = getattr(socket, "SO_MEMINFO", 55)
_MEMINFO_DROPS = 8
_MEMINFO_BYTES = 64
_U32 = struct.Struct("=I")


@dataclass(frozen=True)
class RelaySpec:
    """Bind `listen`, forward what arrives to `target`, relay replies back."""

    listen: Address
    target: Address


@dataclass
class CaptureStats:
    """Counters of a capture loop."""

    received: int = 0
    forwarded: int = 0
    replies: int = 0
    send_errors: int = 0
    kernel_drops: int = 0  # datagrams the kernel dropped (full socket buffer), Linux only
    by_port: dict[int, int] = field(default_factory=dict)


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _direction(data: bytes, unknown: str) -> str:
    """The nominal direction of a datagram's packet type; `unknown` when it has none."""
    ptype = peek_type(data)
    return layout.NOMINAL_DIRECTION[ptype] if ptype is not None else unknown


class KernelDrops:
    """Datagrams the kernel dropped on some sockets (a full receive buffer), from the
    SO_RXQ_OVFL counter it sends with each datagram (Linux; elsewhere always 0).
    `record` and `listen` both receive through `recv`."""

    def __init__(self) -> None:
        self.total = 0
        self._seen: dict[int, int] = {}

    @staticmethod
    def enable(sock: socket.socket) -> None:
        """Ask the kernel to report drops on `sock`."""
        if sys.platform.startswith("linux"):
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)

    def recv(self, sock: socket.socket) -> tuple[bytes, Address]:
        """One datagram and its sender; counts what the kernel dropped before it."""
        data, ancdata, _, src = sock.recvmsg(MAX_DATAGRAM, _ANCILLARY)
        for level, kind, value in ancdata:
            if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                total = _U32.unpack_from(value)[0]  # cumulative for the socket
                previous = self._seen.get(sock.fileno(), 0)
                if total > previous:
                    self.total += total - previous
                    self._seen[sock.fileno()] = total
        return data, (src[0], src[1]) if src else ("", 0)

    def settle(self, sock: socket.socket) -> None:
        """Count drops no datagram has reported yet (those after the last one received):
        the socket's own counter, SO_MEMINFO's drops (Linux)."""
        if not sys.platform.startswith("linux"):
            return
        try:
            raw = sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, _MEMINFO_BYTES)
        except OSError:
            return
        if len(raw) >= 4 * (_MEMINFO_DROPS + 1):
            total = _U32.unpack_from(raw, 4 * _MEMINFO_DROPS)[0]
            previous = self._seen.get(sock.fileno(), 0)
            if total > previous:
                self.total += total - previous
                self._seen[sock.fileno()] = total


def _udp_socket(bind: Address | None, family: socket.AddressFamily) -> socket.socket:
    sock = socket.socket(family, socket.SOCK_DGRAM)
    with contextlib.suppress(OSError):  # the kernel's cap applies; not fatal
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
    KernelDrops.enable(sock)
    if bind is not None:
        try:
            sock.bind(bind)
        except OSError as err:
            sock.close()
            raise LogError(f"cannot bind UDP {bind[0]}:{bind[1]}: {err.strerror or err}") from err
    sock.setblocking(False)
    return sock


class _Relay:
    def __init__(self, spec: RelaySpec) -> None:
        self.spec = spec
        self.front = _udp_socket(spec.listen, _family(spec.listen[0]))
        self.back = _udp_socket(None, _family(spec.target[0]))
        self.back.connect(spec.target)  # replies arrive only from the target
        self.client: Address | None = None
        self.local_back: Address = self.back.getsockname()[:2]


class UdpCapture:
    """Records datagrams arriving on `listen` addresses and passing through `relays`.

    Call `run()` (blocks until `stop()` or `duration_s`), then close the
    recorder yourself. `on_datagram`, if given, sees every datagram after it
    was recorded (tests, live printing).
    """

    def __init__(
        self,
        recorder: FlightRecorder,
        listen: list[Address] = (),  # type: ignore[assignment]
        relays: list[RelaySpec] = (),  # type: ignore[assignment]
        clock_ns: Callable[[], int] = time.time_ns,
        on_datagram: Callable[[str, bytes, Address, Address], None] | None = None,
    ) -> None:
        if not listen and not relays:
            raise LogError("nothing to capture: give at least one --listen port or --relay")
        self.recorder = recorder
        self.stats = CaptureStats()
        self._clock_ns = clock_ns
        self._on_datagram = on_datagram
        self._stop = threading.Event()
        self._drops = KernelDrops()
        self._sel = selectors.DefaultSelector()
        self._sockets: list[socket.socket] = []
        self.bound: list[Address] = []
        self.relays: list[_Relay] = []
        try:
            for addr in listen:
                sock = _udp_socket(addr, _family(addr[0]))
                self._sockets.append(sock)
                local = sock.getsockname()[:2]
                self.bound.append(local)
                self._sel.register(sock, selectors.EVENT_READ, ("listen", sock, local))
            for spec in relays:
                relay = _Relay(spec)
                self.relays.append(relay)
                self._sockets += [relay.front, relay.back]
                self.bound.append(relay.front.getsockname()[:2])
                self._sel.register(relay.front, selectors.EVENT_READ, ("front", relay, None))
                self._sel.register(relay.back, selectors.EVENT_READ, ("back", relay, None))
        except BaseException:
            self.close()
            raise

    def stop(self) -> None:
        """Ask `run()` to return (thread- and signal-safe)."""
        self._stop.set()

    def run(self, duration_s: float | None = None, poll_s: float = 0.05) -> CaptureStats:
        """Capture until stopped; the recorder's errors (a full disk) end it with LogError."""
        deadline = None if duration_s is None else time.monotonic() + duration_s
        recorder = self.recorder
        while not self._stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                break
            for key, _ in self._sel.select(poll_s):
                kind, obj, local = key.data
                if kind == "listen":
                    self._drain_listen(obj, local)
                elif kind == "front":
                    self._drain_front(obj)
                else:
                    self._drain_back(obj)
            recorder.tick(self._clock_ns())
        return self.stats

    def _receive(self, sock: socket.socket) -> tuple[bytes, Address]:
        """One datagram and its sender; keeps the kernel's drop counter of the socket."""
        got = self._drops.recv(sock)
        self.stats.kernel_drops = self._drops.total
        return got

    def _note(self, direction: str, data: bytes, src: Address, dst: Address) -> None:
        self.stats.received += 1
        self.stats.by_port[dst[1]] = self.stats.by_port.get(dst[1], 0) + 1
        self.recorder.record(direction, data, src, dst, self._clock_ns())
        if self._on_datagram is not None:
            self._on_datagram(direction, data, src, dst)

    def _drain_listen(self, sock: socket.socket, local: Address) -> None:
        while True:
            try:
                data, src = self._receive(sock)
            except (BlockingIOError, InterruptedError):
                return
            self._note(_direction(data, layout.IN), data, src, local)

    def _drain_front(self, relay: _Relay) -> None:
        while True:
            try:
                data, src = self._receive(relay.front)
            except (BlockingIOError, InterruptedError):
                return
            try:
                relay.back.send(data)
                self.stats.forwarded += 1
            except OSError:
                self.stats.send_errors += 1  # target down: still record what came
            relay.client = src
            self._note(_direction(data, layout.IN), data, src, relay.spec.target)

    def _drain_back(self, relay: _Relay) -> None:
        while True:
            try:
                data, _ = self._receive(relay.back)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue  # ICMP port unreachable from the target: nothing to read
            client = relay.client
            if client is not None:
                try:
                    relay.front.sendto(data, client)
                    self.stats.replies += 1
                except OSError:
                    self.stats.send_errors += 1
            self._note(
                _direction(data, layout.OUT), data, relay.spec.target, client or relay.local_back
            )

    def close(self) -> None:
        """Close every socket (their last kernel drops counted first)."""
        for sock in self._sockets:
            self._drops.settle(sock)
        self.stats.kernel_drops = self._drops.total
        for sock in self._sockets:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(sock)
            sock.close()
        self._sockets.clear()
        self._sel.close()
