"""Small UDP helpers shared by every endpoint (loopback by default)."""

from __future__ import annotations

import math
import random
import select
import socket
import time
from dataclasses import fields

from airobots.codecs.ports import DEFAULT_HOST, DEFAULT_PORTS
from airobots.errors import AirobotsError

RECV_BUFFER_BYTES = 4 * 1024 * 1024  # room for camera bursts at 20 Hz

try:
    import resource as _resource

    # Linux has a per-thread count; elsewhere the process's is the best there is
    _RUSAGE_WHO = getattr(_resource, "RUSAGE_THREAD", _resource.RUSAGE_SELF)
except ImportError:  # Windows: no count, so polling never backs off
    _resource = None  # type: ignore[assignment]
    _RUSAGE_WHO = 0


def bind_udp(
    port: int,
    host: str = DEFAULT_HOST,
    *,
    blocking: bool = False,
    rcvbuf_bytes: int = RECV_BUFFER_BYTES,
) -> socket.socket:
    """A UDP socket bound to host:port (port 0 picks a free one), large receive buffer."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(blocking)
    return sock


class ReadyWait:
    """Waits for any of some sockets to be readable: polls for `spin_ns` first, then blocks.

    For lockstep peers, whose answer comes a fraction of a millisecond after
    their request. A process that blocks lets its CPU go idle, and on a
    virtual machine an idle vCPU halts: waking it again took 75-85 us here
    (Firecracker, `bench/sim.py`), against 10 us for a whole round trip when
    neither side sleeps. Polling for the first part of the wait keeps the CPU
    awake; `spin_ns = 0` is a plain blocking wait.

    Polling only pays while a CPU is free for it. When another process wants
    this CPU, the poller is preempted (an involuntary context switch, which
    the kernel counts per thread) and its peer's answer waits behind it: the
    speed fell from 49x to 8x real time beside one busy process. So after a
    preempted poll the next `backoff` waits block; a preemption soon after the
    last makes that pause four times longer, and polling starts again once it
    has passed (beside the busy process: 40x; with no polling at all: 45x).
    Threads of one process should not poll against each other (each poll
    takes the GIL back from the thread computing the answer): keep
    `spin_ns = 0` there.
    """

    BACKOFF_WAITS = 10
    MAX_BACKOFF_WAITS = 10 * 4**5
    SOON_SPINS = 100  # a preemption within this many polls of the last one: a longer pause

    def __init__(self, socks: list[socket.socket], spin_ns: int = 0) -> None:
        self._poller = select.poll()
        self._by_fd: dict[int, socket.socket] = {}
        for sock in socks:
            self._poller.register(sock, select.POLLIN)
            self._by_fd[sock.fileno()] = sock
        self.spin_ns = spin_ns
        self.backoff = self.BACKOFF_WAITS
        self.blocking_waits_left = 0
        self.preempted_spins = 0  # polls cut short by another process (for benches and stats)
        self.clean_spins = self.SOON_SPINS  # polls since the last preempted one

    def wait(self, timeout_s: float) -> list[socket.socket]:
        """The readable sockets, or [] once `timeout_s` has passed with none."""
        poll = self._poller.poll
        if self.spin_ns > 0 and self.blocking_waits_left == 0:
            events = poll(0)
            if events:  # already there (a fast peer): no spin, nothing to measure
                return [self._by_fd[fd] for fd, _ in events]
            switches = _involuntary_switches()
            end = time.monotonic_ns() + min(self.spin_ns, int(timeout_s * 1e9))
            while not events and time.monotonic_ns() < end:
                events = poll(0)
            self._after_spin(_involuntary_switches() != switches)
            if events:
                return [self._by_fd[fd] for fd, _ in events]
            timeout_s -= self.spin_ns / 1e9
            if timeout_s <= 0:
                return []
        elif self.blocking_waits_left > 0:
            self.blocking_waits_left -= 1
        events = poll(math.ceil(timeout_s * 1000))  # ms, never early
        return [self._by_fd[fd] for fd, _ in events]

    def _after_spin(self, preempted: bool) -> None:
        if not preempted:
            self.clean_spins += 1
            return
        self.preempted_spins += 1
        # a preemption now and then (a wake-up placed on this CPU) costs one short pause;
        # preemptions that keep coming mean a busy CPU, and the pauses grow
        if self.clean_spins < self.SOON_SPINS:
            self.backoff = min(4 * self.backoff, self.MAX_BACKOFF_WAITS)
        else:
            self.backoff = self.BACKOFF_WAITS
        self.clean_spins = 0
        self.blocking_waits_left = self.backoff


def _involuntary_switches() -> int:
    """Times the calling thread was preempted so far (Linux counts per thread; 0 if unknown)."""
    if _resource is None:
        return 0
    return int(_resource.getrusage(_RUSAGE_WHO).ru_nivcsw)


def send_socket(host: str = DEFAULT_HOST) -> socket.socket:
    """An unbound UDP socket for sending to `host`'s family."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, RECV_BUFFER_BYTES)
    return sock


def free_udp_port(host: str = DEFAULT_HOST) -> int:
    """A UDP port free right now on host (for tests and side-by-side runs)."""
    with bind_udp(0, host) as sock:
        return int(sock.getsockname()[1])


def free_port_offset(start: int = 1000, stop: int = 50000, step: int = 100) -> int:
    """An offset at which all seven PROTOCOL.md ports are free on 127.0.0.1 now.

    For tests, benches and the demo, so that set-ups run side by side; tries
    offsets from a pseudo-random start so parallel runs rarely collide.
    """
    span = (stop - start) // step
    first = random.randrange(span)
    for i in range(span):
        offset = start + ((first + i) % span) * step
        ports = DEFAULT_PORTS.with_offset(offset)
        held: list[socket.socket] = []
        try:
            for f in fields(ports):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(sock)
                sock.bind((DEFAULT_HOST, getattr(ports, f.name)))
        except OSError:
            continue
        finally:
            for sock in held:
                sock.close()
        return offset
    raise AirobotsError(f"no port offset in {start}..{stop} has all seven ports free")
