"""Live capture: listen on UDP ports, or relay between two hosts, recording every datagram.

One selectors loop over non-blocking sockets, in the calling thread. A relay
forwards each datagram before recording it, so recording never delays the
datagram; replies that come back from the target go to the last client that
sent through the relay, and are recorded as the other direction. Every
socket is read through `airobots.recorder.relay.OrderedReader`, so
datagrams are forwarded and recorded in the order they arrived across all
ports (a step's EEFORCE before its WRENCH).

Receive times are UTC wall time in ns (`time.time_ns`), so logs of real
flights carry real dates.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

from airobots.codecs import DEFAULT_PORTS, Ports
from airobots.errors import LogError
from airobots.log import layout
from airobots.recorder.flight_recorder import FlightRecorder, claimed_type
from airobots.recorder.relay import (
    Arrival,
    KernelDrops,
    OrderedReader,
    Relay,
    RelaySpec,
    await_live_stamps,
    family,
    udp_socket,
)

__all__ = [
    "CaptureStats",
    "KernelDrops",
    "RelaySpec",
    "UdpCapture",
]  # KernelDrops: `listen` counts like `record`

# KernelDrops: `listen` counts drops like `record`
__all__ = ["CaptureStats", "KernelDrops", "RelaySpec", "UdpCapture"]

Address = tuple[str, int]
FINAL_DRAIN_S = 2.0  # at the end, what already came is still recorded, for this long at most


@dataclass
class CaptureStats:
    """Counters of a capture loop."""

    received: int = 0
    forwarded: int = 0
    replies: int = 0
    send_errors: int = 0
    kernel_drops: int = 0  # datagrams the kernel dropped (full socket buffer), Linux only
    injected_drops: int = 0  # datagrams a relay's drop_fraction did not forward
    by_port: dict[int, int] = field(default_factory=dict)


_OTHER = {layout.IN: layout.OUT, layout.OUT: layout.IN}


class PortDirection:
    """The direction of what one socket receives, whatever is wrong with a datagram.

    A protocol port (`ports`, shifted by `record --port-offset`) gives it: what arrives
    there goes the way that port's traffic goes. On any other port a datagram's Type
    field tells (its type's nominal direction, read through a wrong Length or CRC), and
    one naming no type goes the way the port's last typed datagram went (`unknown`
    before the first)."""

    def __init__(self, port: int, ports: Ports, unknown: str, reverse: bool = False) -> None:
        fixed = ports.direction_of(port)
        # a relay's replies come back the other way of what its front port receives
        self.fixed = _OTHER[fixed] if fixed is not None and reverse else fixed
        self.last = unknown

    def of(self, data: bytes) -> str:
        """The direction of `data`, received on this socket."""
        if self.fixed is not None:
            return self.fixed
        ptype = claimed_type(data)
        if ptype is not None:
            self.last = layout.NOMINAL_DIRECTION[ptype]
        return self.last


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
        ports: Ports = DEFAULT_PORTS,
    ) -> None:
        if not listen and not relays:
            raise LogError("nothing to capture: give at least one --listen port or --relay")
        self.recorder = recorder
        self.stats = CaptureStats()
        self._clock_ns = clock_ns
        self._on_datagram = on_datagram
        self._stop = threading.Event()
        self._reader = OrderedReader()
        self._sel = selectors.DefaultSelector()
        self._sockets: list[socket.socket] = []
        self._keyed: list[tuple[socket.socket, object]] = []
        self._directions: dict[socket.socket, PortDirection] = {}  # by receiving socket
        self.bound: list[Address] = []
        self.relays: list[Relay] = []
        try:
            for addr in listen:
                sock = udp_socket(addr, family(addr[0]))
                self._add(sock, ("listen", sock, sock.getsockname()[:2]))
                self.bound.append(sock.getsockname()[:2])
                self._directions[sock] = PortDirection(sock.getsockname()[1], ports, layout.IN)
            for spec in relays:
                relay = Relay(spec)
                self.relays.append(relay)
                self._add(relay.front, ("front", relay, None))
                self._add(relay.back, ("back", relay, None))
                self.bound.append(relay.front.getsockname()[:2])
                front = relay.front.getsockname()[1]
                self._directions[relay.front] = PortDirection(front, ports, layout.IN)
                self._directions[relay.back] = PortDirection(front, ports, layout.OUT, True)
            await_live_stamps()  # before anyone sends: the arrival order rests on them
        except BaseException:
            self.close()
            raise

    def stop(self) -> None:
        """Ask `run()` to return (thread- and signal-safe)."""
        self._stop.set()

    def _add(self, sock: socket.socket, key: tuple[str, object, Address | None]) -> None:
        self._sockets.append(sock)
        self._keyed.append((sock, key))
        self._sel.register(sock, selectors.EVENT_READ, key)

    def run(self, duration_s: float | None = None, poll_s: float = 0.05) -> CaptureStats:
        """Capture until stopped; the recorder's errors (a full disk) end it with LogError."""
        deadline = None if duration_s is None else time.monotonic() + duration_s
        recorder = self.recorder
        reader = self._reader
        while not self._stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                break
            # held datagrams go with the next sweep, which must come at once
            if self._sel.select(0.0 if reader.holding else poll_s) or reader.holding:
                for arrival in reader.sweep(self._keyed):
                    self._handle(arrival)
                self.stats.kernel_drops = reader.kernel_drops
            recorder.tick(self._clock_ns())
        self._drain_backlog()
        return self.stats

    def _drain_backlog(self, limit_s: float = FINAL_DRAIN_S) -> None:
        """At the end, take what had arrived already (a backlog the bounded sweeps left
        behind), for at most `limit_s`, so that a flood cannot keep the capture running."""
        end = time.monotonic() + limit_s
        reader = self._reader
        while time.monotonic() < end:
            arrivals = reader.sweep(self._keyed)
            for arrival in arrivals:
                self._handle(arrival)
            self.stats.kernel_drops = reader.kernel_drops
            if not arrivals and not reader.holding:
                break
        for sock in self._sockets:  # drops after the last datagram read
            reader.drops.settle(sock)
        self.stats.kernel_drops = reader.kernel_drops
        self.recorder.tick(self._clock_ns())

    def _handle(self, arrival: Arrival) -> None:
        kind, obj, local = cast(tuple[str, Any, Address], arrival.key)
        if kind == "listen":
            direction = self._directions[obj].of(arrival.data)
            self._note(direction, arrival.data, arrival.src, local)
        elif kind == "front":
            self._forward(obj, arrival.data, arrival.src)
        else:
            self._reply(obj, arrival.data)

    def _note(self, direction: str, data: bytes, src: Address, dst: Address) -> None:
        self.stats.received += 1
        self.stats.by_port[dst[1]] = self.stats.by_port.get(dst[1], 0) + 1
        self.recorder.record(direction, data, src, dst, self._clock_ns())
        if self._on_datagram is not None:
            self._on_datagram(direction, data, src, dst)

    def _forward(self, relay: Relay, data: bytes, src: Address) -> None:
        if relay.keep():
            try:
                relay.back.send(data)
                self.stats.forwarded += 1
            except OSError:
                self.stats.send_errors += 1  # target down: still record what came
        else:
            self.stats.injected_drops += 1
        relay.client = src
        self._note(self._directions[relay.front].of(data), data, src, relay.spec.target)

    def _reply(self, relay: Relay, data: bytes) -> None:
        client = relay.client
        if client is not None:
            if relay.keep():
                try:
                    relay.front.sendto(data, client)
                    self.stats.replies += 1
                except OSError:
                    self.stats.send_errors += 1
            else:
                self.stats.injected_drops += 1
        direction = self._directions[relay.back].of(data)
        self._note(direction, data, relay.spec.target, client or relay.local_back)

    def close(self) -> None:
        """Close every socket."""
        for sock in self._sockets:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(sock)
            sock.close()
        self._sockets.clear()
        self._sel.close()
