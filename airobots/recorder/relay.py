"""Relaying UDP between two hosts, in arrival order across every port.

A lockstep ground station sends a step's EEFORCE (port 9021) and then its
WRENCH (9020); a relay has one socket per port, and a loop that drains
whichever socket the selector names first can forward the WRENCH before
the EEFORCE, so the simulator steps with the old manipulator command.
`OrderedReader` reads every socket with the kernel's receive timestamp
(SO_TIMESTAMPNS) and hands the datagrams on in timestamp order across all
of them. A datagram stamped after the sweep began may have a predecessor on
a socket the sweep had already read, so it is held to the next sweep;
so is one newer than the last datagram read from a socket whose backlog
the per-socket bound cut short (a flood). The next sweep then has its
predecessors, and order holds however the sockets' queues interleave.

`RelaySpec.drop_fraction` drops that fraction of forwarded datagrams at
random (still recorded as received): fault injection, to fly a lossy link.
"""

from __future__ import annotations

import contextlib
import random
import socket
import struct
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from airobots.errors import LogError

Address = tuple[str, int]
RECV_BUFFER_BYTES = 8 << 20
MAX_DATAGRAM = 65535
READS_PER_SOCKET = 256  # per sweep, so that a flood on one port cannot hold the loop
HOLD_SWEEPS = 100  # a datagram is held no longer than this (a wall clock stepped back)
# Linux: the kernel reports, with each datagram, how many it dropped on that socket
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_ANCILLARY = socket.CMSG_SPACE(4) + socket.CMSG_SPACE(16)
# Linux: SO_MEMINFO gives a socket's counters; SK_MEMINFO_DROPS is the ninth
SO_MEMINFO = getattr(socket, "SO_MEMINFO", 55)
_MEMINFO_DROPS = 8
_MEMINFO_BYTES = 64
_U32 = struct.Struct("=I")
_TIMESPEC = struct.Struct("=qq")


class KernelDrops:
    """Datagrams the kernel dropped on some sockets (a full receive buffer), from the
    SO_RXQ_OVFL counter it sends with each datagram (Linux; elsewhere always 0), and
    at the end from SO_MEMINFO. `record`, the relay and `listen` all count through it."""

    def __init__(self) -> None:
        self.total = 0
        self._seen: dict[int, int] = {}

    @staticmethod
    def enable(sock: socket.socket) -> None:
        """Ask the kernel to report drops on `sock`."""
        if sys.platform.startswith("linux"):
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)

    def note(self, sock: socket.socket, value: bytes) -> None:
        """One SO_RXQ_OVFL control message of `sock` (the socket's cumulative count)."""
        if len(value) >= 4:
            self._update(sock, _U32.unpack_from(value)[0])

    def _update(self, sock: socket.socket, total: int) -> None:
        previous = self._seen.get(sock.fileno(), 0)
        if total > previous:
            self.total += total - previous
            self._seen[sock.fileno()] = total

    def recv(self, sock: socket.socket) -> tuple[bytes, Address]:
        """One datagram and its sender; counts what the kernel dropped before it."""
        data, ancdata, _, src = sock.recvmsg(MAX_DATAGRAM, socket.CMSG_SPACE(4))
        for level, kind, value in ancdata:
            if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL:
                self.note(sock, value)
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
            self._update(sock, _U32.unpack_from(raw, 4 * _MEMINFO_DROPS)[0])


@dataclass(frozen=True)
class RelaySpec:
    """Bind `listen`, forward what arrives to `target`, relay replies back."""

    listen: Address
    target: Address
    drop_fraction: float = 0.0  # fault injection: forward only 1 - this, at random
    seed: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop_fraction < 1.0:
            raise LogError(f"the relay's drop fraction must be in [0, 1), got {self.drop_fraction}")


def family(host: str) -> socket.AddressFamily:
    """AF_INET6 for an address with a colon, else AF_INET."""
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def udp_socket(bind: Address | None, fam: socket.AddressFamily) -> socket.socket:
    """A non-blocking UDP socket with a large buffer, drop counts and receive timestamps."""
    sock = socket.socket(fam, socket.SOCK_DGRAM)
    with contextlib.suppress(OSError):  # the kernel's cap applies; not fatal
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
    KernelDrops.enable(sock)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    if bind is not None:
        try:
            sock.bind(bind)
        except OSError as err:
            sock.close()
            raise LogError(f"cannot bind UDP {bind[0]}:{bind[1]}: {err.strerror or err}") from err
    sock.setblocking(False)
    return sock


def await_live_stamps(timeout_s: float = 1.0) -> bool:
    """Wait until the kernel stamps datagrams when they arrive (Linux; True at once elsewhere).

    Linux turns receive stamps on a moment after the first socket asks for them
    (deferred work); until then a datagram is stamped when it is read, so the
    datagrams that queued up meanwhile sort after everything that came later, and
    order across ports is lost. A probe sent to a stamping socket and read a
    millisecond later shows which: stamped at arrival, its stamp is older than the
    read. Call it with the capture's sockets open (they keep stamps wanted)."""
    if not sys.platform.startswith("linux"):
        return True
    try:
        probe = udp_socket(("127.0.0.1", 0), socket.AF_INET)
    except LogError:
        return False
    end = time.monotonic() + timeout_s
    reader = OrderedReader()  # its one parse of the stamps, as the capture reads them
    try:
        while True:
            probe.sendto(b"stamp-probe", probe.getsockname())
            time.sleep(0.001)
            before_read_ns = time.time_ns()
            try:
                _, _, stamp = reader._receive(probe)
            except BlockingIOError:
                pass  # not there yet (a loaded machine): probe again
            else:
                if stamp is None:
                    return False  # no stamps at all here: the reader keeps read order
                if stamp < before_read_ns:
                    return True
            if time.monotonic() > end:
                return False
    finally:
        probe.close()


class Relay:
    """One relay: the front socket the client sends to, the back socket facing the target."""

    def __init__(self, spec: RelaySpec) -> None:
        self.spec = spec
        self.front = udp_socket(spec.listen, family(spec.listen[0]))
        try:
            self.back = udp_socket(None, family(spec.target[0]))
            self.back.connect(spec.target)  # replies arrive only from the target
        except BaseException:
            self.front.close()
            raise
        self.client: Address | None = None
        self.local_back: Address = self.back.getsockname()[:2]
        self._rng = random.Random(spec.seed)
        self.dropped = 0

    def keep(self) -> bool:
        """False for a datagram the fault injection drops."""
        if self.spec.drop_fraction and self._rng.random() < self.spec.drop_fraction:
            self.dropped += 1
            return False
        return True


@dataclass(frozen=True, slots=True)
class Arrival:
    """One datagram read: kernel receive time (UTC ns), read order, the socket's key, data."""

    stamp_ns: int
    order: int
    key: object
    data: bytes
    src: Address


class OrderedReader:
    """Reads a set of sockets and returns their datagrams in arrival order across all of them."""

    def __init__(self, clock_ns: Callable[[], int] = time.time_ns) -> None:
        self._clock_ns = clock_ns  # the clock of the kernel's stamps (CLOCK_REALTIME)
        self._held: list[tuple[Arrival, int]] = []  # and the sweeps it has been held
        self._order = 0
        self.drops = KernelDrops()

    @property
    def kernel_drops(self) -> int:
        """Datagrams the kernel dropped (full buffer), Linux only."""
        return self.drops.total

    @property
    def holding(self) -> bool:
        """Datagrams wait for the next sweep (call it soon, without waiting for the selector)."""
        return bool(self._held)

    def _receive(self, sock: socket.socket) -> tuple[bytes, Address, int | None]:
        data, ancdata, _, src = sock.recvmsg(MAX_DATAGRAM, _ANCILLARY)
        stamp: int | None = None
        for level, kind, value in ancdata:
            if level != socket.SOL_SOCKET:
                continue
            if kind == SO_RXQ_OVFL:
                self.drops.note(sock, value)
            elif kind == SO_TIMESTAMPNS and len(value) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(value)
                stamp = sec * 1_000_000_000 + nsec
        return data, (src[0], src[1]) if src else ("", 0), stamp

    def sweep(self, sockets: Iterable[tuple[socket.socket, object]]) -> list[Arrival]:
        """Read every socket (at most READS_PER_SOCKET each); the datagrams now safe to hand
        on, oldest first. Sockets come with a key returned in each `Arrival`."""
        start_ns = self._clock_ns()
        cutoff = start_ns
        fresh: list[Arrival] = []
        for sock, key in sockets:
            last: int | None = None
            for _ in range(READS_PER_SOCKET):
                try:
                    data, src, stamp = self._receive(sock)
                except (BlockingIOError, InterruptedError):
                    break
                except ConnectionRefusedError:
                    continue  # ICMP port unreachable from an earlier send: nothing to read
                self._order += 1
                last = start_ns if stamp is None else stamp
                fresh.append(Arrival(last, self._order, key, data, src))
            else:
                if last is not None:  # backlog left behind: nothing newer than `last` is safe
                    cutoff = min(cutoff, last)
        pool = [(a, n + 1) for a, n in self._held] + [(a, 0) for a in fresh]
        pool.sort(key=lambda item: (item[0].stamp_ns, item[0].order))
        ready = [a for a, n in pool if a.stamp_ns < cutoff or n >= HOLD_SWEEPS]
        self._held = [(a, n) for a, n in pool if not (a.stamp_ns < cutoff or n >= HOLD_SWEEPS)]
        return ready
